"""Tune throughput: the same 16 trials with 1 and with 2 workers in one run, and the overhead per
trial against plain runs (docs/performance.md, README "Performance").

    python -m bench.tune_bench [--duration 4] [--task edge-servo]

The 16 trials are a 4 x 4 grid over kp_alpha and ki_alpha of edge-servo, one seed each, on one
embedded Ray with 2 CPUs (``console.runs.tune.start_ray``); first a warm-up of 2 trials (worker
imports, compiled-kernel caches), then the grid with at most 2, 1, 1 and 2 trials at a time (alternated; the faster run of each
kept), so that a load that changes during the run hits both alike.
"Plain" is the same 16 runs one after the other in this process (``run_task``, what a trial
does without Ray), and once ``tactile-console run`` as a fresh process (interpreter start and
imports included), the way an operator would run one by hand. "Machine ceiling": the same
plain runs in one process alone and in two processes at once, without Ray, which bounds what a
second worker can give on this machine.
"""
from __future__ import annotations

import argparse
import io
import json
import os
import subprocess
import sys
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

from console.cli import backend_factory
from console.runs.tune import Progress, TuneSpec, evaluate, run_trials, start_ray
from console.runs.tune_space import parse_param
from console.tasks.presets import load_preset

GRID = {"kp_alpha": (0.1, 0.2, 0.3, 0.4), "ki_alpha": (0.25, 0.5, 1.0, 1.5)}


CEILING_RUNS = 6


def _plain_runs(task: str, duration: float, n: int) -> float:
    """``n`` plain runs of ``task`` one after the other in this process (after a warm-up); wall s."""

    factory = backend_factory("sim")
    evaluate(task, {}, [0], duration, "settle_time_s", factory)
    t0 = time.perf_counter()
    for i in range(n):
        evaluate(task, {}, [i], duration, "settle_time_s", factory)
    return time.perf_counter() - t0


def machine_ceiling(task: str, duration: float) -> dict:
    """What a second core gives the simulation itself, with no Ray: the same plain runs in one
    process alone, then in each of two processes at once. Two simulations that slow each
    other down (shared caches, memory bandwidth, a host's hyperthreads under the 2 vCPUs)
    bound any 2-worker speed-up: at most 2 t_one / t_two."""

    with ProcessPoolExecutor(2) as pool:
        one = pool.submit(_plain_runs, task, duration, CEILING_RUNS).result()
        two = max(f.result() for f in [pool.submit(_plain_runs, task, duration, CEILING_RUNS) for _ in range(2)])
    return {"runs": CEILING_RUNS, "one_s": one, "two_s": two, "speedup": 2.0 * one / two}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=4.0, help="simulated seconds per run (default 4)")
    ap.add_argument("--task", default="edge-servo")
    ap.add_argument("--json", type=Path, default=None, help="write the figures here")
    args = ap.parse_args(argv)


    factory = backend_factory("sim")
    pre = load_preset(args.task)
    space = [parse_param(f"{k}={','.join(map(str, v))}", pre, grid=True) for k, v in GRID.items()]
    tmp = Path(tempfile.mkdtemp(prefix="tune-bench-"))
    load0 = os.getloadavg()

    # plain: the 16 runs one after the other in this process (after one warm-up run)
    evaluate(args.task, {"kp_alpha": 0.2, "ki_alpha": 0.5}, [0], args.duration, "settle_time_s", factory)
    t0 = time.perf_counter()
    sim_wall = 0.0
    for a in GRID["kp_alpha"]:
        for b in GRID["ki_alpha"]:
            r = evaluate(args.task, {"kp_alpha": a, "ki_alpha": b}, [0], args.duration, "settle_time_s", factory)
            sim_wall += sum(x.get("wall_s", 0.0) for x in r["runs"])
    plain = time.perf_counter() - t0
    t0 = time.perf_counter()
    subprocess.run([sys.executable, "-m", "console", "run", "--task", args.task, "--duration", str(args.duration)],
                   check=True, capture_output=True, env=dict(os.environ, TACTILE_CONTROL_RT="0"))
    cli_run = time.perf_counter() - t0

    ceiling = machine_ceiling(args.task, args.duration)
    print(f"machine ceiling without Ray: {CEILING_RUNS} plain runs in one process {ceiling['one_s']:.1f} s, "
          f"in each of two processes at once {ceiling['two_s']:.1f} s: at most {ceiling['speedup']:.2f}x from a "
          f"second worker", flush=True)

    start_ray(None, 2)
    figures: dict[str, float] = {}
    trial_wall: dict[str, float] = {}
    # alternated (2, 1, 1, 2) and the faster of each kept: a loaded machine's swings hit both alike
    for label, workers, grid in (("warm-up", 2, {"kp_alpha": (0.2,), "ki_alpha": (0.5, 1.0)}),
                                 ("2 workers", 2, None), ("1 worker", 1, None), ("1 worker", 1, None),
                                 ("2 workers", 2, None)):
        sp = space if grid is None else [parse_param(f"{k}={','.join(map(str, v))}", pre, grid=True)
                                         for k, v in grid.items()]
        spec = TuneSpec(args.task, sp, seeds=(0,), duration_s=args.duration, grid=True, out=tmp / label.replace(" ", "-"))
        spec.out.mkdir(parents=True, exist_ok=True)
        n = 1
        for s in sp:
            n *= len(s.values)
        progress = Progress(spec, n, io.StringIO())
        t0 = time.perf_counter()
        run_trials(spec, factory, workers, progress)
        wall = time.perf_counter() - t0
        assert len(progress.trials) == n, f"{label}: {len(progress.trials)} of {n} trials"
        med = sorted(t["wall_s"] for t in progress.trials)[n // 2]
        if wall < figures.get(label, float("inf")):
            figures[label], trial_wall[label] = wall, med
        print(f"{label}: {n} trials in {wall:.1f} s ({wall / n:.2f} s per trial; a trial's own runs {med:.2f} s, "
              f"median)", flush=True)
    import ray  # lazy: Ray starts only for a tune, and costs ~1 s to import

    ray.shutdown()
    one, two = figures["1 worker"], figures["2 workers"]
    out = {"task": args.task, "trials": 16, "duration_s": args.duration, "one_worker_s": one, "two_workers_s": two,
           "speedup": one / two, "plain_16_runs_s": plain, "plain_sim_wall_s": sim_wall,
           "overhead_per_trial_s": (one - plain) / 16.0, "cli_run_s": cli_run,
           "overhead_vs_cli_run_s": one / 16.0 - cli_run, "trial_runs_median_s": trial_wall, "cpus": os.cpu_count(), "load_before": load0,
           "load_after": os.getloadavg(), "ceiling": ceiling}
    print(f"speed-up 2 workers / 1 worker: {out['speedup']:.2f}x (target >= 1.6x on 2 cores; "
          f"{out['speedup'] / ceiling['speedup']:.0%} of this machine's ceiling of {ceiling['speedup']:.2f}x)")
    print(f"plain: 16 runs in {plain:.1f} s in one process ({plain / 16:.2f} s each); "
          f"one `tactile-console run` process {cli_run:.1f} s")
    print(f"overhead per trial (1 worker) against the plain in-process run: {out['overhead_per_trial_s']:+.2f} s; "
          f"against a `tactile-console run` process: {out['overhead_vs_cli_run_s']:+.2f} s")
    print(f"load average before {load0[0]:.1f}, after {out['load_after'][0]:.1f} (2 cores)")
    if args.json:
        args.json.write_text(json.dumps(out, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
