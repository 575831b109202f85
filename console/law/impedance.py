"""Cartesian impedance control of the sensor frame {s} at 1 kHz (docs/method.md §5, eq. 1).

    tau = J^T (K (x_des - x) - D xdot) + [g(q)] + N^T tau_0 + tau_lim,   saturated at tau_max
    tau_0 = k_n (q_post - q) - d_n qdot                                   posture torque

- J: frame Jacobian of {s}, LOCAL_WORLD_ALIGNED (linear velocity of the {s} origin, axes of {g}).
- x_des - x: position error p_des - p and rotation error log3(R_des R^T), both in {g} axes.
- K = diag(k_t, k_t, k_t, k_r, k_r, k_r).
- D: modal damping on the Cartesian inertia Lambda = (J M^-1 J^T)^-1 of the controller's model
  (which carries the plant's rotor inertia, ``console/model/robot.py``):
      D = 2 zeta K^1/2 sqrtm(K^-1/2 Lambda K^-1/2) K^1/2
  so that every mode of the linearised closed loop Lambda xdd + D xd + K x = 0 has the damping
  ratio zeta (the papers' "damping ratio 0.7"); with a diagonal Lambda it is the textbook
  D_i = 2 zeta sqrt(K_i Lambda_ii).
- N^T = I - J^T Lambda J M^-1, the dynamically consistent null-space projector: the posture
  torque accelerates no Cartesian coordinate (J M^-1 N^T = 0), so it never disturbs the task.
- g(q): gravity of the controller's model. ``ImpedanceParams.gravity = False`` leaves it out for
  a robot whose controller compensates gravity itself (the KUKA KRC in joint-impedance mode).
- tau_lim: a spring pushing away from each joint limit inside a margin.

D and N^T change slowly with q; they are refreshed every ``slow_every`` ticks (50 Hz by
default) to keep the 1 kHz tick cheap. The rubber cover's compliance (d = C f) adds in series
with K and needs no term here: with x_des = x the commanded wrench is zero whatever the cover's
deflection.

Compiled kernel ``impedance_torque`` (numba) beside its numpy reference ``impedance_torque_ref``;
the damping and projector are numpy (``damping_and_projector``), run at the slow rate.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin
from numba import njit

from console.model import chain, so3


@dataclass
class ImpedanceParams:
    k_trans: float = 1000.0  # N/m (the papers' KUKA setting)
    k_rot: float = 50.0  # Nm/rad
    zeta: float = 0.7  # damping ratio
    k_null: float = 20.0  # Nm/rad, posture spring in the null space
    d_null: float = 2.0  # Nms/rad
    limit_margin: float = 0.15  # rad from a joint limit where the limit spring starts
    k_limit: float = 200.0  # Nm/rad
    slow_every: int = 20  # ticks between refreshes of damping and null-space projector (50 Hz)
    gravity: bool = True  # add g(q); False where the robot's own controller compensates it

    LIMITS = {"k_trans": (50.0, 5000.0), "k_rot": (2.0, 300.0), "zeta": (0.1, 2.0)}

    def validate(self) -> None:
        for name, (lo, hi) in self.LIMITS.items():
            v = getattr(self, name)
            if not (np.isfinite(v) and lo <= v <= hi):
                raise ValueError(f"{name} must be within [{lo}, {hi}], got {v!r}")


@dataclass
class Kinematics:
    """The controller's view of the arm at one tick (filled in place)."""

    p: np.ndarray = field(default_factory=lambda: np.zeros(3))
    R: np.ndarray = field(default_factory=lambda: np.eye(3))
    J: np.ndarray = field(default_factory=lambda: np.zeros((6, 7)))
    xdot: np.ndarray = field(default_factory=lambda: np.zeros(6))


# -- the slow part: damping and null-space projector (numpy, 50 Hz) -------------------------------
def damping_and_projector(J: np.ndarray, Minv: np.ndarray, K: np.ndarray, zeta: float
                          ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(D, N^T, Lambda) of eq. 1 for the Jacobian J, inverse mass matrix M^-1 and stiffness K.

    Lambda = (J M^-1 J^T)^-1; D = 2 zeta K^1/2 sqrtm(K^-1/2 Lambda K^-1/2) K^1/2;
    N^T = I - J^T Lambda J M^-1. A singular J gives a pseudo-inverse Lambda (no NaN).
    """
    JM = J @ Minv
    A = JM @ J.T
    w, U = np.linalg.eigh(A)  # A is symmetric: its pseudo-inverse from one eigh (numpy's pinv rule)
    keep = w > 1e-15 * max(float(w[-1]), 0.0)
    Lam = (U * np.where(keep, 1.0 / np.where(keep, w, 1.0), 0.0)) @ U.T
    s = np.sqrt(K)
    mu, V = np.linalg.eigh(Lam / np.outer(s, s))
    root = (V * np.sqrt(np.clip(mu, 0.0, None))) @ V.T
    D = 2.0 * zeta * (s[:, None] * root * s[None, :])
    Nt = np.eye(J.shape[1]) - J.T @ Lam @ JM
    return D, Nt, Lam


# -- the 1 kHz part: eq. 1 ------------------------------------------------------------------------
def impedance_torque_ref(p_des, R_des, p, R, J, xdot, K, D, Nt, q_post, k_null, d_null, q, qd, g,
                         q_lo, q_hi, k_limit, tau_max) -> np.ndarray:
    """Numpy reference of ``impedance_torque`` (eq. 1), for reading and for the tests."""
    err = np.concatenate([p_des - p, so3.log3_ref(R_des @ R.T)])
    wrench = K * err - D @ xdot
    tau0 = k_null * (q_post - q) - d_null * qd
    tau_lim = k_limit * (np.clip(q, q_lo, q_hi) - q)
    return np.clip(J.T @ wrench + g + Nt @ tau0 + tau_lim, -tau_max, tau_max)


@njit(cache=True)
def impedance_torque(p_des, R_des, p, R, J, xdot, K, D, Nt, q_post, k_null, d_null, q, qd, g,
                     near_limits, q_lo, q_hi, k_limit, tau_max, err, wrench, tau0, tau, Re):
    """Eq. 1, compiled: fills err (x_des - x), wrench (K err - D xdot), tau0 (posture) and tau;
    ``Re`` (3 x 3) is work space (R_des R^T).

    ``near_limits`` False skips the limit springs (no joint is within reach of its margin)."""
    so3.mmt(R_des, R, Re)
    so3.log3(Re, err[3:])
    for i in range(3):
        err[i] = p_des[i] - p[i]
    for i in range(6):
        w = K[i] * err[i]
        for j in range(6):
            w -= D[i, j] * xdot[j]
        wrench[i] = w
    n = q.shape[0]
    for j in range(n):
        tau0[j] = k_null * (q_post[j] - q[j]) - d_null * qd[j]
    for j in range(n):
        t = g[j]
        for i in range(6):
            t += J[i, j] * wrench[i]
        for k in range(n):
            t += Nt[j, k] * tau0[k]
        if near_limits:
            if q[j] < q_lo[j]:
                t += k_limit * (q_lo[j] - q[j])
            elif q[j] > q_hi[j]:
                t += k_limit * (q_hi[j] - q[j])
        tau[j] = min(max(t, -tau_max[j]), tau_max[j])


def warm_up() -> None:
    """Load the compiled kernels before a paced loop starts (not as a late tick mid-run)."""
    so3.warm_up()
    chain.warm_up()
    z3, z6, z7, I3 = np.zeros(3), np.zeros(6), np.zeros(7), np.eye(3)
    impedance_torque(z3, I3, z3, I3, np.zeros((6, 7)), z6, z6, np.zeros((6, 6)), np.zeros((7, 7)), z7,
                     0.0, 0.0, z7, z7, z7, False, z7, z7, 0.0, np.ones(7), np.zeros(6), np.zeros(6),
                     np.zeros(7), np.zeros(7), np.zeros((3, 3)))


class CartesianImpedance:
    """Eq. 1 on a Pinocchio model of the arm (never the plant's internals)."""

    def __init__(self, model: pin.Model, frame: str, tau_max: np.ndarray,
                 q_min: np.ndarray, q_max: np.ndarray, q_posture: np.ndarray,
                 params: ImpedanceParams | None = None):
        self.model = model
        self.data = model.createData()
        if not model.existFrame(frame):
            raise ValueError(f"frame {frame!r} not in the robot model")
        self.fid = model.getFrameId(frame)
        try:
            self._chain: chain.SerialChain | None = chain.SerialChain.from_model(model, self.fid)
            self._chain_T = np.zeros((model.njoints - 1, 4, 4))
        except ValueError:
            self._chain = None
        self.params = params or ImpedanceParams()
        self.params.validate()
        nv = model.nv
        self.tau_max = np.asarray(tau_max, float)
        self.q_min = np.asarray(q_min, float)
        self.q_max = np.asarray(q_max, float)
        self.q_posture = np.asarray(q_posture, float).copy()
        self._near_limits = True
        self._q_lo = self.q_min + self.params.limit_margin
        self._q_hi = self.q_max - self.params.limit_margin
        self.kin = Kinematics()
        self.K = np.zeros(6)
        self.D = np.zeros((6, 6))
        self.Nt = np.eye(nv)  # N^T, the dynamically consistent null-space projector
        self.Lambda = np.eye(6)
        self.tau = np.zeros(nv)
        self.wrench = np.zeros(6)  # commanded Cartesian wrench (before gravity), for monitoring
        self._err = np.zeros(6)
        self._Re = np.zeros((3, 3))
        self._lower = np.tril_indices(nv, -1)
        self._tau0 = np.zeros(nv)
        self._zero_g = np.zeros(nv)
        self._tick = 0
        self.defer_slow = False  # refresh D and N^T in after_command (one tick later), not in torque
        self._slow_due = False
        self.set_stiffness(self.params.k_trans, self.params.k_rot)

    def set_stiffness(self, k_trans: float, k_rot: float, zeta: float | None = None) -> None:
        p = self.params
        p.k_trans, p.k_rot = float(k_trans), float(k_rot)
        if zeta is not None:
            p.zeta = float(zeta)
        p.validate()
        self.K[:3], self.K[3:] = p.k_trans, p.k_rot
        self._tick = 0  # refresh damping on the next tick

    def kinematics(self, q: np.ndarray, qd: np.ndarray) -> Kinematics:
        """Forward kinematics, Jacobian and twist of {s} (one pass; call once per tick).

        Compiled (``console/model/chain.py``, checked against Pinocchio there) when the model is a
        chain of revolute-z joints, as the LWR 4+ is; through Pinocchio otherwise."""
        k = self.kin
        if self._chain is not None:
            chain.fk_jacobian(q, self._chain.M, self._chain.M_s, self._chain_T, k.p, k.R, k.J)
        else:
            k.p[:], k.R[:], k.J[:] = chain.fk_jacobian_ref(self.model, self.data, self.fid, q)
        np.dot(k.J, qd, out=k.xdot)
        return k

    def _refresh_slow(self, q: np.ndarray) -> None:
        """Damping, null-space projector and limit-spring activity (every ``slow_every`` ticks)."""
        Minv = pin.computeMinverse(self.model, self.data, q)  # the upper triangle only:
        Minv[self._lower] = Minv.T[self._lower]  # mirror it
        self.D[:], self.Nt[:], self.Lambda[:] = damping_and_projector(self.kin.J, Minv, self.K, self.params.zeta)
        prm = self.params
        # Joints cannot travel 0.05 rad within one refresh period: evaluate the limit springs
        # at 1 kHz only while some joint is that close to its margin.
        self._q_lo = self.q_min + prm.limit_margin
        self._q_hi = self.q_max - prm.limit_margin
        self._near_limits = bool(((q < self._q_lo + 0.05) | (q > self._q_hi - 0.05)).any())

    def torque(self, q: np.ndarray, qd: np.ndarray, p_des: np.ndarray, R_des: np.ndarray) -> np.ndarray:
        """Eq. 1 for the setpoint (p_des, R_des) of {s}, using the kinematics of this tick.

        ``kinematics(q, qd)`` must have been called for the same (q, qd). Returns the internal
        torque buffer (saturated at the joint torque limits).
        """
        prm, k = self.params, self.kin
        if self._tick % prm.slow_every == 0:
            if self.defer_slow:
                self._slow_due = True
            else:
                self._refresh_slow(q)
        self._tick += 1
        g = pin.computeGeneralizedGravity(self.model, self.data, q) if prm.gravity else self._zero_g
        impedance_torque(p_des, R_des, k.p, k.R, k.J, k.xdot, self.K, self.D, self.Nt,
                         self.q_posture, prm.k_null, prm.d_null, q, qd, g,
                         self._near_limits, self._q_lo, self._q_hi, prm.k_limit,
                         self.tau_max, self._err, self.wrench, self._tau0, self.tau, self._Re)
        return self.tau

    def after_command(self, q: np.ndarray) -> None:
        """With ``defer_slow``: the due refresh of damping and projector, run once the torque
        has gone out (on a device clock, out of the time between packet in and command out)."""
        if self._slow_due:
            self._slow_due = False
            self._refresh_slow(q)

    def compute(self, q: np.ndarray, qd: np.ndarray, p_des: np.ndarray, R_des: np.ndarray) -> np.ndarray:
        """Kinematics and torque in one call (tests, tools)."""
        self.kinematics(q, qd)
        return self.torque(q, qd, p_des, R_des)
