"""Tactile servo law (SPEC section 5; edge-CF eq. 2, 6, 7, 8; ZMP seed's PI regulator).

    e_s   = P (s_des - s_hat)                              (eq. 2, 6)   feature error per twist row
    u_s   = G o (K_P e_s + K_I integral e_s)               (eq. 8)      offset in {s}, mm / rad
    u_g   = Ad_{g<-s} u_s                                  (eq. 8)      the same offset in {g}
    x_des = x + u_g                                        (eq. 7)      new pose setpoint

``G`` holds the physical sign of each allowed P entry (how moving along a twist axis changes
the feature), so positive gains always reduce the error; the signs below are derived from the
geometry and confirmed by the closed-loop tests, not copied from the seeds (SPEC 4):

- CoP_x -> x, CoP_y -> y: moving {s} by +d moves the contact by -d in {s}: G = -1.
- f -> z: {s}z points out of the pad into the object; moving along +z presses harder: G = +1.
- alpha_z -> w_z: turning {s} by +t about its normal turns the edge by -t in {s}: G = -1.
- ZMP_x -> w_y: more pressure at the +x end makes ZMP_x negative; +w_y lifts the +x end: G = +1.
- ZMP_y -> w_x: more pressure at the +y end makes ZMP_y negative; +w_x presses the +y end: G = -1.
- CoP -> rotation (point contact, a1/a2 = 0): the same sign as the ZMP entry of that row,
  because with a1 = 0 the ZMP_x column *is* CoP_x and both switch mechanisms must move alike.

Decisions:

- ``x`` in eq. 7 is the *measured* pose (forward kinematics at the servo tick). With the
  impedance spring in between, a pure P law would settle at f = f_des K K_P / (1 + K K_P);
  the integral term of the ZMP seed carries the spring offset that presses f_des.
- Twist rows that P leaves inactive hold the pose they had (artificial constraint): their
  offset is the error to the latched reference, so friction cannot drag them away.
- Every servo tick the setpoint may move at most ``max_step_mm`` / ``max_step_rad`` from the
  previous setpoint, and never further than ``max_offset_mm`` / ``max_offset_rad`` from the
  measured pose; with the impedance stiffness that bounds the force the servo can command.
- Ad_{g<-s} is taken at the {s} origin (the impedance law works on the {s} frame with
  world-aligned axes), where it reduces to blockdiag(R_gs, R_gs).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin

from console.jacobian import ALLOWED_ENTRIES, SHAT_NAMES, TWIST_NAMES, Projection

ENTRY_SIGN: dict[tuple[str, str], float] = {
    ("CoP_x", "x"): -1.0, ("ZMP_x", "x"): -1.0,
    ("CoP_y", "y"): -1.0, ("ZMP_y", "y"): -1.0,
    ("f", "z"): 1.0,
    ("CoP_y", "w_x"): -1.0, ("ZMP_y", "w_x"): -1.0,
    ("CoP_x", "w_y"): 1.0, ("ZMP_x", "w_y"): 1.0,
    ("alpha_z", "w_z"): -1.0,
}
assert set(ENTRY_SIGN) == set(ALLOWED_ENTRIES)

SIGN_MATRIX = np.zeros((6, 6))
for (_f, _a), _s in ENTRY_SIGN.items():
    SIGN_MATRIX[TWIST_NAMES.index(_a), SHAT_NAMES.index(_f)] = _s

# Range checks of the tunable values (also used by the console to refuse bad input).
GAIN_LIMITS = {"kp": (0.0, 5.0), "ki": (0.0, 20.0)}


@dataclass
class ServoGains:
    """PI gains per twist row (x, y, z, w_x, w_y, w_z) and per-tick limits.

    Units: translational rows give mm of offset per feature unit (mm or N), rotational rows
    rad per feature unit (mm or rad); ``ki`` the same per second.
    """

    kp: np.ndarray = field(default_factory=lambda: np.array([0.3, 0.3, 0.6, 0.004, 0.004, 0.2]))
    ki: np.ndarray = field(default_factory=lambda: np.array([0.5, 0.5, 6.0, 0.01, 0.01, 0.5]))
    max_step_mm: float = 0.5  # per servo tick (0.5 mm at 100 Hz = 50 mm/s)
    max_step_rad: float = 0.002  # per servo tick (0.2 rad/s at 100 Hz; see below)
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


def _clip_norm(v: np.ndarray, limit: float) -> np.ndarray:
    n = float(np.linalg.norm(v))
    return v * (limit / n) if n > limit else v


class TactileServo:
    """The 100 Hz tactile servo: features in, pose setpoint out (eq. 2, 6, 7, 8)."""

    def __init__(self, gains: ServoGains | None = None, dt: float = 0.01):
        self.gains = gains or ServoGains()
        self.dt = dt
        self.integral = np.zeros(6)  # integral of the signed error per twist row
        self.ref = Pose()  # latest setpoint (holds inactive rows)
        self.e_s = np.zeros(6)  # last e_s = P (s_des - s_hat), per twist row
        self.u_s = np.zeros(6)  # last offset in {s} (m, rad)
        self._active = np.zeros(6, dtype=bool)
        self._err = np.zeros(6)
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
        self._active[:] = False
        self._bumpless = bumpless

    def feature_error(self, s_hat: np.ndarray, s_des: np.ndarray, P: Projection) -> np.ndarray:
        """e_s = P (s_des - s_hat), one entry per twist row (eq. 6). Unused setpoints may be NaN."""
        d = np.subtract(s_des, s_hat, out=self._err)
        used = P.matrix.any(axis=0)
        d[~used] = 0.0
        if not np.isfinite(d).all():
            bad = [SHAT_NAMES[i] for i in np.nonzero(~np.isfinite(d))[0]]
            raise ValueError(f"active feature(s) {', '.join(bad)} have no finite setpoint or measurement")
        return P.matrix @ d

    def update(self, s_hat: np.ndarray, s_des: np.ndarray, P: Projection,
               p: np.ndarray, R: np.ndarray) -> Pose:
        """One servo tick: measured pose (p, R) of {s} in {g} -> new setpoint (kept in ``self.ref``)."""
        g = self.gains
        active = P.active_rows()
        e = self.feature_error(s_hat, s_des, P)
        self.e_s[:] = e
        signed = (P.matrix * SIGN_MATRIX).sum(axis=1) * e  # G o e_s
        # Integrate active rows; a row that became (in)active starts from zero.
        self.integral[active != self._active] = 0.0
        self._active[:] = active
        if self._bumpless:  # load the integral with the offset the previous setpoint commanded
            self._bumpless = False
            offset = np.concatenate((1e3 * (R.T @ (self.ref.p - p)), pin.log3(R.T @ self.ref.R)))
            with np.errstate(divide="ignore", invalid="ignore"):
                load = np.where(g.ki > 0, (offset - g.kp * signed) / g.ki, 0.0)
            self.integral[active] = load[active]
        self.integral[active] += signed[active] * self.dt
        # Anti-windup: the integral alone may not exceed the offset limit.
        lim = np.where(np.arange(6) < 3, g.max_offset_mm, g.max_offset_rad)
        with np.errstate(divide="ignore", invalid="ignore"):
            i_max = np.where(g.ki > 0, lim / np.maximum(g.ki, 1e-12), 0.0)
        np.clip(self.integral, -i_max, i_max, out=self.integral)
        u = g.kp * signed + g.ki * self.integral  # mm and rad
        u[:3] *= 1e-3
        # Inactive rows hold the latched reference, expressed in {s}.
        hold_v = R.T @ (self.ref.p - p)
        hold_w = pin.log3(R.T @ self.ref.R)
        delta = np.where(active, u, np.concatenate((hold_v, hold_w)))
        self.u_s[:] = delta
        # x_des = x + Ad_{g<-s} delta, then the step and offset limits.
        p_des = p + R @ delta[:3]
        R_des = R @ pin.exp3(delta[3:])
        step_p = _clip_norm(p_des - self.ref.p, g.max_step_mm * 1e-3)
        step_w = _clip_norm(pin.log3(R_des @ self.ref.R.T), g.max_step_rad)
        p_des = self.ref.p + step_p
        R_des = pin.exp3(step_w) @ self.ref.R
        off_p = _clip_norm(p_des - p, g.max_offset_mm * 1e-3)
        off_w = _clip_norm(pin.log3(R_des @ R.T), g.max_offset_rad)
        self.ref.assign(p + off_p, pin.exp3(off_w) @ R)
        return self.ref
