"""Tactile servo law (docs/method.md §5: eq. 2, 6, 7, 8 and the PI regulator).

    e_s   = P (s_des - s_hat)                              (eq. 2, 6)   feature error per twist row
    u_s   = G o (K_P e_s + K_I integral e_s)               (eq. 8)      offset in {s}, mm / rad
    u_g   = Ad_{g<-s} u_s                                  (eq. 8)      the same offset in {g}
    x_des = x + u_g                                        (eq. 7)      new pose setpoint

``G`` holds the physical sign of each allowed P entry (how moving along a twist axis changes
the feature), so positive gains always reduce the error; the signs below are derived from the
geometry and confirmed by the closed-loop tests, not copied from the papers (docs/method.md §4):

- CoP_x -> x, CoP_y -> y: moving {s} by +d moves the contact by -d in {s}: G = -1.
- f -> z: {s}z points out of the pad into the object; moving along +z presses harder: G = +1.
- alpha_z -> w_z: turning {s} by +t about its normal turns the edge by -t in {s}: G = -1.
- ZMP_x -> w_y: more pressure at the +x end makes ZMP_x negative; +w_y lifts the +x end: G = +1.
- ZMP_y -> w_x: more pressure at the +y end makes ZMP_y negative; +w_x presses the +y end: G = -1.
- CoP_x -> w_y: pressure at the -x end (CoP_x < 0) needs the +x end lowered, -w_y: G = -1.
- CoP_y -> w_x: pressure at the +y end (CoP_y > 0) needs that end lifted, -w_x: G = +1.
  The CoP and ZMP entries of a rotation row have opposite signs, because for the same shift of
  pressure CoP and ZMP = CoC - CoP move in opposite directions.
- ZMP_x -> x, ZMP_y -> y: with a1 (a2) = 0 the ZMP column is -CoP (docs/method.md §4): G = +1,
  the CoP entry's motion; with a1 = 1 a translation moves CoC and CoP alike and leaves ZMP be.

Decisions:

- ``x`` in eq. 7 is the *measured* pose (forward kinematics at the servo tick). With the
  impedance spring in between, a pure P law would settle at f = f_des K K_P / (1 + K K_P);
  the integral term of the ZMP paper carries the spring offset that presses f_des.
- Twist rows that P leaves inactive hold the pose they had (artificial constraint): their
  offset is the error to the latched reference, so friction cannot drag them away.
- Every servo tick the setpoint may move at most ``max_step_mm`` / ``max_step_rad`` from the
  previous setpoint, and never further than ``max_offset_mm`` / ``max_offset_rad`` from the
  measured pose; with the impedance stiffness that bounds the force the servo can command.
- Ad_{g<-s} is taken at the {s} origin (the impedance law works on the {s} frame with
  world-aligned axes), where it reduces to blockdiag(R_gs, R_gs).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numba import njit

from console.model import so3
from console.model.jacobian import (ALLOWED_ENTRIES, ALPHA, SHAT_NAMES, TWIST_NAMES, Projection, feature_difference,
                                    wrap_angle)

ENTRY_SIGN: dict[tuple[str, str], float] = {
    ("CoP_x", "x"): -1.0, ("ZMP_x", "x"): 1.0,
    ("CoP_y", "y"): -1.0, ("ZMP_y", "y"): 1.0,
    ("f", "z"): 1.0,
    ("CoP_y", "w_x"): 1.0, ("ZMP_y", "w_x"): -1.0,
    ("CoP_x", "w_y"): -1.0, ("ZMP_x", "w_y"): 1.0,
    ("alpha_z", "w_z"): -1.0,
}
assert set(ENTRY_SIGN) == set(ALLOWED_ENTRIES)

SIGN_MATRIX = np.zeros((6, 6))
for (_f, _a), _s in ENTRY_SIGN.items():
    SIGN_MATRIX[TWIST_NAMES.index(_a), SHAT_NAMES.index(_f)] = _s

# Range checks of the tunable values (also used by the console to refuse bad input).
GAIN_LIMITS = {"kp": (0.0, 5.0), "ki": (0.0, 20.0)}
# The most an operator, a parameter file or a tune may set as step limits (per servo tick).
MAX_STEP = {"max_step_mm": 5.0, "max_step_rad": 0.1}



# -- the feature error and one servo tick: the numpy references and the compiled kernels --------
def feature_error_ref(s_hat, s_des, used):
    """Numpy reference of ``feature_error_kernel``: s_des - s_hat on the ``used`` columns (alpha_z
    wrapped modulo pi, ``wrap_angle_error``), 0 elsewhere."""
    return np.where(used, feature_difference(s_des, s_hat), 0.0)


@njit(cache=True)
def feature_error_kernel(s_hat, s_des, used, d):
    """d = s_des - s_hat on the columns P reads (``used``), 0 elsewhere, the edge angle's column
    taken modulo pi into [-pi/2, pi/2) (docs/method.md §3, §5); False if a used column is not finite."""
    ok = True
    for i in range(6):
        if not used[i]:
            d[i] = 0.0
            continue
        v = s_des[i] - s_hat[i]
        if i == ALPHA:
            v = wrap_angle(v)
        if not math.isfinite(v):
            ok = False
        d[i] = v
    return ok


def servo_step_ref(d, Pm, Sg, active, kp, ki, dt, to_si, p, R, ref_p, ref_R, integral):
    """Numpy reference of ``servo_step`` without the limits and the bumpless start:
    returns (e_s, u_s, p_des, R_des) and advances ``integral`` in place (eq. 2, 6, 7, 8)."""
    e_s, signed = Pm @ d, Sg @ d
    hold = np.concatenate([R.T @ (ref_p - p), so3.log3_ref(R.T @ ref_R)])
    integral[active] += signed[active] * dt
    u_s = np.where(active, (kp * signed + ki * integral) * to_si, hold)
    return e_s, u_s, p + R @ u_s[:3], R @ so3.exp3_ref(u_s[3:])


@njit(cache=True)
def _clip3(v, limit):
    n = math.sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2])
    if n > limit:
        s = limit / n
        v[0] *= s
        v[1] *= s
        v[2] *= s
        return True
    return False


@njit(cache=True)
def _limit_pose(p_des, R_des, p0, R0, max_m, max_rad):
    """Pull the pose (p_des, R_des) to within max_m and max_rad of (p0, R0), in place."""
    dp = p_des - p0
    if _clip3(dp, max_m):
        for i in range(3):
            p_des[i] = p0[i] + dp[i]
    M = np.empty((3, 3))
    w = np.empty(3)
    so3.mmt(R_des, R0, M)
    so3.log3(M, w)
    if _clip3(w, max_rad):
        E = np.empty((3, 3))
        so3.exp3(w, E)
        so3.mm(E, R0, R_des)


@njit(cache=True)
def servo_step(d, Pm, Sg, active, accumulate, kp, ki, dt, to_si, p, R, ref_p, ref_R, integral, bumpless,
               max_step_m, max_step_rad, max_off_m, max_off_rad, max_off_mm, e_s, u_s):
    """One tick of the servo law (docs/method.md §5), compiled; updating the setpoint (ref_p, ref_R) in place.

    d = s_des - s_hat on the columns P reads (0 elsewhere); e_s = P d (eq. 6); the signed
    error G o e_s drives a PI per active twist row (eq. 8, in {s}, mm/rad -> m/rad); inactive
    rows hold the latched setpoint; ``accumulate`` rows add K_P G e_s to the latched setpoint
    (x_des += u: a constant error becomes a constant speed, the papers' sliding);
    x_des = x + Ad_{g<-s} u (eq. 7, Ad at the {s} origin);
    then the per-tick step limit (from the previous setpoint) and the offset limit (from the
    measured pose). ``bumpless`` loads the integral with the offset already commanded.
    """
    signed = np.empty(6)
    for i in range(6):
        a = 0.0
        b = 0.0
        for j in range(6):
            a += Pm[i, j] * d[j]
            b += Sg[i, j] * d[j]
        e_s[i] = a
        signed[i] = b
    M = np.empty((3, 3))
    hold = np.empty(6)
    w = np.empty(3)
    so3.mtm(R, ref_R, M)  # R^T R_ref
    so3.log3(M, w)
    for i in range(3):
        hold[i] = R[0, i] * (ref_p[0] - p[0]) + R[1, i] * (ref_p[1] - p[1]) + R[2, i] * (ref_p[2] - p[2])
        hold[3 + i] = w[i]
    for i in range(6):
        if not active[i]:
            u_s[i] = hold[i]
            continue
        if accumulate[i]:
            u_s[i] = hold[i] + kp[i] * signed[i] * to_si[i]
            continue
        if bumpless:
            offset = hold[i] / to_si[i]  # mm or rad
            integral[i] = (offset - kp[i] * signed[i]) / ki[i] if ki[i] > 0.0 else 0.0
        integral[i] += signed[i] * dt
        lim = (max_off_mm if i < 3 else max_off_rad) / max(ki[i], 1e-9)
        integral[i] = min(max(integral[i], -lim), lim)
        u_s[i] = (kp[i] * signed[i] + ki[i] * integral[i]) * to_si[i]
    # x_des = x + Ad u
    p_des = np.empty(3)
    for i in range(3):
        p_des[i] = p[i] + R[i, 0] * u_s[0] + R[i, 1] * u_s[1] + R[i, 2] * u_s[2]
    E = np.empty((3, 3))
    R_des = np.empty((3, 3))
    so3.exp3(u_s[3:], E)
    so3.mm(R, E, R_des)
    _limit_pose(p_des, R_des, ref_p, ref_R, max_step_m, max_step_rad)  # step from the previous setpoint
    _limit_pose(p_des, R_des, p, R, max_off_m, max_off_rad)  # offset from the measured pose
    for i in range(3):
        ref_p[i] = p_des[i]
        for j in range(3):
            ref_R[i, j] = R_des[i, j]



@dataclass
class ServoGains:
    """PI gains per twist row (x, y, z, w_x, w_y, w_z) and per-tick limits.

    Units: translational rows give mm of offset per feature unit (mm or N), rotational rows
    rad per feature unit (mm or rad); ``ki`` the same per second.
    """

    kp: np.ndarray = field(default_factory=lambda: np.array([0.3, 0.3, 0.6, 0.004, 0.004, 0.2]))
    ki: np.ndarray = field(default_factory=lambda: np.array([0.5, 0.5, 6.0, 0.01, 0.01, 0.5]))
    max_step_mm: float = 0.5  # per servo tick (0.5 mm at 100 Hz = 50 mm/s)
    max_step_rad: float = 0.01  # per servo tick (1 rad/s at 100 Hz): a safety bound, not a shaping limit
    max_offset_mm: float = 15.0  # |x_des - x|, bounds the commanded force to K * 15 mm
    max_offset_rad: float = 0.2

    def __post_init__(self) -> None:
        self.kp = np.asarray(self.kp, dtype=float).reshape(6)
        self.ki = np.asarray(self.ki, dtype=float).reshape(6)
        self.validate()

    def validate(self) -> None:
        for name in ("kp", "ki"):
            v = getattr(self, name)
            lo, hi = GAIN_LIMITS[name]
            if not np.all(np.isfinite(v)) or (v < lo).any() or (v > hi).any():
                raise ValueError(f"{name} must be finite and within [{lo}, {hi}] per axis, got {v.tolist()}")
        for name in ("max_step_mm", "max_step_rad", "max_offset_mm", "max_offset_rad"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v > 0):
                raise ValueError(f"{name} must be a positive number, got {v!r}")


@dataclass
class Pose:
    """A pose of {s} in {g}: position (m) and rotation matrix."""

    p: np.ndarray = field(default_factory=lambda: np.zeros(3))
    R: np.ndarray = field(default_factory=lambda: np.eye(3))

    def copy(self) -> "Pose":
        return Pose(self.p.copy(), self.R.copy())

    def assign(self, p: np.ndarray, R: np.ndarray) -> None:
        self.p[:] = p
        self.R[:] = R


@dataclass
class _PCache:
    """What the servo derives from one P (recomputed only when P changes)."""

    version: int
    signed: np.ndarray  # P o G, 6 x 6
    active: np.ndarray  # bool (6,) twist rows driven by a feature


class TactileServo:
    """The 100 Hz tactile servo: features in, pose setpoint out (eq. 2, 6, 7, 8)."""

    def __init__(self, gains: ServoGains | None = None, dt: float = 0.01, row_scale: np.ndarray | None = None):
        """``row_scale``: per twist row, how much of the law's offset the rig carries out (1 for every
        row on the torque-controlled LWR the gains are tuned on; a position-controlled arm's
        interface scales the f row, console/runtime/control_interface.py)."""
        self.gains = gains or ServoGains()
        self.dt = dt
        self.integral = np.zeros(6)  # integral of the signed error per twist row
        self.ref = Pose()  # latest setpoint (holds inactive rows)
        self.e_s = np.zeros(6)  # last e_s = P (s_des - s_hat), per twist row
        self.u_s = np.zeros(6)  # last offset in {s} (m, rad)
        self._active_of: _PCache | None = None  # the P whose rows are active (None: no row, after a reset)
        self.accumulate = np.zeros(6, dtype=bool)  # twist rows whose setpoint integrates u (sliding)
        self._err = np.zeros(6)
        self._to_si = np.array([1e-3, 1e-3, 1e-3, 1.0, 1.0, 1.0])  # mm -> m on translation rows
        if row_scale is not None:  # (times the rig's row scale)
            self._to_si *= np.asarray(row_scale, dtype=float).reshape(6)
        self._cache: _PCache | None = None
        self._cache_of: Projection | None = None
        self._bumpless = False

    def reset(self, p: np.ndarray, R: np.ndarray, bumpless: bool = False) -> None:
        """Start servoing with the setpoint (p, R): clear the integral and hold this pose.

        ``bumpless``: (p, R) is the setpoint already commanded (e.g. the end of a guarded
        approach, which presses through the impedance spring); the first update then loads
        the integral so that the commanded offset continues instead of jumping back to the
        measured pose, which would release the contact.
        """
        self.integral[:] = 0.0
        self.ref.assign(p, R)
        self.e_s[:] = 0.0
        self.u_s[:] = 0.0
        self._active_of = None
        self._bumpless = bumpless

    def _derived(self, P: Projection) -> _PCache:
        c = self._cache
        if c is None or self._cache_of is not P or c.version != P.version:
            m = P.matrix
            c = _PCache(P.version, m * SIGN_MATRIX, m.any(axis=1))
            self._cache, self._cache_of = c, P
        return c

    def feature_error(self, s_hat: np.ndarray, s_des: np.ndarray, P: Projection) -> np.ndarray:
        """s_des - s_hat on the columns P reads (others 0); raises ``ValueError`` if an active
        feature has no finite setpoint or measurement (unused setpoints may be NaN)."""
        used = P.used_columns()
        if not feature_error_kernel(s_hat, s_des, used, self._err):
            bad = [SHAT_NAMES[j] for j in np.flatnonzero(used) if not math.isfinite(float(s_des[j]) - float(s_hat[j]))]
            raise ValueError(f"active feature(s) {', '.join(bad)} have no finite setpoint or measurement")
        return self._err

    def update(self, s_hat: np.ndarray, s_des: np.ndarray, P: Projection,
               p: np.ndarray, R: np.ndarray) -> Pose:
        """One servo tick: measured pose (p, R) of {s} in {g} -> new setpoint (kept in ``self.ref``)."""
        g, c = self.gains, self._derived(P)
        d = self.feature_error(s_hat, s_des, P)
        active = c.active
        if c is not self._active_of:  # a new P: a row that became (in)active starts from zero
            was = self._active_of.active if self._active_of is not None else np.zeros(6, dtype=bool)
            self.integral[active != was] = 0.0
            self._active_of = c
        servo_step(d, P.matrix, c.signed, active, self.accumulate, g.kp, g.ki, self.dt, self._to_si,
                           p, R, self.ref.p, self.ref.R, self.integral, self._bumpless,
                           g.max_step_mm * 1e-3, g.max_step_rad, g.max_offset_mm * 1e-3,
                           g.max_offset_rad, g.max_offset_mm, self.e_s, self.u_s)
        self._bumpless = False
        return self.ref


def warm_up() -> None:
    """Load the compiled kernels before a paced loop starts."""
    so3.warm_up()
    z3, z6 = np.zeros(3), np.zeros(6)
    feature_error_kernel(z6, z6, np.ones(6, dtype=bool), np.zeros(6))
    servo_step(z6, np.zeros((6, 6)), np.zeros((6, 6)), np.zeros(6, dtype=bool), np.zeros(6, dtype=bool), z6, z6,
               0.01, np.ones(6),
               z3, np.eye(3), np.zeros(3), np.eye(3), np.zeros(6), False, 1e-3, 1e-2, 1e-2, 0.1, 10.0,
               np.zeros(6), np.zeros(6))
