"""Per-task metrics of a run, beside the common ones of ``RunResult.metrics`` (docs/method.md §6).

Each preset names its metrics in ``task.metrics``; each is computed here from the run's
recorded series with the estimators of ``console/estimators.py``, and compared with ground
truth the backend measures independently (``Backend.ground_truth``; None on hardware).

- ``force_error_n`` (every task): RMS of f - f_des over the servo frames where f is servoed.
- ``alignment``: ``aligned`` and ``final_misalignment_deg`` (task A).
- ``stiffness``: ``stiffness_profile`` = position, estimate and truth along the rod (task B).
- ``ellipse``: ``ellipse_axes_mm`` = [major, minor] full axes, with the truth (task C).
"""
from __future__ import annotations

import math
from typing import Any

import numpy as np

from console import estimators
from console.jacobian import SHAT_NAMES
from console.states import PHASES

F = SHAT_NAMES.index("f")
SERVO = PHASES.index("servo")
ALIGN_MAX_ZMP_MM = 0.5
ALIGN_MAX_DEG = 3.0
FINAL_S = 1.0


def force_error_n(series: dict[str, np.ndarray]) -> float | None:
    sel = (series["phase"] == SERVO) & series["active"][:, F] & np.isfinite(series["s_des"][:, F])
    if not sel.any():
        return None
    e = series["s_hat"][sel, F] - series["s_des"][sel, F]
    return float(np.sqrt(np.mean(e * e)))


def _final(series: dict[str, np.ndarray]) -> np.ndarray:
    t = series["t"]
    return t >= t[-1] - FINAL_S


def alignment(result, series: dict[str, np.ndarray]) -> dict[str, Any]:
    """Aligned: an edge contact at the end of the run, |DZMP_x| = |CoC_x - CoP_x| < 0.5 mm (mean
    of the last second), the pad's x axis within 3 deg of the object's axis (ground truth), and
    no safety stop. The misalignment is the angle between {s}x and the object's axis."""
    loop, cfg = result.loop, result.preset.task
    fin = _final(series) & series["contact"]
    zmp = float(np.mean(series["s"][fin, 3] - series["s"][fin, 0])) if fin.any() else math.nan
    pose = loop.backend.ground_truth("body_pose", body=cfg.get("object_body", ""))
    mis = None
    if pose is not None:
        axis = pose[1] @ np.asarray(cfg.get("object_axis", [0.0, 1.0, 0.0]), float)
        x_s = series["R"][-1][:, 0]
        mis = float(np.degrees(np.arccos(min(1.0, abs(float(axis @ x_s)) / np.linalg.norm(axis)))))
    edge = loop.features is not None and loop.features.formation == "edge"
    aligned = bool(edge and fin.any() and abs(zmp) < ALIGN_MAX_ZMP_MM and loop.safety.state == "ok"
                   and (mis is None or mis < ALIGN_MAX_DEG))
    return {"aligned": aligned, "final_misalignment_deg": mis, "final_zmp_x_mm": zmp}


def stiffness(result, series: dict[str, np.ndarray]) -> dict[str, Any]:
    cfg = result.preset.task.get("stiffness", {})
    try:
        prof = estimators.stiffness_profile(series, tuple(cfg.get("probe_steps", (0, 1))),
                                            int(cfg.get("slide_step", 2)), estimators.PadCompliance.load())
    except ValueError as e:
        return {"stiffness_profile": None, "stiffness_error": str(e)}
    f_slide = result.preset.values.get("force_n", 5.0)
    truth = result.loop.backend.ground_truth("stiffness", points=prof["points_g"], force_n=f_slide)
    out = {"position_mm": prof["position_mm"].tolist(), "estimate_n_per_mm": prof["estimate_n_per_mm"].tolist(),
           "truth_n_per_mm": None if truth is None else np.asarray(truth).tolist()}
    m: dict[str, Any] = {"stiffness_profile": out, "stiffness_start_n_per_mm": prof["k0_n_per_mm"],
                         "explored_mm": float(prof["position_mm"][-1] + 5.0) if len(prof["position_mm"]) else 0.0}
    if truth is not None and len(truth):
        err = np.abs(prof["estimate_n_per_mm"] - truth) / np.asarray(truth)
        m["stiffness_within_10pct_share"] = float(np.mean(err <= 0.10))
    return m


def ellipse(result, series: dict[str, np.ndarray]) -> dict[str, Any]:
    cfg = result.preset.task.get("ellipse", {})
    facts = result.loop.backend.ground_truth("scene") or {}
    table_z = facts.get("table_top_z", cfg.get("table_top_z"))
    steps = cfg.get("steps")
    pts = estimators.contact_point_cloud(series, steps)
    m: dict[str, Any] = {"ellipse_axes_mm": None}
    if table_z is None or len(pts) < 20:
        return m
    axis = np.asarray(cfg.get("roll_axis_g", [0.0, 1.0, 0.0]), float)  # the rolling direction in {g}
    # The pad presses into the object at the working force: its face sits lower than the object's
    # top. The first touch of the guarded approach sees the top unloaded; the lowest contacts of the
    # roll (lying flat, pressed) are lower by the sink, which is put back on every point.
    first = np.nonzero(series["contact"])[0]
    flat = pts[:, 2] <= pts[:, 2].min() + 2e-5
    sink = float(series["cop_g"][first[0], 2] - np.median(pts[flat, 2])) if first.size else 0.0
    m["pad_sink_mm"] = 1e3 * sink
    try:
        est = estimators.ellipse_from_rolling(pts @ axis, pts[:, 2] + max(sink, 0.0) - table_z)
    except ValueError as e:
        m["ellipse_error"] = str(e)
        return m
    m["ellipse_axes_mm"] = [est["major_mm"], est["minor_mm"]]
    m["ellipse_perimeter_mm"] = est["perimeter_mm"]
    if "ellipse_axes_m" in facts:
        true = [1e3 * v for v in facts["ellipse_axes_m"]]
        m["ellipse_axes_true_mm"] = true
        m["ellipse_axes_error_pct"] = [100.0 * abs(e - t) / t for e, t in zip(m["ellipse_axes_mm"], true)]
    return m


METRICS = {"alignment": alignment, "stiffness": stiffness, "ellipse": ellipse}

from console import terrain_metrics  # noqa: E402  (roll-terrain, tray-balance, surface-follow)

METRICS.update(terrain_metrics.METRICS)


def task_metrics(result) -> dict[str, Any]:
    """The preset's own metrics and the force error, for the metrics JSON."""
    series = result.loop.history.series()
    out: dict[str, Any] = {"force_error_n": force_error_n(series) if series["t"].size else None}
    for name in result.preset.task.get("metrics", []):
        if name not in METRICS:
            raise ValueError(f"preset {result.preset.name}: unknown metric {name!r}; valid: {', '.join(METRICS)}")
        out.update(METRICS[name](result, series))
    return out
