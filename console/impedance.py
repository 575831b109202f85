"""Cartesian impedance control of the sensor frame {s} at 1 kHz (SPEC section 5, edge-CF eq. 1).

    tau = J^T (K (x_des - x) - D xdot) + g(q) + n n^T (k_n (q_post - q) - d_n qdot) + tau_lim

- J: frame Jacobian of {s}, LOCAL_WORLD_ALIGNED (linear velocity of the {s} origin, axes of {g}).
- x_des - x: position error p_des - p and rotation error log3(R_des R^T), both in {g} axes.
- K = diag(k_t, k_t, k_t, k_r, k_r, k_r); D = 2 zeta sqrt(K Lambda) per axis, with
  Lambda = (J M^-1 J^T)^-1 the Cartesian inertia (the "damping ratio 0.7" of the seeds).
- n: unit vector of null(J) (the LWR's 7th degree of freedom, the elbow); the posture term
  only acts there, so it never disturbs the Cartesian task. n n^T = I - J^+ J for a full-rank
  6 x 7 J.
- tau_lim: a spring pushing away from each joint limit inside a margin.
- The sum is saturated at the joint torque limits.

Damping and the null vector change slowly with q; they are refreshed every
``slow_every`` ticks (50 Hz by default) to keep the 1 kHz tick cheap.
The rubber cover's compliance (d = C f) adds in series with K and needs no term here: with
x_des = x the commanded wrench is zero whatever the cover's deflection (edge-CF, after eq. 3).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin

from console import kernels


@dataclass
class ImpedanceParams:
    k_trans: float = 1000.0  # N/m (the seeds' KUKA setting)
    k_rot: float = 50.0  # Nm/rad
    zeta: float = 0.7  # damping ratio
    k_null: float = 20.0  # Nm/rad, posture spring in the null space
    d_null: float = 2.0  # Nms/rad
    limit_margin: float = 0.15  # rad from a joint limit where the limit spring starts
    k_limit: float = 200.0  # Nm/rad
    slow_every: int = 20  # ticks between refreshes of damping and null vector (50 Hz)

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


class CartesianImpedance:
    """Eq. (1) on a Pinocchio model of the arm (never the plant's internals)."""

    def __init__(self, model: pin.Model, frame: str, tau_max: np.ndarray,
                 q_min: np.ndarray, q_max: np.ndarray, q_posture: np.ndarray,
                 params: ImpedanceParams | None = None):
        self.model = model
        self.data = model.createData()
        if not model.existFrame(frame):
            raise ValueError(f"frame {frame!r} not in the robot model")
        self.fid = model.getFrameId(frame)
        self.params = params or ImpedanceParams()
        self.params.validate()
        nv = model.nv
        self.tau_max = np.asarray(tau_max, float)
        self._neg_tau_max = -self.tau_max
        self._null_ref = 0.0
        self._kn_n = np.zeros(nv)
        self._dn_n = np.zeros(nv)
        self._near_limits = True
        self._n_new = np.zeros(nv)
        self.q_min = np.asarray(q_min, float)
        self.q_max = np.asarray(q_max, float)
        self.q_posture = np.asarray(q_posture, float).copy()
        # J and the null direction n stacked, so that J^T w + n s is one product [w, s] @ A.
        self._A = np.zeros((7, nv))
        self._v = np.zeros(7)
        self.kin = Kinematics(J=self._A[:6])
        self.K = np.zeros(6)
        self.D = np.zeros(6)
        self.null = np.zeros(nv)
        self.tau = np.zeros(nv)
        self.wrench = np.zeros(6)  # commanded Cartesian wrench (before gravity), for monitoring
        self._err = np.zeros(6)
        self._tick = 0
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
        """Forward kinematics, Jacobian and twist of {s} (one pass; call once per tick)."""
        m, d, k = self.model, self.data, self.kin
        pin.computeJointJacobians(m, d, q)
        H = pin.updateFramePlacement(m, d, self.fid).homogeneous
        k.J[:] = pin.getFrameJacobian(m, d, self.fid, pin.LOCAL_WORLD_ALIGNED)
        k.p[:] = H[:3, 3]
        k.R[:] = H[:3, :3]
        np.dot(k.J, qd, out=k.xdot)
        return k

    def _refresh_slow(self, q: np.ndarray) -> None:
        """Damping and the null-space direction (every ``slow_every`` ticks).

        D_i = 2 zeta sqrt(K_i m_i) with m_i = 1 / (J M^-1 J^T)_ii, the apparent mass of {s}
        along axis i; n = the normalised generalised cross product of J's rows,
        n_c = (-1)^c det(J without column c), which spans null(J) for a full-rank 6 x 7 J.
        """
        Minv = pin.computeMinverse(self.model, self.data, q)  # full symmetric matrix
        n = self._n_new
        kernels.damping_and_null(self.kin.J, Minv, self.K, self.params.zeta, self.null, self.D, n)
        self.null[:] = n
        self._A[6] = n
        prm = self.params
        self._null_ref = prm.k_null * float(n @ self.q_posture)
        self._kn_n = prm.k_null * n
        self._dn_n = prm.d_null * n
        # Joints cannot travel 0.05 rad within one refresh period: evaluate the limit springs
        # at 1 kHz only while some joint is that close to its margin.
        self._q_lo = self.q_min + prm.limit_margin
        self._q_hi = self.q_max - prm.limit_margin
        self._near_limits = bool(((q < self._q_lo + 0.05) | (q > self._q_hi - 0.05)).any())

    def torque(self, q: np.ndarray, qd: np.ndarray, p_des: np.ndarray, R_des: np.ndarray) -> np.ndarray:
        """Eq. (1) for the setpoint (p_des, R_des) of {s}, using the kinematics of this tick.

        ``kinematics(q, qd)`` must have been called for the same (q, qd). Returns the internal
        torque buffer (saturated at the joint torque limits).
        """
        prm, k = self.params, self.kin
        if self._tick % prm.slow_every == 0:
            self._refresh_slow(q)
        self._tick += 1
        g = pin.computeGeneralizedGravity(self.model, self.data, q)
        kernels.impedance_torque(p_des, R_des, k.p, k.R, self._A, k.xdot, self.K, self.D,
                                 self._null_ref, self._kn_n, self._dn_n, q, qd, g,
                                 self._near_limits, self._q_lo, self._q_hi, prm.k_limit,
                                 self.tau_max, self._err, self.wrench, self.tau)
        tau = self.tau
        return tau

    def compute(self, q: np.ndarray, qd: np.ndarray, p_des: np.ndarray, R_des: np.ndarray) -> np.ndarray:
        """Kinematics and torque in one call (tests, tools)."""
        self.kinematics(q, qd)
        return self.torque(q, qd, p_des, R_des)
