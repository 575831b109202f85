"""Recording a headless run (``tactile-console run --record``) in a process of its own
(docs/recording.md, "How recording stays off the 1 kHz loop").

- ``LoopPublisher`` is the loop's hook (``ControlLoop.run(hook=...)``) every 4 ticks: it fills one
  state record (``console.runtime.snapshot.fill_state``) and appends it to a ``RecordRingBlock``
  shared with the recorder; lockstep runs wait while the recorder falls behind.
- ``HeadlessRecorder`` spawns the recorder process (``recorder_main``: ring -> ``Tap`` ->
  ``McapSink``), so the JSON and compression work stays off the loop's core and its GIL, and
  collects its status (messages, bytes, lost records, the error if any).

The log time of a headless record is the run's start epoch plus the simulated time, so a run
recorded faster than real time still plays back at its own pace.
"""
from __future__ import annotations

import multiprocessing as mp
import os
import signal
import sys
import time
from pathlib import Path
from typing import Any, Callable

import numpy as np

from console.recording.sinks import McapSink, RecordError
from console.recording.tap import POLL_S, RingSource, Tap
from console.runtime.shm import STATE_DTYPE, RecordRingBlock
from console.runtime.snapshot import fill_state


class LoopPublisher:
    """The headless counterpart of the control process's ``publish()``: called by
    ``ControlLoop.run(hook=...)`` every ``PUBLISH_EVERY`` ticks, it fills one state record
    (``console.runtime.snapshot.fill_state``) and appends it to the record ring shared with the
    recorder process (a copy of about 1.5 kB); the recorder does everything else.

    Lockstep runs (not real time) wait while the recorder is more than ``max_backlog`` records
    behind, so a run killed at any moment has at most the last second unwritten; real-time
    runs never wait (a slow recorder loses records and counts them)."""

    PUBLISH_EVERY = 4
    STATS_EVERY = 1000  # ticks

    def __init__(self, loop, block, realtime: bool, alive: Callable[[], bool] = lambda: True,
                 max_backlog: int = 50):
        self.loop = loop
        self.backend = loop.backend
        self.block = block
        self.ring = block.ring
        self.realtime = realtime
        self.alive = alive
        self.max_backlog = max_backlog
        self.rec = np.zeros((), STATE_DTYPE)
        self.rec["scene_version"] = 1
        self._frames = -1
        self.epoch0: float | None = None  # epoch of backend time 0, taken at the first record
        self._stats_wall = time.perf_counter()
        self._stats_ticks = 0
        self._stats_frames = 0
        self.waited_s = 0.0

    def __call__(self) -> None:
        r, L = self.rec, self.loop
        self._frames = fill_state(r, L, self.backend, self._frames)
        ticks = L.timing.n
        r["wall"] = time.monotonic()
        if self.epoch0 is None:
            self.epoch0 = time.time() - float(r["t"])
            self._stats_wall = time.perf_counter()
        r["epoch"] = self.epoch0 + float(r["t"])
        r["seq"] += 1
        r["ticks"] = ticks
        if ticks - self._stats_ticks >= self.STATS_EVERY:
            self._stats(r, ticks)
        if not self.realtime:
            self._wait()
        self.ring.append(r)

    def _stats(self, r: np.ndarray, ticks: int) -> None:
        L, tm = self.loop, self.loop.timing
        now = time.perf_counter()
        dt = now - self._stats_wall
        if dt > 0:
            r["rate_1k"] = (ticks - self._stats_ticks) / dt
            r["rate_100"] = max(L.frames - self._stats_frames, 0) / dt
        k = min(tm.n, tm.capacity, self.STATS_EVERY)
        idx = np.arange(tm.n - k, tm.n) % tm.capacity
        r["late_p99_ms"] = float(np.percentile(tm.late_s[idx], 99)) * 1e3
        r["late_max_ms"] = float(tm.late_s[idx].max()) * 1e3
        r["overruns"] = tm.overruns
        self._stats_wall, self._stats_ticks, self._stats_frames = now, ticks, L.frames

    def _wait(self) -> None:
        b = self.block
        if b.failed or self.ring.count - b.consumed <= self.max_backlog:
            return
        t0 = time.perf_counter()
        check = t0 + 0.1
        while self.ring.count - b.consumed > self.max_backlog and not b.failed:
            time.sleep(0.0005)
            now = time.perf_counter()
            if now > check:
                check = now + 0.1
                if not self.alive():
                    b.failed = True
        self.waited_s += time.perf_counter() - t0


class HeadlessRecorder:
    """Records a headless run: the loop's hook (``publisher``) fills the shared ring, a recorder
    process (``recorder_main``, spawned) writes the MCAP file. Not sharing the interpreter
    keeps the recorder's JSON and compression work off the loop's core and its GIL.

    Errors are printed by the recorder process as they happen (``tactile-console: error:
    recording to ... failed: ...``) and returned by ``stop()``; the run goes on."""

    def __init__(self, loop, path: str | os.PathLike, realtime: bool, session: dict[str, Any],
                 events: list[dict[str, Any]] | None = None):
        self.path = Path(path)
        self.block = RecordRingBlock(create=True)
        ctx = mp.get_context("spawn")
        self._conn, child = ctx.Pipe(duplex=False)
        self.proc = ctx.Process(target=recorder_main, name="tactile-recorder", daemon=False,
                                args=(self.block.name, str(self.path), session, events or [], realtime,
                                      os.getpid(), child))
        self.proc.start()
        child.close()
        self.publisher = LoopPublisher(loop, self.block, realtime, alive=self.proc.is_alive)
        self.status: dict[str, Any] = {}
        self._wait_started()

    def _wait_started(self, timeout_s: float = 60.0) -> None:
        """Until the file is open (an unwritable path fails here, before the run starts)."""
        if self._conn.poll(timeout_s):
            try:
                self.status.update(self._conn.recv())
            except EOFError:
                self.status["error"] = "the recorder process stopped"
        else:
            self.status["error"] = "the recorder process did not start"
        if self.status.get("error"):
            self.block.failed = True

    @property
    def error(self) -> str | None:
        return self.status.get("error")

    def stop(self, timeout_s: float = 60.0) -> dict[str, Any]:
        self.block.done = True
        self.proc.join(timeout_s)
        if self.proc.is_alive():
            self.proc.terminate()
            self.proc.join(5)
            self.status.setdefault("error", f"the recorder did not finish {self.path} in {timeout_s:.0f} s")
        while self._conn.poll(0):
            try:
                self.status.update(self._conn.recv())
            except EOFError:
                break
        if self.proc.exitcode not in (0, None) and not self.status.get("error"):
            self.status["error"] = f"the recorder process failed (exit code {self.proc.exitcode})"
        self.status["loop_waited_s"] = round(self.publisher.waited_s, 3)
        self.block.close()
        return self.status


def recorder_main(block_name: str, path: str, session: dict[str, Any], events: list[dict[str, Any]],
                  realtime: bool, parent_pid: int, conn) -> None:
    """The recorder process of a headless run: ring -> MCAP until the run is done (or gone)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C stops the run, which then stops us
    block = RecordRingBlock(block_name)
    scene = session.get("scene") or []
    src = RingSource(block.ring, scene=lambda: scene, from_start=True)
    status: dict[str, Any] = {"path": path, "error": None}

    def failed(sink, msg):
        status["error"] = msg
        block.failed = True
        print(f"tactile-console: error: {msg}; the run goes on without recording", file=sys.stderr, flush=True)

    tap = Tap(src, on_error=failed)
    try:
        sink = McapSink(path, session=session)
    except RecordError as e:
        failed(None, str(e))
        conn.send(status)
        block.close()
        return
    conn.send({"started": True})
    tap.add_sink(sink)
    poll = POLL_S if realtime else 0.002
    gone = False
    while True:
        done = block.done
        tap.cycle()
        block.consumed = src.seen
        if events and tap.conv.last_ns:  # the run's own events, at the time of its first record
            for ev in events:
                tap.event(ev.get("kind", "event"), ev.get("text", ""), epoch=tap.conv.last_ns * 1e-9,
                          **{k: v for k, v in ev.items() if k not in ("kind", "text", "epoch")})
            events = []
        if done and src.seen >= block.ring.count:
            break
        if os.getppid() != parent_pid:  # the run was killed: write what is there, finish the file
            if gone:
                break
            gone = True
            continue
        if not tap.sinks and status["error"]:  # failed: keep consuming so the run never waits
            block.consumed = block.ring.count
        time.sleep(poll)
    errors = tap.close()
    if errors and not status["error"]:
        status["error"] = errors[0]
    status.update(messages=sink.messages, bytes=sink.size_bytes, duration_s=sink.duration_s,
                  records=tap.records, lost_records=src.lost, recorder_busy_s=round(tap.busy_s, 3))
    try:
        conn.send(status)
    except (OSError, EOFError):
        pass
    block.close()
