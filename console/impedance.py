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
``slow_every`` ticks (100 Hz by default) to keep the 1 kHz tick cheap.
The rubber cover's compliance (d = C f) adds in series with K and needs no term here: with
x_des = x the commanded wrench is zero whatever the cover's deflection (edge-CF, after eq. 3).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin


@dataclass
class ImpedanceParams:
    k_trans: float = 1000.0  # N/m (the seeds' KUKA setting)
    k_rot: float = 50.0  # Nm/rad
    zeta: float = 0.7  # damping ratio
    k_null: float = 20.0  # Nm/rad, posture spring in the null space
    d_null: float = 2.0  # Nms/rad
    limit_margin: float = 0.15  # rad from a joint limit where the limit spring starts
    k_limit: float = 200.0  # Nm/rad
    slow_every: int = 10  # ticks between refreshes of damping and null vector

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
        self.q_min = np.asarray(q_min, float)
        self.q_max = np.asarray(q_max, float)
        self.q_posture = np.asarray(q_posture, float).copy()
        self.kin = Kinematics(J=np.zeros((6, nv)))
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
        """Forward kinematics, Jacobian and twist of {s} (one pass)."""
        m, d, k = self.model, self.data, self.kin
        pin.computeJointJacobians(m, d, q)
        pin.updateFramePlacement(m, d, self.fid)
        k.J[:] = pin.getFrameJacobian(m, d, self.fid, pin.LOCAL_WORLD_ALIGNED)
        oMf = d.oMf[self.fid]
        k.p[:] = oMf.translation
        k.R[:] = oMf.rotation
        np.dot(k.J, qd, out=k.xdot)
        return k

    def _refresh_slow(self, q: np.ndarray) -> None:
        """Damping from the Cartesian inertia and the null-space direction (100 Hz)."""
        M = pin.crba(self.model, self.data, q)
        M = np.triu(M) + np.triu(M, 1).T
        J = self.kin.J
        Minv_JT = np.linalg.solve(M, J.T)
        Lam = np.linalg.inv(J @ Minv_JT + 1e-6 * np.eye(6))
        self.D[:] = 2.0 * self.params.zeta * np.sqrt(self.K * np.clip(np.diag(Lam), 1e-3, None))
        _, _, vt = np.linalg.svd(J)
        n = vt[-1]
        if n @ self.null < 0:  # keep a continuous sign
            n = -n
        self.null[:] = n

    def compute(self, q: np.ndarray, qd: np.ndarray, p_des: np.ndarray, R_des: np.ndarray) -> np.ndarray:
        """Joint torques for the setpoint (p_des, R_des) of {s}; returns the internal buffer."""
        prm, k = self.params, self.kinematics(q, qd)
        if self._tick % prm.slow_every == 0:
            self._refresh_slow(q)
        self._tick += 1
        e = self._err
        np.subtract(p_des, k.p, out=e[:3])
        e[3:] = pin.log3(R_des @ k.R.T)
        w = self.wrench
        np.multiply(self.K, e, out=w)
        w -= self.D * k.xdot
        tau = self.tau
        np.dot(k.J.T, w, out=tau)
        tau += pin.computeGeneralizedGravity(self.model, self.data, q)
        # Posture in the null space of J.
        n = self.null
        tau += n * float(n @ (prm.k_null * (self.q_posture - q) - prm.d_null * qd))
        # Joint-limit springs inside the margin.
        lo = self.q_min + prm.limit_margin - q
        hi = q - (self.q_max - prm.limit_margin)
        tau += prm.k_limit * (np.maximum(lo, 0.0) - np.maximum(hi, 0.0))
        np.clip(tau, -self.tau_max, self.tau_max, out=tau)
        return tau
