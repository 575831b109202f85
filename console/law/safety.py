"""Safety supervision of everything that moves the arm.

Checked every 1 kHz tick (cheap comparisons) and on every tactile frame:

- force: measured tactile force above ``max_force_n``            -> emergency stop
- workspace: {s} origin outside the box ``workspace_min/max``     -> emergency stop
- joints: a joint closer than ``joint_margin_rad`` to its limit   -> emergency stop
- joint speed above the arm's velocity limit, or a non-finite state -> emergency stop
- tactile watchdog: no new frame for ``tactile_timeout_s`` while servoing -> hold
- bad frames: ``max_bad_frames`` consecutive invalid frames (NaN, inf, negative) -> hold
- the operator's EMERGENCY STOP                                  -> emergency stop
- a hardware fault (FRI link, docs/method.md §9)                  -> hold, latched until re-armed

"hold" and "estop" both freeze the pose setpoint at the *measured* pose of the moment (the
impedance law then commands no wrench) with the tactile command zeroed. A hold clears itself
when the cause goes away (frames flow again); an emergency stop stays until the operator
re-arms explicitly (``rearm``), and re-arming is refused while its cause persists.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from numba import njit

from console.law.states import ESTOP, HOLD, OK  # noqa: F401  (re-exported)


@njit(cache=True)
def within_limits(q, p, force, qd, has_qd, ws_min, ws_max, q_lo, q_hi, margin, qd_max, max_force):
    """The per-tick check, compiled: False if the force, the workspace box, a joint's margin or
    a joint's speed is violated, or anything is NaN (every comparison with NaN is False).
    ``SafetyMonitor._describe`` (numpy) is its reference and says which limit."""
    if not force <= max_force:
        return False
    for i in range(3):
        if not ws_min[i] <= p[i] <= ws_max[i]:
            return False
    for j in range(q.shape[0]):
        if not q_lo[j] + margin <= q[j] <= q_hi[j] - margin:
            return False
        if has_qd and not -qd_max[j] <= qd[j] <= qd_max[j]:
            return False
    return True


def warm_up() -> None:
    """Load the compiled check before a paced loop starts."""
    z3, z7 = np.zeros(3), np.zeros(7)
    within_limits(z7, z3, 0.0, z7, True, z3, z3, z7, z7, 0.0, z7, 1.0)


@dataclass
class SafetyLimits:
    max_force_n: float = 20.0
    workspace_min: np.ndarray = field(default_factory=lambda: np.array([0.2, -0.5, 0.095]))
    workspace_max: np.ndarray = field(default_factory=lambda: np.array([0.9, 0.5, 0.8]))
    joint_margin_rad: float = 0.05
    tactile_timeout_s: float = 0.05
    max_bad_frames: int = 5

    def __setattr__(self, name: str, value) -> None:
        """The limits the compiled check reads are kept as float arrays and floats, so the
        per-tick check passes them as they are (an operator's list or int is converted here)."""
        if name in ("workspace_min", "workspace_max"):
            v = np.array(value, dtype=float)
            if v.shape != (3,):
                raise ValueError(f"{name} must be 3 numbers (x, y, z in m), got {value!r}")
            value = v
        elif name in ("max_force_n", "joint_margin_rad"):
            value = float(value)
        object.__setattr__(self, name, value)


@dataclass
class SafetyMonitor:
    limits: SafetyLimits = field(default_factory=SafetyLimits)
    q_min: np.ndarray = field(default_factory=lambda: np.full(7, -np.inf))
    q_max: np.ndarray = field(default_factory=lambda: np.full(7, np.inf))
    qd_max: np.ndarray = field(default_factory=lambda: np.full(7, np.inf))
    state: str = OK
    reason: str = ""
    bad_frames: int = 0
    trips: int = 0
    latched: bool = False  # a hold that only a re-arm clears (hardware faults)
    _frames_clear: bool = False

    def __post_init__(self) -> None:
        self._q_lo = np.asarray(self.q_min, float).copy()
        self._q_hi = np.asarray(self.q_max, float).copy()
        self._qd_max = np.asarray(self.qd_max, float).copy()

    def trip(self, reason: str) -> None:
        """Emergency stop (latched until ``rearm``)."""
        if self.state != ESTOP:
            self.trips += 1
        self.state, self.reason = ESTOP, reason

    def hold(self, reason: str, clears_with_frames: bool = False, latched: bool = False,
             replace: bool = False) -> None:
        """Hold the pose. ``clears_with_frames``: the hold ends by itself when valid tactile
        frames flow again (watchdog, bad frames); any other hold stays until ``rearm`` or until
        its source releases it (``release_hold``). A ``latched`` hold (a hardware fault, which
        also replaces a plain hold) ignores ``release_hold`` and waits for ``rearm``;
        ``replace`` gives a plain hold a more specific reason (a device error behind a watchdog)."""
        if self.state == OK or (self.state == HOLD and not self.latched and (latched or replace)):
            self.state, self.reason = HOLD, reason
            self._frames_clear = clears_with_frames and not latched
            self.latched = latched

    def release_hold(self) -> None:
        if self.state == HOLD and not self.latched:
            self.state, self.reason = OK, ""

    def rearm(self, q: np.ndarray, p: np.ndarray, force: float, qd: np.ndarray | None = None) -> tuple[bool, str]:
        """Operator re-arm: allowed only if no limit (joint speed included) is violated now."""
        why = self.violation(q, p, force, qd)
        if why:
            return False, f"cannot re-arm: {why}"
        self.state, self.reason, self.bad_frames, self.latched = OK, "", 0, False
        return True, "re-armed"

    def violation(self, q: np.ndarray, p: np.ndarray, force: float, qd: np.ndarray | None = None) -> str:
        """The first limit violated by this state, or '' (every tick: one compiled check, and
        the description only when it fails)."""
        lim = self.limits
        if within_limits(q, p, float(force), q if qd is None else qd, qd is not None, lim.workspace_min,
                         lim.workspace_max, self._q_lo, self._q_hi, lim.joint_margin_rad, self._qd_max, lim.max_force_n):
            return ""
        return self._describe(q, p, force, qd)

    def _describe(self, q: np.ndarray, p: np.ndarray, force: float, qd: np.ndarray | None) -> str:
        lim, m = self.limits, self.limits.joint_margin_rad
        if not (np.isfinite(force) and np.isfinite(p).all() and np.isfinite(q).all()
                and (qd is None or np.isfinite(qd).all())):
            return "non-finite robot state (force, pose or joints): the plant or a driver failed"
        if force > lim.max_force_n:
            return f"force {force:.1f} N above the limit {lim.max_force_n:.1f} N"
        if (p < lim.workspace_min).any() or (p > lim.workspace_max).any():
            return f"sensor at {np.round(p, 3).tolist()} m left the workspace"
        bad = np.nonzero((q < self.q_min + m) | (q > self.q_max - m))[0]
        if bad.size:
            return f"joint {int(bad[0]) + 1} at {np.degrees(q[bad[0]]):.1f} deg is at its limit"
        if qd is not None:
            bad = np.nonzero(np.abs(qd) > self.qd_max)[0]
            if bad.size:
                j = int(bad[0])
                return (f"joint {j + 1} moving at {np.degrees(abs(qd[j])):.0f} deg/s, above its limit "
                        f"{np.degrees(self.qd_max[j]):.0f} deg/s")
        return ""

    def check(self, q: np.ndarray, p: np.ndarray, force: float, qd: np.ndarray | None = None) -> str:
        why = self.violation(q, p, force, qd)
        if why:
            self.trip(why)
        return self.state

    def frame_ok(self) -> None:
        self.bad_frames = 0
        if self.state == HOLD and self._frames_clear:
            self.release_hold()

    def frame_bad(self, why: str) -> None:
        self.bad_frames += 1
        if self.bad_frames >= self.limits.max_bad_frames:
            self.hold(f"{self.bad_frames} bad tactile frames in a row ({why})", clears_with_frames=True)
