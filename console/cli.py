"""Command line: ``tactile-console`` (and ``python -m console``).

    tactile-console                      start the browser console on the simulation
    tactile-console serve [...]          the same, with options (--record DIR, --replay run.mcap,
                                         --foxglove [PORT], --params FILE.toml)
    tactile-console run --task edge-servo --duration 20 --metrics out.json [--realtime] [--seed N]
                         [--record run.mcap] [--params FILE.toml]
    tactile-console bench                per-stage costs and the headless real-time factor
    tactile-console tasks                list the task presets
    tactile-console export run.mcap --csv out.csv [--from S] [--to S] [--signals ...]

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

from console.presets import load_preset, preset_names

BACKENDS = ("sim",)


def make_backend(name: str, scene: str, seed: int | None, **options: Any):
    """Build the backend ``name`` for ``scene`` (the factory every run and the console use).

    sim: the MuJoCo plant (``backends/sim.py``); ``options`` go to ``SimBackend`` (``sensor``:
    ``SensorParams``; ``q0``: start posture)."""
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


def _build(name: str, options: dict, scene: str, seed: int | None):
    return make_backend(name, scene, seed, **dict(options))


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
    r.add_argument("--record", type=Path, metavar="RUN.mcap", help="record the run to this MCAP file")
    _add_params_option(r)

    s = sub.add_parser("serve", help="start the browser console")
    s.add_argument("--host", default="127.0.0.1", help="bind address (default 127.0.0.1)")
    s.add_argument("--port", type=_port, default=8080, help="port (default 8080)")
    s.add_argument("--task", default="edge-servo", choices=tasks, help="task preset (%(choices)s)")
    s.add_argument("--backend", default="sim", choices=BACKENDS, help="plant (%(choices)s)")
    s.add_argument("--seed", type=int, default=0)
    s.add_argument("--record", type=Path, metavar="DIR",
                   help="record the session to MCAP files in DIR from the start (the Record button toggles)")
    s.add_argument("--record-dir", type=Path, metavar="DIR",
                   help="where the Record button writes (default ./recordings, or the --record DIR)")
    s.add_argument("--replay", type=Path, metavar="RUN.mcap",
                   help="show this recording instead of a live loop (no control process, no physics)")
    s.add_argument("--foxglove", type=_port, nargs="?", const=8765, metavar="PORT",
                   help="stream live to the Foxglove app over its WebSocket protocol (default port 8765)")
    s.add_argument("--foxglove-host", default="127.0.0.1", metavar="HOST",
                   help="bind address of the Foxglove bridge (default 127.0.0.1)")
    _add_params_option(s)

    b = sub.add_parser("bench", help="print per-stage costs and the headless real-time factor")
    b.add_argument("--duration", type=_positive_float, default=10.0)

    sub.add_parser("tasks", help="list the task presets")

    e = sub.add_parser("export", help="export a recording as CSV")
    e.add_argument("recording", type=Path, help="an MCAP file written by --record")
    e.add_argument("--csv", type=Path, required=True, metavar="OUT.csv", help="the CSV file to write")
    e.add_argument("--from", dest="t_from", type=_nonneg_float, metavar="S",
                   help="first second (from the start of the recording)")
    e.add_argument("--to", dest="t_to", type=_nonneg_float, metavar="S", help="last second")
    e.add_argument("--signals", nargs="+", metavar="NAME",
                   help="signals (comma- or space-separated; default: s_hat, s_des, force, contact); "
                        "--signals list prints them")
    return p


def _nonneg_float(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not (math.isfinite(v) and v >= 0):
        raise argparse.ArgumentTypeError(f"{text!r} must be a number of seconds >= 0")
    return v


def _add_params_option(p: argparse.ArgumentParser) -> None:
    """``--params FILE.toml``: setpoints, P and switches, gains, impedance (console/params_file.py);
    its [task] table is for the task's own parameters."""
    if not any("--params" in a.option_strings for a in p._actions):
        p.add_argument("--params", type=Path, metavar="FILE.toml",
                       help="parameter file: [setpoints] [projection] [gains] [impedance] (and [task])")


def _load_params(args: argparse.Namespace) -> dict | None:
    """The validated ``--params`` file, or None; a bad file raises ValueError (exit 2) with the
    line and field at fault."""
    path = getattr(args, "params", None)
    if path is None:
        return None
    from console.params_file import load_params_file

    return load_params_file(path)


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

    params = _load_params(args)
    result = run_task(args.task, args.duration, backend_factory(args.backend), seed=args.seed,
                      realtime=args.realtime, record=args.record, params=params)
    m = result.metrics()
    print(_summary(m))
    rec = m.get("recording")
    status = 0
    if rec:
        if rec.get("error"):
            print(f"recording FAILED: {rec['error']}", file=sys.stderr)
            status = 1
        else:
            print(f"recorded {rec.get('duration_s', 0):.2f} s, {rec.get('messages', 0)} messages, "
                  f"{rec.get('bytes', 0) / 1e6:.2f} MB to {rec['path']}"
                  + (f" ({rec['lost_records']} records lost)" if rec.get("lost_records") else ""))
    if args.metrics:
        try:
            args.metrics.parent.mkdir(parents=True, exist_ok=True)
            args.metrics.write_text(json.dumps(m, indent=2, allow_nan=False, default=_json_default))
        except OSError as e:
            print(f"tactile-console: cannot write metrics to {args.metrics}: {e}", file=sys.stderr)
            return 1
        print(f"metrics written to {args.metrics}")
    return status


def _json_default(o):
    import numpy as np

    if isinstance(o, np.generic):
        return o.item()
    raise TypeError(f"cannot serialise {type(o).__name__}")


def cmd_tasks(_: argparse.Namespace) -> int:
    for name in preset_names():
        pre = load_preset(name)
        print(f"{name:16s} {pre.title}  (scene {pre.scene})")
    return 0


def cmd_bench(args: argparse.Namespace) -> int:
    from console.bench import main as bench_main

    return bench_main(backend_factory("sim"), args.duration)


def cmd_export(args: argparse.Namespace) -> int:
    from console.export import check_signals, export_csv, signal_list
    from console.playback import RecordingError

    names = None
    if args.signals:
        names = [n for part in args.signals for n in part.split(",") if n.strip()]
        if names == ["list"]:
            print(signal_list())
            return 0
        try:
            names = check_signals(names)
        except ValueError as e:
            print(f"tactile-console export: error: {e}", file=sys.stderr)
            return 2
    try:
        n = export_csv(args.recording, args.csv, names, args.t_from, args.t_to)
    except RecordingError as e:
        print(f"tactile-console export: error: {e}", file=sys.stderr)
        return 1
    except ValueError as e:
        print(f"tactile-console export: error: {e}", file=sys.stderr)
        return 2
    except OSError as e:
        print(f"tactile-console export: error: cannot write {args.csv}: {e.strerror or e}", file=sys.stderr)
        return 1
    print(f"{n} rows written to {args.csv}")
    return 0


def cmd_serve(args: argparse.Namespace) -> int:
    try:
        from panels.server import serve
    except ImportError as e:  # the console is not installed in this checkout
        print(f"tactile-console: the browser console is not available: {e}", file=sys.stderr)
        return 1
    params = _load_params(args)
    return serve(args.host, args.port, args.task, backend_factory(args.backend), args.backend, seed=args.seed,
                 record_dir=args.record or args.record_dir, record=args.record is not None,
                 foxglove_port=args.foxglove,
                 foxglove_host=args.foxglove_host, params=params, replay=args.replay)


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    argv = sys.argv[1:] if argv is None else argv
    if not argv:
        argv = ["serve"]
    args = parser.parse_args(argv)
    if args.cmd is None:
        parser.print_help()
        return 2
    handlers = {"run": cmd_run, "serve": cmd_serve, "bench": cmd_bench, "tasks": cmd_tasks, "export": cmd_export}
    try:
        return handlers[args.cmd](args)
    except ValueError as e:  # bad input that got past argparse: a message, no traceback
        print(f"tactile-console: error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130


if __name__ == "__main__":
    sys.exit(main())
