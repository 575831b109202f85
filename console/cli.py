"""Command line: ``tactile-console`` (and ``python -m console``).

    tactile-console                      start the browser console on the simulation
    tactile-console serve [...]          the same, with options
    tactile-console run --task edge-servo --duration 20 --metrics out.json [--realtime] [--seed N]
                        [--set NAME=VALUE ...] [--params FILE.toml]
    tactile-console bench                per-stage costs and the headless real-time factor
    tactile-console tasks [--params]     list the task presets (and their parameters)
    tactile-console results [--tasks ...] run every task and regenerate docs/results.md
    tactile-console calibrate            measure the pad's compliance (static/calibration/)

This module is the composition root: the only place in ``console/`` that names concrete
backends (``make_backend``) and the browser console (``panels.server``). Everything else in
``console/`` is the controller core and knows neither.
"""
from __future__ import annotations

import argparse
import functools
import json
import math
import sys
from pathlib import Path
from typing import Any

from console.presets import load_params_toml, load_preset, parse_assignments, preset_names

BACKENDS = ("sim",)


def make_backend(name: str, scene: str, seed: int | None, **options: Any):
    """Build the backend ``name`` for ``scene`` (the factory every run and the console use).

    sim: the MuJoCo plant (``backends/sim.py``); ``options`` go to ``SimBackend`` (``sensor``:
    ``SensorParams``; ``q0``: start posture; ``scene_options``: the task's scene changes)."""
    if name == "sim":
        from backends.sim import SimBackend
        from backends.sim_sensor import SensorParams

        sensor = options.pop("sensor", None) or SensorParams(seed=seed)
        return SimBackend(scene, sensor, seed=seed, **options)
    raise ValueError(f"unknown backend {name!r}; valid: {', '.join(BACKENDS)}")


def backend_factory(name: str, **options: Any):
    """``factory(scene, seed)`` for the backend ``name`` (picklable, for the control process)."""
    if name not in BACKENDS:
        raise ValueError(f"unknown backend {name!r}; valid: {', '.join(BACKENDS)}")
    return functools.partial(_build, name, options)


def _build(name: str, options: dict, scene: str, seed: int | None, scene_options: dict | None = None):
    opts = dict(options)
    if scene_options:
        opts["scene_options"] = dict(scene_options)
    return make_backend(name, scene, seed, **opts)


class _Parser(argparse.ArgumentParser):
    """argparse that exits with status 2 and a one-line message (no traceback)."""

    def error(self, message: str) -> None:  # noqa: D401
        self.print_usage(sys.stderr)
        self.exit(2, f"{self.prog}: error: {message}\n")


def _positive_float(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not (math.isfinite(v) and v > 0):
        raise argparse.ArgumentTypeError(f"{text!r} must be a positive number")
    return v


def _port(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a port number") from None
    if not 0 <= v <= 65535:
        raise argparse.ArgumentTypeError(f"port {v} is outside 0-65535")
    return v


def build_parser() -> argparse.ArgumentParser:
    tasks = preset_names()
    p = _Parser(prog="tactile-console", description="Tactile servoing lab console (KUKA LWR 4+ with a Weiss WTS-0614).")
    sub = p.add_subparsers(dest="cmd", parser_class=_Parser)

    r = sub.add_parser("run", help="run a task headless and print a summary")
    r.add_argument("--task", default="edge-servo", choices=tasks, help="task preset (%(choices)s)")
    r.add_argument("--duration", type=_positive_float, default=20.0, help="simulated seconds (default 20)")
    r.add_argument("--metrics", type=Path, help="write the metrics JSON here")
    r.add_argument("--realtime", action="store_true", help="pace the simulation to the wall clock")
    r.add_argument("--seed", type=int, default=0, help="random seed of the sensor noise (default 0)")
    r.add_argument("--backend", default="sim", choices=BACKENDS, help="plant (%(choices)s)")
    _task_value_args(r)

    s = sub.add_parser("serve", help="start the browser console")
    s.add_argument("--host", default="127.0.0.1", help="bind address (default 127.0.0.1)")
    s.add_argument("--port", type=_port, default=8080, help="port (default 8080)")
    s.add_argument("--task", default="edge-servo", choices=tasks, help="task preset (%(choices)s)")
    s.add_argument("--backend", default="sim", choices=BACKENDS, help="plant (%(choices)s)")
    s.add_argument("--seed", type=int, default=0)
    _task_value_args(s)

    b = sub.add_parser("bench", help="print per-stage costs and the headless real-time factor")
    b.add_argument("--duration", type=_positive_float, default=10.0)

    t = sub.add_parser("tasks", help="list the task presets")
    t.add_argument("--params", action="store_true", help="also list each task's parameters")

    res = sub.add_parser("results", help="run every task and regenerate docs/results.md with plots")
    res.add_argument("--tasks", nargs="*", help="only these tasks (default: all with a results entry)")
    res.add_argument("--out", type=Path, default=Path("docs"), help="where results.md and the plots go")

    sub.add_parser("calibrate", help="measure the pad's compliance on the stiffened rod (static/calibration/)")
    return p


def _task_value_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--set", action="append", default=[], metavar="NAME=VALUE",
                   help="set a task parameter (repeatable; `tactile-console tasks --params` lists them)")
    p.add_argument("--params", type=Path, metavar="FILE.toml", help="task parameters from a TOML file ([task] table)")


def task_values(args: argparse.Namespace) -> dict:
    """Task parameter values from ``--params FILE.toml`` then ``--set NAME=VALUE`` (which wins),
    checked against the task's declared names and ranges (``ValueError`` names the one at fault)."""
    values: dict = {}
    if getattr(args, "params", None):
        values.update(load_params_toml(args.params))
    values.update(parse_assignments(getattr(args, "set", None)))
    load_preset(args.task, values)  # validates every name and value
    return values


def _summary(m: dict) -> str:
    lines = [f"task {m['task']}  backend {m['backend']}  seed {m['seed']}",
             f"simulated {m['sim_time_s']:.2f} s in {m['wall_time_s']:.2f} s wall  ({m['realtime_factor']:.1f}x real time)"]
    for name, v in m["final"].items():
        lines.append(f"  {name:8s} final {v['value']:+9.4f}   setpoint {v['setpoint']:+9.4f}")
    st = m["settle_time_s"]
    lines.append(f"settled: {'yes, after %.2f s of servoing' % st if st is not None else 'no'}")
    lines.append(f"max force {m['max_force_n']:.2f} N   contact lost: {'yes' if m['contact_lost'] else 'no'}   "
                 f"safety: {m['safety']['state']} {m['safety']['reason']}")
    t = m["timing"]
    if t.get("ticks"):
        lines.append(f"tick compute mean {t['compute_mean_us']:.0f} us, p99 {t['compute_p99_us']:.0f} us"
                     + (f"; lateness p99 {t['late_p99_ms']:.3f} ms, overruns {t['overruns']}" if m["realtime"] else ""))
    return "\n".join(lines)


def cmd_run(args: argparse.Namespace) -> int:
    from console.runner import run_task

    preset = load_preset(args.task, task_values(args))
    result = run_task(preset, args.duration, backend_factory(args.backend), seed=args.seed,
                      realtime=args.realtime)
    m = result.metrics()
    print(_summary(m))
    if args.metrics:
        try:
            args.metrics.parent.mkdir(parents=True, exist_ok=True)
            args.metrics.write_text(json.dumps(_finite(m), indent=2, allow_nan=False, default=_json_default))
        except OSError as e:
            print(f"tactile-console: cannot write metrics to {args.metrics}: {e}", file=sys.stderr)
            return 1
        print(f"metrics written to {args.metrics}")
    return 0


def _finite(o):
    """NaN and inf become null: the metrics file is strict JSON."""
    if isinstance(o, float) and not math.isfinite(o):
        return None
    if isinstance(o, dict):
        return {k: _finite(v) for k, v in o.items()}
    if isinstance(o, (list, tuple)):
        return [_finite(v) for v in o]
    return o


def _json_default(o):
    import numpy as np

    if isinstance(o, np.generic):
        return o.item()
    raise TypeError(f"cannot serialise {type(o).__name__}")


def cmd_tasks(args: argparse.Namespace) -> int:
    for name in preset_names():
        pre = load_preset(name)
        print(f"{name:22s} {pre.title}  (scene {pre.scene})")
        if getattr(args, "params", False):
            for p in pre.params.values():
                print(f"    --set {p.name}={p.default!r:<8}  {p.range_text():24s} {p.help}")
    return 0


def cmd_results(args: argparse.Namespace) -> int:
    from console.results import main as results_main

    return results_main(backend_factory("sim"), args.out, args.tasks)


def cmd_calibrate(_: argparse.Namespace) -> int:
    from console.calibration import calibrate_pad_compliance
    from console.estimators import CALIBRATION_DIR

    pc = calibrate_pad_compliance(backend_factory("sim"))
    path = CALIBRATION_DIR / "pad_compliance.json"
    pc.save(path)
    print(f"pad compliance: {len(pc.force_n)} points, sink {1e3 * pc.sink_m[-1]:.3f} mm at "
          f"{pc.force_n[-1]:.1f} N; written to {path}")
    return 0


def cmd_bench(args: argparse.Namespace) -> int:
    from console.bench import main as bench_main

    return bench_main(backend_factory("sim"), args.duration)


def cmd_serve(args: argparse.Namespace) -> int:
    try:
        from panels.server import serve
    except ImportError as e:  # the console is not installed in this checkout
        print(f"tactile-console: the browser console is not available: {e}", file=sys.stderr)
        return 1
    return serve(args.host, args.port, args.task, backend_factory(args.backend), args.backend, seed=args.seed,
                 task_values=task_values(args))


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    argv = sys.argv[1:] if argv is None else argv
    if not argv:
        argv = ["serve"]
    args = parser.parse_args(argv)
    if args.cmd is None:
        parser.print_help()
        return 2
    handlers = {"run": cmd_run, "serve": cmd_serve, "bench": cmd_bench, "tasks": cmd_tasks,
                "results": cmd_results, "calibrate": cmd_calibrate}
    try:
        return handlers[args.cmd](args)
    except ValueError as e:  # bad input that got past argparse: a message, no traceback
        print(f"tactile-console: error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130


if __name__ == "__main__":
    sys.exit(main())
