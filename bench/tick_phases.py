"""Benchmark: where the headless edge-servo tick's time goes, by the tick's place in the frame period.

    python -m bench.tick_phases [--ticks 20000] [--bursts] [--json out.json]

The simulated WTS-0614 gives a frame every 10th tick, so the ticks of one frame period differ:
the tick whose ``mj_step`` completes a frame also samples the sensor (``SimBackend._sample``),
the next one works on the frame (features, s_hat, the servo law, the history row), and every
20th tick the impedance refreshes its damping and null-space projector. The loop of a finished
edge-servo run (pad on the rod) ticks ``--ticks`` times back to back; each tick is timed on its
own and put in its class. Printed: each class's median, its excess over a plain tick, the mean
tick and ``mj_step`` on a copy of the state, so a change to one stage shows as a ratio in the
same run. The mean is what ``tactile-console bench``'s "whole tick" and real-time factor see.

``--bursts``: the same loop paced at 1 kHz in bursts of N ticks every N ms (N = 1, 2, 4, 5, 10),
the mean compute per tick and that of each burst's first tick: whether running a simulation's
ticks in bursts would bring the console's paced tick near the back-to-back one
(docs/performance.md, "The tactile frame's tick in compiled calls"). No test asserts a time.
"""
from __future__ import annotations

import argparse
import json
import time
import timeit

import numpy as np

from console.cli import backend_factory
from console.runtime.pacer import Pacer
from console.runs.runner import run_task


def tick_classes(loop, n: int) -> dict[str, float]:
    """Median microseconds of the plain tick and each special tick's excess over it; the mean."""
    b, imp = loop.backend, loop.impedance
    clock = time.perf_counter_ns
    us = np.zeros(n)
    samples, frames, refresh = (np.zeros(n, dtype=bool) for _ in range(3))
    for i in range(n):
        f0, steps = loop.frames, b._steps
        refresh[i] = imp._tick % imp.params.slow_every == 0
        t0 = clock()
        loop.tick()
        us[i] = (clock() - t0) * 1e-3
        samples[i] = (steps + 1) % b._steps_per_frame == 0
        frames[i] = loop.frames != f0
    plain = ~(samples | frames | refresh)
    base = float(np.median(us[plain]))
    return {"plain tick (median)": base,
            "+ sensor sample": float(np.median(us[samples & ~frames & ~refresh])) - base,
            "+ frame (features, servo, history)": float(np.median(us[frames & ~refresh])) - base,
            "+ frame and slow refresh": float(np.median(us[frames & refresh])) - base,
            "tick (mean)": float(us.mean())}


def bursts(loop, n: int = 3000, sizes: tuple[int, ...] = (1, 2, 4, 5, 10)) -> dict[int, tuple[float, float]]:
    """Per burst size N: (mean us per tick, mean us of a burst's first tick), N ticks every N ms."""
    clock, out = time.perf_counter, {}
    for N in sizes:
        pacer, us = Pacer(N * loop.dt), []
        for _ in range(n // N):
            pacer.wait()
            for _ in range(N):
                t0 = clock()
                loop.tick()
                us.append((clock() - t0) * 1e6)
            pacer.done()
        a = np.array(us)
        out[N] = (float(a.mean()), float(a[::N].mean()))
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--ticks", type=int, default=20000)
    ap.add_argument("--bursts", action="store_true", help="also the paced loop in bursts of N ticks")
    ap.add_argument("--json", help="write the figures here")
    a = ap.parse_args(argv)
    if a.ticks < 200:
        ap.error(f"--ticks must be at least 200 (20 frame periods), got {a.ticks}")
    r = run_task("edge-servo", 3.0, backend_factory("sim"), seed=0)
    loop = r.loop
    res: dict = {"classes_us": tick_classes(loop, a.ticks)}
    step = loop.backend._step_on_a_copy()
    res["mj_step_us"] = min(timeit.repeat(step, number=3000, repeat=3)) / 3000 * 1e6
    for name, v in res["classes_us"].items():
        print(f"  {name:38s} {v:7.1f} us")
    mean, mj = res["classes_us"]["tick (mean)"], res["mj_step_us"]
    print(f"  {'mj_step on a copy (best of 3)':38s} {mj:7.1f} us   tick / mj_step {mean / mj:.2f}x")
    if a.bursts:
        res["bursts_us"] = bursts(loop)
        for N, (m, first) in res["bursts_us"].items():
            print(f"  paced, {N:2d} ticks every {N:2d} ms: {m:6.1f} us a tick, the burst's first {first:6.1f} us")
    if a.json:
        with open(a.json, "w") as f:
            json.dump(res, f, indent=1)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
