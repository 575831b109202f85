"""The setpoint's moves that are not the servo law: the free-space move to a task's start pose
over the top (``lift_over``) and the operator's jog (``check_jog``, ``jog_target``,
``jog_step``): small Cartesian steps of x_des in {g}, rate-limited and inside the workspace box
(docs/method.md §9).
"""
from __future__ import annotations

import numpy as np

from console.law.servo import Pose
from console.model.so3 import exp3_ref as so3_exp
from console.model.so3 import log3_ref as so3_log

LIFT_CLEARANCE_M = 0.015  # a move to the start pose passes this far above the higher of its ends
JOG_AXES = ("x", "y", "z", "rx", "ry", "rz")  # in {g}
JOG_MAX_STEP = (5.0, 0.05)  # mm, rad per jog command
JOG_SPEED = (0.01, 0.1)  # m/s, rad/s: how fast x_des moves to a jog target
JOG_MARGIN_M = 0.01  # a jog target stays this far inside the workspace box


def lift_over(p0: np.ndarray, p1: np.ndarray, s: float, clearance: float) -> np.ndarray:
    """A point of the free-space move from p0 to p1 at progress s in [0, 1]: up to
    ``clearance`` above the higher end (first third), across (second), down to p1 (last),
    each leg smooth (cosine), so the pad never sweeps through an object between the two."""
    top = max(p0[2], p1[2]) + clearance
    leg, k = min(int(s * 3.0), 2), (s * 3.0) % 1.0 if s < 1.0 else 1.0
    a = 0.5 - 0.5 * np.cos(np.pi * k)
    if leg == 0:
        return np.array([p0[0], p0[1], p0[2] + a * (top - p0[2])])
    if leg == 1:
        return np.array([p0[0] + a * (p1[0] - p0[0]), p0[1] + a * (p1[1] - p0[1]), top])
    return np.array([p1[0], p1[1], top + a * (p1[2] - top)])


def check_jog(axis: str, step) -> float:
    """The jog step as a number (mm, or rad for rx/ry/rz); raises ValueError for an unknown axis
    or a step that is not a number, 0, or beyond ``JOG_MAX_STEP``."""
    if axis not in JOG_AXES:
        raise ValueError(f"unknown jog axis {axis!r}; valid: {', '.join(JOG_AXES)}")
    rot = axis.startswith("r")
    lim = JOG_MAX_STEP[rot]
    try:
        v = float(step)
    except (TypeError, ValueError):
        raise ValueError(f"jog step must be a number, got {step!r}") from None
    if not (np.isfinite(v) and 0 < abs(v) <= lim):
        raise ValueError(f"jog step must be within +-{lim:g} {'rad' if rot else 'mm'} and not 0, got {step!r}")
    return v


def jog_target(axis: str, v: float, p: np.ndarray, R: np.ndarray, workspace_min: np.ndarray,
               workspace_max: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The pose (p, R) moved by ``v`` (a checked step) along/about ``axis`` of {g}; ``p`` is
    changed in place (pass a copy). Raises ValueError for a target outside the workspace box
    less ``JOG_MARGIN_M``."""
    k = JOG_AXES.index(axis) % 3
    if axis.startswith("r"):
        w = np.zeros(3)
        w[k] = v
        return p, so3_exp(w) @ R
    p[k] += v * 1e-3
    if not np.all((workspace_min + JOG_MARGIN_M <= p) & (p <= workspace_max - JOG_MARGIN_M)):
        raise ValueError(f"jog target {np.round(p * 1e3, 1).tolist()} mm is outside the workspace box "
                         "(less 10 mm)")
    return p, R


def jog_step(x_des: Pose, p_t: np.ndarray, R_t: np.ndarray, dt: float) -> bool:
    """Move ``x_des`` one tick of ``dt`` towards the jog target (p_t, R_t) at ``JOG_SPEED``;
    True once it is there."""
    d = p_t - x_des.p
    n = float(np.linalg.norm(d))
    vmax = JOG_SPEED[0] * dt
    x_des.p[:] = p_t if n <= vmax else x_des.p + d * (vmax / n)
    w = so3_log(R_t @ x_des.R.T)
    a = float(np.linalg.norm(w))
    amax = JOG_SPEED[1] * dt
    if a > 1e-12:
        x_des.R[:] = R_t if a <= amax else so3_exp(w * (amax / a)) @ x_des.R
    return n <= vmax and a <= amax
