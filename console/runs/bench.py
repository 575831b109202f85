"""Benchmark of the headless core: per-stage costs and the real-time factor, and with
``--console`` the console's rows (issue 22's table, each row with its target).

    tactile-console bench [--duration 10] [--console [--console-duration 40] [--floor]]

Stages are timed on the states of a real edge-servo run (pad pressing the rod), each over
many repetitions, then the whole task runs headless and its real-time factor is printed.
The backend's own stages (a physics step, the simulated sensor) come from its
``stage_costs(n)`` if it has one. The paced figures (the tick, and the backend's
``paced_stage_costs``, once a 1 ms period) are taken last: after a paced loop the back-to-back
figures and the real-time factor read high for a while (docs/performance.md). Issue 22's rows
(``ISSUE_ROWS``): the whole tick against ``mj_step`` in contact, the real-time factor, the
impedance torque, the Gaussian image and the sensor sample; ``--console`` then runs ``python -m bench.console_bench`` (the console with
a software-rendered headless Chromium; Playwright and Chromium needed) and prints its rows:
the control process's compute per tick against the headless tick measured just before, the
state -> browser latency (and its stages), the ticks over 1 ms late (``--floor``: beside a
trivial SCHED_FIFO loop, the machine's floor). No test asserts a time.
"""
from __future__ import annotations

import copy
import json
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

from console.runtime.backend import BackendFactory
from console.runtime.loop import ControlLoop
from console.model.gaussian_image import GaussianImageParams, GaussianImager
from console.runs.runner import run_task
from console.runtime.timing import cost_us, paced_cost_us  # runtime's: a backend's stage_costs use them too

__all__ = ["ISSUE_ROWS", "STAGE_TARGETS_US", "console_rows", "cost_us", "headless_rows", "headless_ticks", "main",
           "paced_costs", "stage_costs"]

# issue 22: the stages with a target of their own, microseconds per call
STAGE_TARGETS_US = {"impedance torque (per tick)": 4.0, "gaussian image 0.5 mm (per frame)": 30.0,
                    "sensor sample (per frame)": 15.0}
# issue 22's table: (row, target as printed)
ISSUE_ROWS = {
    "tick": ("headless edge-servo tick / mj_step in contact", "<= 2.5x"),
    "rtf": ("headless real-time factor, edge-servo", ">= 35x"),
    "torque": ("impedance torque per tick", "<= 4 us"),
    "gauss": ("Gaussian image, WTS at 0.5 mm px, per frame", "<= 30 us"),
    "sample": ("sensor sample per frame", "<= 15 us"),
    "console": ("console control process tick compute, browser attached", "<= 2.5x the headless tick"),
    "latency": ("state -> browser latency, software Chromium", "p50 <= 40, p95 <= 100 ms"),
    "late": ("1 kHz ticks over 1 ms late, browser attached", "at the machine's floor"),
}
ROOT = Path(__file__).resolve().parents[2]
PACED_TICK = "whole tick, paced at 1 kHz (mean)"


def stage_costs(backend_factory: BackendFactory, n: int = 3000) -> tuple[dict[str, float], ControlLoop]:
    """Microseconds per call of each stage, back to back, on a state of a servoing run; and the
    run's loop, for ``paced_costs`` (taken after the real-time run: a paced loop slows what
    follows it for a while)."""
    r = run_task("edge-servo", 6.0, backend_factory, seed=0)
    loop = r.loop
    b = loop.backend
    st = b.read_state()
    q, qd = st.q.copy(), st.qd.copy()
    frame = loop.last_frame.copy()
    kin = loop.impedance.kinematics(q, qd)
    p, R = kin.p.copy(), kin.R.copy()
    imp = loop.impedance
    # a whole tick in steady servoing, on the live loop (plant, sensor at 100 Hz, control): first,
    # before anything below runs, and back to back (a paced loop before it reads high for a while)
    costs = {"whole tick (mean)": cost_us(loop.tick, n)}
    # the stateful stages on copies: n servo updates with one error would wind the live servo's
    # integral up and move its setpoint, and the ticks measured after would follow that transient
    extractor, servo, safety = (copy.deepcopy(x) for x in (loop.extractor, loop.servo, loop.safety))
    costs.update({
        "features (per frame)": cost_us(lambda: extractor.extract(frame), n),
        "servo law (per frame)": cost_us(lambda: servo.update(loop.s_hat, loop.s_des, loop.P, p, R), n),
        "kinematics (per tick)": cost_us(lambda: imp.kinematics(q, qd), n),
        "impedance torque (per tick)": cost_us(lambda: imp.torque(q, qd, p, R), n),
        "safety check (per tick)": cost_us(lambda: safety.violation(q, p, 5.0), n),
    })

    gim, g3 = GaussianImager(b.layout, GaussianImageParams(pixel_mm=0.5)), np.zeros(3)
    costs["gaussian image 0.5 mm (per frame)"] = cost_us(lambda: gim.features(frame, g3), n)
    if hasattr(b, "stage_costs"):
        costs.update(b.stage_costs(n))
    return costs, loop


def paced_costs(loop: ControlLoop, n: int = 3000) -> dict[str, float]:
    """The tick once a 1 ms period, as the console's control process runs it (a sleep between),
    and the backend's paced stages (``paced_stage_costs``), microseconds per call."""
    costs = {PACED_TICK: paced_cost_us(loop.tick, n, loop.dt)}
    if hasattr(loop.backend, "paced_stage_costs"):
        costs.update(loop.backend.paced_stage_costs(n // 3))
    return costs


def headless_ticks(backend_factory: BackendFactory, duration_s: float = 6.0, n: int = 2000) -> dict[str, float]:
    """The headless edge-servo tick, as issue 22's console row compares with: a ``duration_s``
    run's mean compute per tick (``run_tick_mean_us``, the figure ``tactile-console bench`` takes),
    then on its last state the tick back to back (``tick_mean_us``) and once a 1 ms period
    (``paced_tick_mean_us``). ``bench.console_bench`` measures it just before the console."""
    r = run_task("edge-servo", duration_s, backend_factory, seed=0)
    loop = r.loop
    return {"run_tick_mean_us": float(r.metrics()["timing"]["compute_mean_us"]),
            "tick_mean_us": cost_us(loop.tick, n), "paced_tick_mean_us": paced_cost_us(loop.tick, n, loop.dt)}


def _print_costs(costs: dict[str, float]) -> None:
    for name, us in costs.items():
        target = STAGE_TARGETS_US.get(name)
        mark = "" if target is None else f"   target <= {target:g} us: {'met' if us <= target else 'NOT met'}"
        print(f"  {name:34s} {us:8.1f}{mark}")


def _row(key: str, value: str, met: bool | None) -> str:
    name, target = ISSUE_ROWS[key]
    mark = "" if met is None else ("met" if met else "NOT met")
    return f"  {name:70s} {value:>26s}   target {target}: {mark}"


def headless_rows(costs: dict[str, float], m: dict) -> tuple[list[str], float]:
    """Issue 22's headless rows, and the headless tick (the run's mean compute per tick, us)."""
    tick, step = costs["whole tick (mean)"], costs.get("mj_step (per tick)", float("nan"))
    rtf = m["realtime_factor"]
    run_tick = m["timing"]["compute_mean_us"]
    rows = [_row("tick", f"{tick:.1f} / {step:.1f} us = {tick / step:.2f}x", tick / step <= 2.5),
            _row("rtf", f"{rtf:.1f}x", rtf >= 35.0)]
    for key, stage in (("torque", "impedance torque (per tick)"), ("gauss", "gaussian image 0.5 mm (per frame)"),
                       ("sample", "sensor sample (per frame)")):
        if stage in costs:
            rows.append(_row(key, f"{costs[stage]:.1f} us", costs[stage] <= STAGE_TARGETS_US[stage]))
    return rows, run_tick


def console_rows(res: dict, headless_tick_us: float, paced_tick_us: float = float("nan")) -> list[str]:
    """Issue 22's console rows from a ``bench.console_bench --json`` result; ``paced_tick_us``:
    the headless tick paced at 1 kHz (the same loop with a period's sleep between ticks)."""
    lp = res.get("loop", {})
    comp, tick = lp.get("compute_mean_us", float("nan")), lp.get("tick_mean_us", float("nan"))
    ratio = comp / headless_tick_us
    rows = [_row("console", f"{comp:.0f} us = {ratio:.1f}x {headless_tick_us:.0f} us", ratio <= 2.5),
            f"  {'':70s} (the control tick {tick:.0f} us, the process's own work {comp - tick:.0f} us)"]
    if np.isfinite(paced_tick_us):
        rows.append(f"  {'':70s} ({comp / paced_tick_us:.2f}x the headless tick paced at 1 kHz, "
                    f"{paced_tick_us:.0f} us)")
    L = res.get("state_to_browser_latency_ms")
    if L:
        rows.append(_row("latency", f"p50 {L['p50']:.0f}, p95 {L['p95']:.0f} ms", L["p50"] <= 40 and L["p95"] <= 100))
    share = lp.get("over_1ms_share", float("nan"))
    fl = res.get("floor_loop")
    if fl:
        rows.append(_row("late", f"{100 * share:.3f} % (floor {100 * fl['over_1ms_share']:.3f} %)",
                         share <= fl["over_1ms_share"]))
    else:
        rows.append(_row("late", f"{100 * share:.3f} %", None) + "(--floor measures the floor)")
    return rows


def run_console_bench(duration_s: float, floor: bool) -> dict | None:
    """``python -m bench.console_bench`` as a subprocess; its JSON result (None if it failed)."""
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "console.json"
        cmd = [sys.executable, "-m", "bench.console_bench", "--duration", str(duration_s), "--json", str(out),
               "--no-headless"]  # the headless tick: measured by the caller just before
        if floor:
            cmd.append("--floor")
        print(f"console bench: {' '.join(cmd[1:])}", flush=True)
        done = subprocess.run(cmd, cwd=ROOT)
        if not out.exists():
            print(f"console bench failed (exit code {done.returncode})")
            return None
        return json.loads(out.read_text())


def main(backend_factory: BackendFactory, duration_s: float = 10.0, console: bool = False,
         console_duration_s: float = 40.0, floor: bool = False) -> int:
    print("per-stage cost, microseconds per call (edge-servo state, pad on the rod)")
    costs, loop = stage_costs(backend_factory)
    _print_costs(costs)
    tick = costs["whole tick (mean)"]
    per_tick = {k: v for k, v in costs.items() if "per tick" in k}
    per_frame = {k: v / 10.0 for k, v in costs.items() if "per frame" in k}
    print("share of a tick: " + ", ".join(f"{k.split(' (')[0]} {100 * v / tick:.0f}%"
                                           for k, v in {**per_tick, **per_frame}.items()))
    r = run_task("edge-servo", duration_s, backend_factory, seed=0)
    m = r.metrics()
    print(f"edge-servo headless: {m['sim_time_s']:.1f} s simulated in {m['wall_time_s']:.2f} s "
          f"= {m['realtime_factor']:.1f}x real time (tick mean {m['timing']['compute_mean_us']:.0f} us, "
          f"p99 {m['timing']['compute_p99_us']:.0f} us)")
    paced = paced_costs(loop)
    print("paced at 1 kHz, as the console's control process runs (after the figures above):")
    _print_costs(paced)
    costs.update(paced)
    print(f"targets: features <= 50 us: {costs['features (per frame)']:.0f} us; "
          f"tick <= 100 us: {tick:.0f} us; >= 10x real time: {m['realtime_factor']:.1f}x")
    rows, headless_tick = headless_rows(costs, m)
    print("issue 22:")
    print("\n".join(rows))
    if console:
        res = run_console_bench(console_duration_s, floor)
        if res is None:
            return 1
        print(f"issue 22, console rows (the headless tick: the run above, {headless_tick:.0f} us a tick):")
        print("\n".join(console_rows(res, headless_tick, costs[PACED_TICK])))
    return 0
