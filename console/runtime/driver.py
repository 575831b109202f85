"""The loop's driver: runs ``ControlLoop.tick`` for a stretch of backend time, as fast as
possible (lockstep with a simulation) or paced to the wall clock (``Pacer``), or at a device's
clock (``paced_by_device``: its ``step`` waits for the packets), recording each tick's compute
time and lateness (``TimingStats``). The garbage collector runs its young generation once a
second between ticks instead of pausing one for milliseconds.
"""
from __future__ import annotations

import gc
import time
from typing import Callable, Protocol

from console.runtime.backend import Backend
from console.runtime.pacer import Pacer
from console.runtime.timing import TimingStats


class Ticking(Protocol):
    """What the driver needs of a loop (``console.runtime.loop.ControlLoop``)."""

    dt: float
    backend: Backend
    timing: TimingStats
    finished: bool  # a task controller that is done ends a headless run

    def tick(self) -> None: ...


def run(loop: Ticking, duration_s: float, realtime: bool = False, hook: Callable[[], object] | None = None,
        hook_every: int = 4) -> None:
    """Run ``duration_s`` of backend time of ``loop``, as fast as possible or paced to the wall
    clock.

    ``hook()``, if given, is called after every ``hook_every``-th tick, outside the timed
    tick (a recorder copying the state, ``console.recording.headless.LoopPublisher``)."""
    n = int(round(duration_s / loop.dt))
    period = loop.dt
    clock, tick, record = time.perf_counter, loop.tick, loop.timing.add
    if not realtime and hook is None and not loop.backend.paced_by_device:  # lockstep, as fast as possible
        for _ in range(n):
            start = clock()
            tick()
            record(clock() - start, 0.0, period)
            if loop.finished:  # a task controller that is done ends a headless run
                break
        return
    gc_was_on = gc.isenabled()
    gc.disable()  # a full collection can pause for milliseconds: young generation once a second
    if not realtime:  # as fast as possible with a hook, or the device's packets set the clock
        for i in range(n):
            if i % 1000 == 500:
                gc.collect(0)
            start = clock()
            tick()
            record(clock() - start, 0.0, period)
            if hook is not None and i % hook_every == 0:
                hook()
            if loop.finished:
                break
        if gc_was_on:
            gc.enable()
        return
    pacer = Pacer(period)
    for i in range(n):
        if i % 1000 == 500:
            gc.collect(0)
        late = pacer.wait()
        start = clock()
        tick()
        record(clock() - start, late, period)
        if hook is not None and i % hook_every == 0:
            hook()
        pacer.done()
    if gc_was_on:
        gc.enable()
