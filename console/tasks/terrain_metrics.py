"""Metrics of the tasks roll-terrain, tray-balance and surface-follow (docs/method.md §6).

Registered in ``console/tasks/task_metrics.py`` (``METRICS``) under the names the presets give in
``task.metrics``: ``tray``, ``terrain``, ``surface``. Each compares what the run did with the
plant's own truth (``Truth``, console/runtime/truth.py, asked through console/tasks/ground_truth.py):
the scene script's per-frame log (``ground_truth("log")``: the tray's tilt, the rolled cylinder's
axis, the true contact force) and the scene's geometry (``ground_truth("scene")``). On hardware
(no truth) the truth-based numbers are None.

- ``tray``: ``max_tilt_deg`` (the tray's largest angle from level while the mass crosses it),
  ``max_roll_deg``, ``max_pitch_deg``, ``grasp_travel_mm`` (how far the grasp point moved along
  {g}x), ``mass_travel_mm``.
- ``terrain``: ``force_rms_error_n`` (RMS of f - f_des over the roll, from its first to its last
  frame, lost-contact frames counting f = 0), ``force_rms_error_true_n`` (the same with the true
  contact force), ``max_tilt_deg`` (the
  largest angle between the pad's face and the rolled cylinder's axis, i.e. how far the pad
  leans against the line it rolls), ``max_pad_tilt_world_deg`` (the pad's own tilt from level),
  ``contact_losses`` (lost-contact events), ``use_zmp``.
- ``surface``: ``contact_kept``, ``normal_force_rms_error_n`` (true contact force against f_des
  while exploring), ``normal_force_rms_error_sensor_n`` (the image's force, analog mode),
  ``path_length_mm`` (the traced contact path in {g}, 100 ms means), ``profile_error_rms_mm`` (the traced
  points' distance from the true surface), ``binary_sensor``.
"""
from __future__ import annotations

import math
from typing import Any

import numpy as np

from console.model.jacobian import SHAT_NAMES
from console.law.states import PHASES
from console.tasks.ground_truth import ground_truth

F = SHAT_NAMES.index("f")
SERVO = PHASES.index("servo")


def _truth_at(log: dict, t: np.ndarray, key: str) -> np.ndarray:
    """The log's column ``key`` at the frame times ``t`` (nearest earlier frame)."""
    lt = log["t"]
    i = np.clip(np.searchsorted(lt, t + 1e-9) - 1, 0, len(lt) - 1)
    return log[key][i]


def tray(result, series: dict[str, np.ndarray]) -> dict[str, Any]:
    log = ground_truth(result.loop, "log")
    out: dict[str, Any] = {"max_tilt_deg": None}
    if not log or not len(log.get("t", ())):
        return out
    cross = log["crossing"] > 0.5
    if not cross.any():
        out["tray_error"] = "the mass never crossed the tray (run longer)"
        return out
    out["max_tilt_deg"] = float(np.max(log["tilt_deg"][cross]))
    out["max_roll_deg"] = float(np.max(np.abs(log["roll_deg"][cross])))
    out["max_pitch_deg"] = float(np.max(np.abs(log["pitch_deg"][cross])))
    out["mean_tilt_deg"] = float(np.mean(log["tilt_deg"][cross]))
    out["mass_travel_mm"] = float(np.ptp(log["mass_x_mm"][cross]))
    t_cross = log["t"][cross]
    sel = (series["t"] >= t_cross[0]) & (series["t"] <= t_cross[-1])
    out["grasp_travel_mm"] = float(1e3 * np.ptp(series["p"][sel, 0])) if sel.any() else 0.0
    out["contact_kept"] = not any(t_cross[0] <= t <= t_cross[-1] for t in result.loop.lost_events)
    return out


def _rolling(series: dict[str, np.ndarray], steps) -> np.ndarray:
    sel = series["phase"] == SERVO
    if steps is not None:
        sel &= np.isin(series["step"], steps)
    return sel


def _roll_window(series: dict[str, np.ndarray], sel: np.ndarray) -> np.ndarray:
    """Every frame from the first to the last selected one (whatever the loop's phase)."""
    idx = np.flatnonzero(sel)
    out = np.zeros_like(sel)
    if idx.size:
        out[idx[0]:idx[-1] + 1] = True
    return out


def terrain(result, series: dict[str, np.ndarray]) -> dict[str, Any]:
    cfg = result.preset.task.get("terrain", {})
    sel = _rolling(series, cfg.get("steps"))
    out: dict[str, Any] = {"use_zmp": bool(result.preset.values.get("use_zmp", True)),
                           "force_rms_error_n": None, "max_tilt_deg": None,
                           "contact_losses": len(result.loop.lost_events)}
    # the force error over the whole roll, lost-contact frames included (a lost contact is the
    # largest force error there is; the re-approach frames are not servo frames)
    roll = _roll_window(series, sel)
    f_des = float(result.preset.values.get("force_n", 5.0))
    if roll.any():
        e = np.where(series["contact"][roll], series["s_hat"][roll, F], 0.0) - f_des
        out["force_rms_error_n"] = float(np.sqrt(np.mean(e * e)))
    R = series["R"][sel]
    if len(R):
        out["max_pad_tilt_world_deg"] = float(np.degrees(np.max(np.arccos(np.clip(-R[:, 2, 2], -1, 1)))))
    log = ground_truth(result.loop, "log")
    if log and len(log.get("t", ())) and sel.any():
        t = series["t"][sel]
        axis = np.stack([_truth_at(log, t, k) for k in ("axis_x", "axis_y", "axis_z")], axis=1)
        nz = R[:, :, 2]  # the pad's normal in {g}
        # the cylinder's axis lies in the pad's face when the pad rolls it on a full line: the
        # angle between them is asin |axis . n|
        lean = np.degrees(np.arcsin(np.clip(np.abs(np.sum(axis * nz, axis=1)), 0.0, 1.0)))
        out["max_tilt_deg"] = float(np.max(lean))
        out["rms_tilt_deg"] = float(np.sqrt(np.mean(lean * lean)))
        cyl_tilt = np.degrees(np.arcsin(np.clip(np.abs(axis[:, 2]), 0.0, 1.0)))
        out["max_cylinder_tilt_deg"] = float(np.max(cyl_tilt))
        out["cylinder_travel_mm"] = float(1e3 * np.ptp(_truth_at(log, t, "cyl_y")))
        if roll.any():
            ft = _truth_at(log, series["t"][roll], "contact_force_n")
            out["force_rms_error_true_n"] = float(np.sqrt(np.mean((ft - f_des) ** 2)))
    return out


PATH_BIN = 10  # frames (100 ms) averaged per point of the traced path: its length is not the CoP's noise


def path_length_mm(pts: np.ndarray, k: int = PATH_BIN) -> float:
    """Length (mm) of the traced contact path: the points averaged in bins of ``k`` frames."""
    m = len(pts) // k
    if m < 2:
        return 0.0
    b = pts[:m * k].reshape(m, k, 3).mean(axis=1)
    return float(1e3 * np.sum(np.linalg.norm(np.diff(b, axis=0), axis=1)))


def surface(result, series: dict[str, np.ndarray]) -> dict[str, Any]:
    cfg = result.preset.task.get("surface", {})
    steps = cfg.get("steps")
    sel = _rolling(series, steps) & series["contact"]
    loop = result.loop
    binary = bool(result.preset.values.get("binary_sensor", False))
    f_des = float(result.preset.values.get("force_n", 3.0))
    explored = [i for i, ph in enumerate(result.preset.phases) if getattr(ph, "hybrid", None)
                and (steps is None or i in steps)]
    reached = bool(len(series["step"]) and explored and series["step"].max() >= max(explored))
    t_sel = series["t"][sel]
    lost = [t for t in loop.lost_events if t_sel.size and t_sel[0] <= t <= t_sel[-1]]
    out: dict[str, Any] = {"binary_sensor": binary, "contact_kept": bool(reached and not lost and t_sel.size > 0),
                           "exploration_completed": reached,
                           "normal_force_rms_error_n": None, "path_length_mm": None, "profile_error_rms_mm": None}
    if not sel.any():
        return out
    pts = series["cop_g"][sel]
    out["path_length_mm"] = path_length_mm(pts)
    out["traced_points"] = int(len(pts))
    if not binary:
        e = series["s_hat"][sel, F] - f_des
        out["normal_force_rms_error_sensor_n"] = float(np.sqrt(np.mean(e * e)))
    log = ground_truth(loop, "log")
    if log and len(log.get("t", ())):
        ft = _truth_at(log, t_sel, "contact_force_n")
        out["normal_force_rms_error_n"] = float(np.sqrt(np.mean((ft - f_des) ** 2)))
    elif not binary:
        out["normal_force_rms_error_n"] = out["normal_force_rms_error_sensor_n"]
    facts = ground_truth(loop, "scene") or {}
    if "surface_radius_m" in facts:
        c, a = np.asarray(facts["surface_axis_point"]), np.asarray(facts["surface_axis"])
        d = pts - c
        radial = np.linalg.norm(d - np.outer(d @ a, a), axis=1)
        err = 1e3 * (radial - facts["surface_radius_m"])  # + outside the surface, - pressed into it
        out["profile_error_rms_mm"] = float(np.sqrt(np.mean(err * err)))
        out["profile_error_mean_mm"] = float(np.mean(err))
        out["profile_error_max_mm"] = float(np.max(np.abs(err)))
    return out


METRICS = {"tray": tray, "terrain": terrain, "surface": surface}


def surface_profile_error_mm(pts: np.ndarray, facts: dict) -> np.ndarray | None:
    """Signed distance (mm) of contact points (n, 3) in {g} from the scene's cylinder surface."""
    if not facts or "surface_radius_m" not in facts or not len(pts):
        return None
    c, a = np.asarray(facts["surface_axis_point"], float), np.asarray(facts["surface_axis"], float)
    d = pts - c
    return 1e3 * (np.linalg.norm(d - np.outer(d @ a, a), axis=1) - facts["surface_radius_m"])


def live_lines(series: dict[str, np.ndarray], metrics: list[str], facts: dict | None,
               force_n: float | None = None) -> list[str]:
    """What the console's Estimates panel shows for these tasks, from the streamed columns
    (t, step, contact, p, f, cop_g; ``panels/estimates.py``): the traced profile (surface), the
    tray's centre of mass from the moment balance on the pad (tray), the rolling force (terrain)."""
    out: list[str] = []
    contact = series["contact"]
    pts = series["cop_g"][contact]
    pts = pts[np.all(np.isfinite(pts), axis=1)]
    f = series["s"][:, F]
    if "surface" in metrics:
        err = surface_profile_error_mm(pts, facts or {})
        line = f"surface: traced path {path_length_mm(pts):.0f} mm, {len(pts)} points"
        if err is not None and len(err):
            line += f", profile error {np.sqrt(np.mean(err * err)):.2f} mm RMS against the scene's cylinder"
        out.append(line)
    if "tray" in metrics and contact.any():
        p = series["p"][contact]
        line = f"tray: grasp point at {{g}}x {1e3 * p[-1, 0]:.1f} mm (moved {1e3 * np.ptp(p[:, 0]):.1f} mm)"
        if facts and "tray_bearing" in facts and len(pts):
            # roll balance about the bearing's {g}y axis: m g (x_m - x_b) = F (x_cop - x_b)
            xb, m = facts["tray_bearing"][0], facts["tray_mass_kg"]
            k = min(10, len(pts))
            fk = float(np.mean(f[contact][-k:]))
            x_m = xb + fk * (float(np.mean(pts[-k:, 0])) - xb) / (m * 9.81)
            line += f"; the mass estimated at {{g}}x {1e3 * x_m:.1f} mm from the moment on the pad"
        out.append(line)
    if "terrain" in metrics and force_n is not None:
        roll = series["step"] >= 1
        if roll.any():
            e = np.where(contact[roll], f[roll], 0.0) - force_n
            out.append(f"terrain: force RMS error {np.sqrt(np.mean(e * e)):.2f} N while rolling, "
                       f"{int(np.sum(np.diff(contact[roll].astype(int)) < 0))} contact losses")
    return out
