"""Benchmark of the headless core: per-stage costs and the real-time factor.

    tactile-console bench [--duration 10]

Stages are timed on the states of a real edge-servo run (pad pressing the rod), each over
many repetitions, then the whole task runs headless and its real-time factor is printed.
The backend's own stages (a physics step, the simulated sensor) come from its
``stage_costs(n)`` if it has one. Targets: features <= 50 us per frame, a whole 1 kHz tick
(plant, sensor, impedance) <= 100 us, edge-servo headless >= 10x real time; issue 22's per-stage
targets are printed beside their rows (``STAGE_TARGETS_US``).
"""
from __future__ import annotations

import numpy as np

from console.runtime.backend import BackendFactory
from console.model.gaussian_image import GaussianImageParams, GaussianImager
from console.runs.runner import run_task
from console.runtime.timing import cost_us  # its home is runtime: a backend's stage_costs use it too

__all__ = ["STAGE_TARGETS_US", "cost_us", "main", "stage_costs"]

# issue 22: the stages with a target of their own, microseconds per call
STAGE_TARGETS_US = {"impedance torque (per tick)": 4.0, "gaussian image 0.5 mm (per frame)": 30.0}


def stage_costs(backend_factory: BackendFactory, n: int = 3000) -> dict[str, float]:
    """Microseconds per call of each stage, on a state of a servoing run."""
    r = run_task("edge-servo", 6.0, backend_factory, seed=0)
    loop = r.loop
    b = loop.backend
    st = b.read_state()
    q, qd = st.q.copy(), st.qd.copy()
    frame = loop.last_frame.copy()
    kin = loop.impedance.kinematics(q, qd)
    p, R = kin.p.copy(), kin.R.copy()
    imp = loop.impedance
    costs = {
        "features (per frame)": cost_us(lambda: loop.extractor.extract(frame), n),
        "servo law (per frame)": cost_us(lambda: loop.servo.update(loop.s_hat, loop.s_des, loop.P, p, R), n),
        "kinematics (per tick)": cost_us(lambda: imp.kinematics(q, qd), n),
        "impedance torque (per tick)": cost_us(lambda: imp.torque(q, qd, p, R), n),
        "safety check (per tick)": cost_us(lambda: loop.safety.violation(q, p, 5.0), n),
    }

    gim, g3 = GaussianImager(b.layout, GaussianImageParams(pixel_mm=0.5)), np.zeros(3)
    costs["gaussian image 0.5 mm (per frame)"] = cost_us(lambda: gim.features(frame, g3), n)
    if hasattr(b, "stage_costs"):
        costs.update(b.stage_costs(n))
    # a whole tick in steady servoing, on the live loop (plant, sensor at 100 Hz, control)
    costs["whole tick (mean)"] = cost_us(loop.tick, n)
    return costs


def main(backend_factory: BackendFactory, duration_s: float = 10.0) -> int:
    print("per-stage cost, microseconds per call (edge-servo state, pad on the rod)")
    costs = stage_costs(backend_factory)
    for name, us in costs.items():
        target = STAGE_TARGETS_US.get(name)
        mark = "" if target is None else f"   target <= {target:g} us: {'met' if us <= target else 'NOT met'}"
        print(f"  {name:34s} {us:8.1f}{mark}")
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
    print(f"targets: features <= 50 us: {costs['features (per frame)']:.0f} us; "
          f"tick <= 100 us: {tick:.0f} us; >= 10x real time: {m['realtime_factor']:.1f}x")
    return 0
