"""Estimators on recorded series: what the controller's own measurements say about the object
(docs/method.md §6). They take plain arrays (a run's ``History.series()``, or columns read
back from a recording), never the simulator, so they run the same on hardware data.

- ``contact_point_cloud``: the CoP of every contact frame as a point in {g}.
- ``stiffness_profile``: k = f / (z(0) - z) along a slide (edge-contact paper, task B), with
  the pad's own compression removed (``PadCompliance``).
- ``ellipse_from_rolling``: the axes of an elliptic cylinder rolled under the pad (task C),
  from the extreme contact points and the rolling relation; its perimeter by Ramanujan.
- ``step_response``: rise time, overshoot, settling time and steady-state error of a step.
"""
from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

CALIBRATION_DIR = Path(__file__).resolve().parent.parent / "static" / "calibration"


# -- contact point cloud ---------------------------------------------------------------------------
def contact_point_cloud(series: dict[str, np.ndarray], steps: list[int] | None = None) -> np.ndarray:
    """(n, 3) CoP points in {g} (m) of the frames in contact (of the given preset phases)."""
    ok = series["contact"] & np.all(np.isfinite(series["cop_g"]), axis=1)
    if steps is not None:
        ok &= np.isin(series["step"], steps)
    return series["cop_g"][ok]


# -- stiffness along a slide -------------------------------------------------------------------------
@dataclass(frozen=True)
class PadCompliance:
    """How far the pad's face sinks into a rigid object under a force, from the first touch
    (measured on the rigid rod: ``calibrate_pad_compliance``). sink(f) in m, interpolated."""

    force_n: tuple[float, ...]
    sink_m: tuple[float, ...]

    def sink(self, f: np.ndarray) -> np.ndarray:
        return np.interp(f, self.force_n, self.sink_m)

    def save(self, path: str | Path) -> None:
        Path(path).parent.mkdir(parents=True, exist_ok=True)
        Path(path).write_text(json.dumps({"force_n": list(self.force_n), "sink_m": list(self.sink_m),
                                          "about": "pad face sink into a rigid rod (5 mm radius, along the pad) "
                                                   "from the first touch; tactile-console calibrate"}, indent=1))

    @classmethod
    def load(cls, path: str | Path | None = None) -> "PadCompliance":
        p = Path(path) if path else CALIBRATION_DIR / "pad_compliance.json"
        try:
            d = json.loads(p.read_text())
            f, s = tuple(float(v) for v in d["force_n"]), tuple(float(v) for v in d["sink_m"])
        except (OSError, ValueError, KeyError, TypeError) as e:
            raise ValueError(f"pad compliance calibration {p} is missing or unreadable ({e}); "
                             "run `tactile-console calibrate`") from None
        if len(f) < 2 or len(f) != len(s) or any(b <= a for a, b in zip(f, f[1:])):
            raise ValueError(f"pad compliance calibration {p}: force_n must increase and match sink_m")
        return cls(f, s)


def _phase_mean(series: dict[str, np.ndarray], step: int, tail_s: float = 1.0) -> tuple[float, float]:
    """Mean tactile force and sensor height over the last ``tail_s`` of preset phase ``step``."""
    sel = series["contact"] & (series["step"] == step)
    if not sel.any():
        raise ValueError(f"no contact frames in phase {step}")
    t = series["t"][sel]
    last = t >= t[-1] - tail_s
    return float(series["s"][sel, 2][last].mean()), float(series["p"][sel, 2][last].mean())


def stiffness_profile(series: dict[str, np.ndarray], probe_steps: tuple[int, int], slide_step: int,
                      compliance: PadCompliance, bin_mm: float = 10.0) -> dict[str, np.ndarray]:
    """k = f / (z(0) - z) in N/mm along the slide of preset phase ``slide_step`` (task B).

    z is the height of the sensor frame {s} (forward kinematics of the measured joints), f the
    tactile force. The paper's z(0) is the height where the slide starts; the rod is already
    bent there by f / k(0), and the pad's own compression changes with f. So:

    - k(0) from a force step before the slide (phases ``probe_steps``, forces f1 < f2 at rest):
      1 / k(0) = (z1 - z2) / (f2 - f1) - (sink(f2) - sink(f1)) / (f2 - f1);
    - z(0) = z2 + f2 / k(0) (the rod's height unloaded);
    - k = f / (z(0) - z - sink(f) + sink(f2)): the pad's compression relative to the start.

    Positions are the distance travelled from the slide's first frame (mm); the estimate is the
    median over ``bin_mm`` bins (one frame every 0.03-0.15 mm of slide)."""
    f1, z1 = _phase_mean(series, probe_steps[0])
    f2, z2 = _phase_mean(series, probe_steps[1])
    if not f2 > f1 + 0.5:
        raise ValueError(f"the force step before the slide is too small ({f1:.2f} -> {f2:.2f} N)")
    comp0 = (z1 - z2) / (f2 - f1) - float(compliance.sink(f2) - compliance.sink(f1)) / (f2 - f1)
    k0 = 1.0 / max(comp0, 1e-9)
    z0 = z2 + f2 / k0
    sel = series["contact"] & (series["step"] == slide_step)
    if not sel.any():
        raise ValueError(f"no contact frames in phase {slide_step}")
    p = series["p"][sel]
    f = series["s"][sel, 2]
    travel = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(p[:, :2], axis=0), axis=1))]) * 1e3
    defl = z0 - p[:, 2] - (compliance.sink(f) - compliance.sink(f2))
    k = f / np.maximum(defl, 1e-6) * 1e-3  # N/mm
    edges = np.arange(0.0, travel[-1] + bin_mm, bin_mm)
    pos, est, pts = [], [], []
    for lo, hi in zip(edges[:-1], edges[1:]):
        m = (travel >= lo) & (travel < hi)
        if m.sum() >= 3:
            pos.append(0.5 * (lo + hi))
            est.append(float(np.median(k[m])))
            pts.append(np.median(series["cop_g"][sel][m], axis=0))
    return {"position_mm": np.array(pos), "estimate_n_per_mm": np.array(est), "points_g": np.array(pts).reshape(-1, 3),
            "k0_n_per_mm": k0 * 1e-3, "z0_m": z0}


# -- ellipse reconstruction from rolling ---------------------------------------------------------------
def ramanujan_perimeter(a: float, b: float) -> float:
    """Perimeter of an ellipse of semi-axes a, b: pi (3 (a + b) - sqrt(10 a b + 3 (a^2 + b^2)))."""
    return math.pi * (3.0 * (a + b) - math.sqrt(10.0 * a * b + 3.0 * (a * a + b * b)))


def rolled_travel(a: float, b: float, phi: np.ndarray) -> np.ndarray:
    """Travel of a plate pressed on an ellipse (semi-axes a, b) rolled without slip on a table
    by phi from lying flat: du = h(phi) dphi with the height h = 2 sqrt(a^2 sin^2 + b^2 cos^2).
    A full turn moves the plate twice the perimeter."""
    grid = np.linspace(0.0, float(np.max(np.abs(phi))) + 1e-9, 2001)
    h = 2.0 * np.sqrt((a * np.sin(grid)) ** 2 + (b * np.cos(grid)) ** 2)
    u = np.concatenate([[0.0], np.cumsum(0.5 * (h[1:] + h[:-1]) * np.diff(grid))])
    return np.sign(phi) * np.interp(np.abs(phi), grid, u)


def ellipse_from_rolling(travel_m: np.ndarray, height_m: np.ndarray) -> dict[str, float]:
    """Full axes (major, minor) in mm of an elliptic cylinder rolled under the pad.

    ``travel_m``: the pad's travel along the rolling direction; ``height_m``: the contact's
    height above the table. The minor axis is the lowest height (lying flat); at each extreme of
    the travel the height h and the travel u from the flat position fix the major axis through
    the rolling relation (``rolled_travel``): a is solved per extreme and averaged."""
    u, h = np.asarray(travel_m, float), np.asarray(height_m, float)
    if u.size < 10:
        raise ValueError("too few rolling samples")
    i0 = int(np.argmin(h))
    b = 0.5 * float(h[i0])
    us = u - u[i0]
    sols = []
    for idx in (int(np.argmax(us)), int(np.argmin(us))):
        hu, uu = 0.5 * float(h[idx]), abs(float(us[idx]))
        if hu <= b * 1.01 or uu < 1e-3:
            continue
        lo, hi = hu * 1.0000001, 20.0 * b + hu  # a >= the half height reached
        for _ in range(80):  # bisection on a: the travel to reach half height hu is monotone in a
            a = 0.5 * (lo + hi)
            phi = math.asin(min(1.0, math.sqrt(max(hu * hu - b * b, 0.0) / max(a * a - b * b, 1e-18))))
            if float(rolled_travel(a, b, np.array([phi]))[0]) > uu:
                lo = a
            else:
                hi = a
        sols.append(0.5 * (lo + hi))
    if not sols:
        raise ValueError("the roll did not lift the object: no major axis")
    a = float(np.mean(sols))
    return {"major_mm": 2e3 * a, "minor_mm": 2e3 * b, "perimeter_mm": 1e3 * ramanujan_perimeter(a, b),
            "extremes": len(sols)}


# -- step response ----------------------------------------------------------------------------------------
def step_response(t: np.ndarray, y: np.ndarray, t_step: float, y0: float, y1: float,
                  band: float | None = None) -> dict[str, float | None]:
    """Rise time (10 % to 90 %), overshoot (% of the step), settling time (within ``band``,
    default 5 % of the step, until the end) and steady-state error (mean of the last 10 %)."""
    sel = t >= t_step
    tt, yy = t[sel] - t_step, y[sel]
    size = y1 - y0
    if tt.size < 3 or size == 0:
        return {"rise_time_s": None, "overshoot_pct": None, "settling_time_s": None, "steady_state_error": None}
    frac = (yy - y0) / size
    i10 = np.nonzero(frac >= 0.1)[0]
    i90 = np.nonzero(frac >= 0.9)[0]
    rise = float(tt[i90[0]] - tt[i10[0]]) if i10.size and i90.size else None
    over = max(0.0, float(frac.max() - 1.0) * 100.0)
    band = abs(size) * 0.05 if band is None else band
    out = np.abs(yy - y1) > band
    settle = float(tt[np.nonzero(out)[0][-1] + 1]) if out.any() and np.nonzero(out)[0][-1] + 1 < tt.size else (0.0 if not out.any() else None)
    tail = yy[int(0.9 * yy.size):]
    return {"rise_time_s": rise, "overshoot_pct": over, "settling_time_s": settle,
            "steady_state_error": float(y1 - tail.mean())}
