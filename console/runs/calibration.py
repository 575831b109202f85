"""Calibrations the estimators need, measured with the controller's own sensors (docs/method.md §6).

``calibrate_pad_compliance`` presses the pad onto a rigid object with a slow force ramp (task
``pad-calibration``) and tabulates how far the sensor frame sinks from the first touch: the
pad's own compression, which the stiffness estimator subtracts. On hardware the same task on
a rigid rod calibrates the real rubber cover.
"""
from __future__ import annotations

import numpy as np

from console.runtime.backend import BackendFactory
from console.law.estimators import PadCompliance
from console.runs.runner import run_task


def calibrate_pad_compliance(backend_factory: BackendFactory, seed: int = 0) -> PadCompliance:
    r = run_task("pad-calibration", 32.0, backend_factory, seed=seed)
    s = r.loop.history.series()
    c = np.nonzero(s["contact"])[0]
    if c.size == 0:
        raise ValueError("pad calibration: the pad never touched the rod")
    z0 = s["p"][c[0], 2]
    servo = np.nonzero(s["contact"] & (s["phase"] == 1))[0]
    if servo.size == 0:
        raise ValueError("pad calibration: no servo frames")
    sel = s["contact"] & (s["phase"] == 1) & (s["t"] >= s["t"][servo[0]] + 3.0)  # past the landing transient
    f, sink = s["s"][sel, 2], z0 - s["p"][sel, 2]
    # The image's sum against the force that presses: the impedance's spring force at rest
    # (the ramp is slow), which needs no force sensor; the ratio carries the sensor's own losses.
    f_all = s["s"][:, 2]
    ok = sel & (f_all > 1.0)
    scale = float(np.median(s["f_imp"][ok] / f_all[ok])) if ok.any() else 1.0
    grid = np.arange(0.5, 8.01, 0.25)
    out_f, out_s = [0.0], [0.0]
    for lo, hi in zip(grid[:-1], grid[1:]):
        m = (f >= lo) & (f < hi)
        if m.sum() >= 3:
            out_f.append(float(np.median(f[m])))
            out_s.append(float(np.median(sink[m])))
    return PadCompliance(tuple(out_f), tuple(out_s), scale)
