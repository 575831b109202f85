"""Benchmark: the per-frame Gaussian image and the per-tick impedance torque, before and after, in one run.

    python -m bench.kernels_bench [--before 91f3756] [--reps 25] [--json out.json]

Issue 22's targets: the Gaussian image of the WTS-0614 at 0.5 mm pixels <= 30 us per frame, the
impedance torque <= 4 us per tick. On a shared machine absolute figures swing with the load, so
each row times the code as it was at ``--before`` (the git revision's
``console/model/gaussian_image.py`` and ``console/law/impedance.py``, imported from a temporary
directory beside today's modules), today's compiled kernels and the numpy references in the
same process, in alternation: ``--reps`` rounds, each timing every variant over the same calls;
the figure of a variant is its median over the rounds, and the speed-up is the median of the
rounds' before / after ratios (a round's variants share its load).

Workloads: Gaussian image + barycentre (``GaussianImager.features``) on frames of a point
contact and of an edge (a 40 mm segment at 0.25 N, as edge-servo's rod presses: about 34 cells
lit) circling the pad, below the WTS's 0.02 N threshold read as 0 as the sensor reports them, and on the same frames unthresholded (every taxel pressed, the
worst case); the impedance torque (``CartesianImpedance.torque``) at a servoing posture, a mean
over a whole number of ``slow_every`` periods, so it carries its share of the 50 Hz refresh of
damping and projector, and that refresh and the kinematics (``kinematics``) on their own.
"""
from __future__ import annotations

import argparse
import datetime
import importlib.util
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Callable

import numpy as np
import pinocchio as pin

from console.law import impedance
from console.model import robot
from console.model.gaussian_image import GaussianImageParams, GaussianImager
from console.model.layout import load_layout

ROOT = Path(__file__).resolve().parent.parent
DEFAULT_BEFORE = "91f3756"  # the last commit before issue 22's kernels
TARGET_US = {"gaussian": 30.0, "torque": 4.0}
THRESHOLD_N = 0.02  # the WTS's own threshold (backends/sim_sensor.py SensorParams.threshold_n)


def load_before(rev: str, where: Path) -> dict[str, object]:
    """The modules ``gaussian_image`` and ``impedance`` as they were at ``rev`` (empty if git
    or the revision is not there), imported under the names ``before_*``."""
    mods = {}
    for name, path in (("gaussian_image", "console/model/gaussian_image.py"), ("impedance", "console/law/impedance.py")):
        r = subprocess.run(["git", "-C", str(ROOT), "show", f"{rev}:{path}"], capture_output=True, text=True)
        if r.returncode != 0:
            print(f"before: {rev}:{path} not readable ({r.stderr.strip()}); only today's code is timed")
            return {}
        f = where / f"before_{name}.py"
        f.write_text(r.stdout)
        spec = importlib.util.spec_from_file_location(f"before_{name}", f)
        mod = importlib.util.module_from_spec(spec)
        sys.modules[spec.name] = mod
        spec.loader.exec_module(mod)
        mods[name] = mod
    return mods


def contact_frames(count: int = 32, threshold: float | None = THRESHOLD_N) -> tuple[np.ndarray, np.ndarray]:
    """(point, edge) frames of the WTS-0614 (N), the contact circling the pad; readings under
    ``threshold`` set to 0 (None: kept, every taxel pressed)."""
    lay = load_layout("wts0614")
    P = lay.positions_mm
    span = 0.3 * (P.max(axis=0) - P.min(axis=0))
    point, edge = np.zeros((count, *lay.shape)), np.zeros((count, *lay.shape))
    for k in range(count):
        a = 2 * np.pi * k / count
        d = P - span * [np.cos(a), np.sin(a)]
        point[k] = (1.74 * np.exp(-(d**2).sum(1) / (2 * 2.5**2))).reshape(lay.shape)
        u = np.array([np.cos(0.3 * np.sin(a)), np.sin(0.3 * np.sin(a))])  # along {s}x, +-0.3 rad
        d = P - 0.3 * span * [np.cos(a), np.sin(a)]  # the edge's centre on a smaller circle
        t = np.clip(d @ u, -20.0, 20.0)
        e = d - t[:, None] * u
        edge[k] = (0.25 * np.exp(-(e**2).sum(1) / (2 * 2.0**2))).reshape(lay.shape)
    if threshold is not None:
        point[point < threshold] = 0.0
        edge[edge < threshold] = 0.0
    return point, edge


def run_once(fn: Callable[[int], object], n: int) -> float:
    """Mean microseconds per call of ``fn(i)``, i = 0 .. n-1."""
    t0 = time.perf_counter()
    for i in range(n):
        fn(i)
    return (time.perf_counter() - t0) / n * 1e6


def compare(variants: dict[str, Callable[[int], object]], n: int, reps: int) -> dict[str, list[float]]:
    """Each variant timed over ``n`` calls in each of ``reps`` rounds, alternating (after one
    warm-up round)."""
    for fn in variants.values():
        run_once(fn, min(n, 50))
    out: dict[str, list[float]] = {k: [] for k in variants}
    order = list(variants)
    for r in range(reps):
        for k in (order if r % 2 == 0 else order[::-1]):
            out[k].append(run_once(variants[k], n))
    return out


def gaussian_rows(before, n: int, reps: int) -> list[dict]:
    rows = []
    prm = GaussianImageParams(pixel_mm=0.5)
    new = GaussianImager("wts0614", prm)
    old = before["gaussian_image"].GaussianImager("wts0614", prm) if before else None
    out = np.zeros(3)
    for label, frames in (("point contact, thresholded", contact_frames()[0]),
                          ("edge contact, thresholded", contact_frames()[1]),
                          ("edge contact, every taxel pressed", contact_frames(threshold=None)[1])):
        m = len(frames)
        pressed = float(np.mean([(f > 0).sum() for f in frames]))
        v = {"after": lambda i: new.features(frames[i % m], out)}
        if old is not None:
            v["before"] = lambda i: old.features(frames[i % m], out)
        v["reference"] = lambda i: new.barycentre_ref(new.image_ref(frames[i % m]))
        t = compare({k: v[k] for k in v if k != "reference"}, n, reps)
        t.update(compare({"reference": v["reference"]}, max(n // 50, 20), max(reps // 5, 3)))
        rows.append(summary(f"Gaussian image + barycentre, WTS 0.5 mm (48 x 102 px), {label} "
                            f"({pressed:.0f} of 84 taxels pressed), per frame", t, TARGET_US["gaussian"]))
    return rows


def impedance_rows(before, n: int, reps: int) -> list[dict]:
    m = robot.controller_model()
    q = robot.Q_HOME + [0.02, -0.03, 0.01, 0.04, -0.02, 0.03, 0.01]  # the pad just above the rod
    qd = np.array([0.01, -0.02, 0.015, 0.03, -0.01, 0.02, 0.005])
    make = lambda mod: mod.CartesianImpedance(m, robot.SENSOR_FRAME, robot.TAU_MAX, robot.Q_MIN,
                                              robot.Q_MAX, robot.Q_HOME)
    new = make(impedance)
    old = make(before["impedance"]) if before else None
    kin = new.kinematics(q, qd)
    p, R = kin.p.copy() + [0.001, -0.0005, 0.002], kin.R.copy()
    if old is not None:
        old.kinematics(q, qd)
    every = new.params.slow_every
    n_t = max(every, n - n % every)

    # the numpy reference of the same tick: Pinocchio gravity, eq. 1 in numpy, and every
    # ``slow_every`` ticks M^-1 (mirrored) and the numpy damping and projector
    ref = {"D": new.D.copy(), "Nt": new.Nt.copy()}
    data = m.createData()
    lower = np.tril_indices(7, -1)

    prm = new.params
    q_lo, q_hi = new.q_min + prm.limit_margin, new.q_max - prm.limit_margin

    def ref_torque(i: int) -> np.ndarray:
        if i % every == 0:
            Minv = pin.computeMinverse(m, data, q)
            Minv[lower] = Minv.T[lower]
            ref["D"], ref["Nt"], _ = impedance.damping_and_projector(kin.J, Minv, new.K, prm.zeta)
        g = pin.computeGeneralizedGravity(m, data, q)
        return impedance.impedance_torque_ref(p, R, kin.p, kin.R, kin.J, kin.xdot, new.K, ref["D"], ref["Nt"],
                                              new.q_posture, prm.k_null, prm.d_null, q, qd, g, q_lo, q_hi,
                                              prm.k_limit, new.tau_max)

    rows = []
    v = {"after": lambda i: new.torque(q, qd, p, R)}
    if old is not None:
        v["before"] = lambda i: old.torque(q, qd, p, R)
    v["reference"] = ref_torque
    rows.append(summary(f"impedance torque, per tick (mean over {n_t // every} x {every} ticks: "
                        "the 50 Hz refresh's share included)", compare(v, n_t, reps), TARGET_US["torque"]))
    v = {"after": lambda i: new._refresh_slow(q)}
    if old is not None:
        v["before"] = lambda i: old._refresh_slow(q)
    rows.append(summary("  of it: refresh of damping and projector (every 20 ticks), per call",
                        compare(v, max(n // 20, 50), reps), None))
    v = {"after": lambda i: new.kinematics(q, qd)}
    if old is not None:
        v["before"] = lambda i: old.kinematics(q, qd)
    rows.append(summary("kinematics (pose, Jacobian, twist of {s}), per tick", compare(v, n, reps), None))
    return rows


def summary(name: str, t: dict[str, list[float]], target: float | None) -> dict:
    row = {"name": name, "target_us": target}
    for k, v in t.items():
        row[f"{k}_us"] = float(np.median(v))
    if "before" in t:
        row["speedup"] = float(np.median(np.array(t["before"]) / np.array(t["after"])))
    if "reference" in t:
        row["vs_reference"] = row["reference_us"] / row["after_us"]
    return row


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m bench.kernels_bench", description=__doc__.split("\n")[0])
    ap.add_argument("--before", default=DEFAULT_BEFORE, help="git revision of the code to compare with")
    ap.add_argument("--reps", type=int, default=25, help="alternating rounds (the figures are medians over them)")
    ap.add_argument("--n", type=int, default=2000, help="calls per round and variant")
    ap.add_argument("--json", help="also write the rows here")
    a = ap.parse_args(argv)
    impedance.warm_up()
    with tempfile.TemporaryDirectory() as tmp:
        before = load_before(a.before, Path(tmp))
        if before:
            before["impedance"].warm_up()
        load0 = os.getloadavg()
        rows = gaussian_rows(before, a.n, a.reps) + impedance_rows(before, a.n, a.reps)
        load1 = os.getloadavg()
    when = datetime.datetime.now().strftime("%Y-%m-%d %H:%M")
    print(f"{when}, {os.cpu_count()} CPUs, load average {load0[0]:.1f} before, {load1[0]:.1f} after; "
          f"before = {a.before if before else '-'}; medians of {a.reps} alternating rounds, microseconds per call")
    for r in rows:
        cells = [f"after {r['after_us']:7.2f}"]
        if "before_us" in r:
            cells.append(f"before {r['before_us']:7.2f}  = {r['speedup']:4.1f}x faster")
        if "reference_us" in r:
            cells.append(f"numpy reference {r['reference_us']:8.1f} ({r['vs_reference']:.0f}x)")
        if r["target_us"] is not None:
            ok = "met" if r["after_us"] <= r["target_us"] else "NOT met"
            cells.append(f"target <= {r['target_us']:g} us: {ok}")
        print(f"{r['name']}\n    " + "; ".join(cells))
    if a.json:
        Path(a.json).write_text(json.dumps({"when": when, "load": [load0, load1], "before": a.before, "rows": rows},
                                           indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
