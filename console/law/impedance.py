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

Compiled kernels beside their numpy references, no allocation per tick:

- ``impedance_torque`` (eq. 1) beside ``impedance_torque_ref``;
- ``impedance_tick``: one call per tick, g(q) from the chain's own transforms
  (``console/model/chain.py`` ``gravity_torque``, no Pinocchio call) and eq. 1, every array in
  one record (``state_dtype``; a numba call costs some 50-100 ns per array argument);
- ``kinematics_tick``: pose, Jacobian and twist of {s} in one call;
- ``damping_and_projector_kernel`` beside ``damping_and_projector`` (numpy): D, N^T and Lambda at
  the slow rate, with the compiled Jacobi eigen-decomposition (``console/model/symeig.py``)
  instead of two LAPACK calls (``refresh_tick``: it and the limit springs' band in one call).

For a model that is not a chain of revolute-z joints the same eq. 1 runs with Pinocchio's
kinematics and gravity.
"""
from __future__ import annotations

import functools
from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin
from numba import njit

from console.model import chain, so3, symeig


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
    """The controller's view of the arm at one tick (filled in place); ``T``: the chain's joint
    transforms (n x 4 x 4) where the compiled kinematics run."""

    p: np.ndarray = field(default_factory=lambda: np.zeros(3))
    R: np.ndarray = field(default_factory=lambda: np.eye(3))
    J: np.ndarray = field(default_factory=lambda: np.zeros((6, 7)))
    xdot: np.ndarray = field(default_factory=lambda: np.zeros(6))
    T: np.ndarray | None = None


@functools.lru_cache(maxsize=None)
def state_dtype(n: int) -> np.dtype:
    """Everything the compiled tick of a controller of ``n`` joints reads or writes, as the
    fields of one record (a numba call costs some 50-100 ns per array argument; the tick takes
    this one, and a record's fields are views at no cost in compiled code):

    - kinematics: p (3), R (3 x 3), J (6 x n), xdot (6), T (n x 4 x 4, the joint transforms);
    - the chain (``chain.SerialChain``): M (n x 4 x 4), M_s (4 x 4), mass_com (n x 4), gravity (3);
    - the law: K (6), D (6 x 6), Nt (n x n, N^T), joint (4 x n: q_posture, q_lo, q_hi, tau_max),
      tau (n); the tick's work: err, wrench (6), tau0, g (n), Re (3 x 3);
    - the refresh: Lam (6 x 6, Lambda), its work JM, LJM (6 x n), A, V (6 x 6), w, sK (6)."""
    fields = (("p", 3), ("R", (3, 3)), ("J", (6, n)), ("xdot", 6), ("T", (n, 4, 4)),
              ("M", (n, 4, 4)), ("M_s", (4, 4)), ("mass_com", (n, 4)), ("gravity", 3),
              ("K", 6), ("D", (6, 6)), ("Nt", (n, n)), ("joint", (4, n)), ("tau", n),
              ("err", 6), ("wrench", 6), ("tau0", n), ("g", n), ("Re", (3, 3)),
              ("Lam", (6, 6)), ("JM", (6, n)), ("LJM", (6, n)), ("A", (6, 6)), ("V", (6, 6)), ("w", 6), ("sK", 6))
    return np.dtype([(name, np.float64, shape) for name, shape in fields])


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


@njit(cache=True)
def damping_and_projector_kernel(J, Minv, K, zeta, D, Nt, Lam, JM, LJM, A, V, w, sk):
    """``damping_and_projector`` compiled, into D (6 x 6), Nt (n x n), Lam (6 x 6); ``Minv``:
    M^-1, only its upper triangle read (as ``computeMinverse`` fills it); JM, LJM (6 x n), A, V
    (6 x 6), w and sk (6) are work space. Lambda's pseudo-inverse keeps the eigenvalues above
    1e-15 of the largest, numpy's rule."""
    m, n = J.shape
    for i in range(m):  # JM = J M^-1
        for k in range(n):
            t = 0.0
            for j in range(n):
                t += J[i, j] * (Minv[j, k] if j <= k else Minv[k, j])
            JM[i, k] = t
    for i in range(m):  # A = JM J^T
        for k in range(m):
            t = 0.0
            for j in range(n):
                t += JM[i, j] * J[k, j]
            A[i, k] = t
    symeig.jacobi_eigh(A, w, V)
    top = max(w[m - 1], 0.0)
    for j in range(m):  # the pseudo-inverse's 1 / w (0 for the dropped ones)
        w[j] = 1.0 / w[j] if w[j] > 1e-15 * top else 0.0
    for i in range(m):  # Lam = V diag(1 / w) V^T
        for k in range(m):
            t = 0.0
            for j in range(m):
                t += V[i, j] * w[j] * V[k, j]
            Lam[i, k] = t
    for i in range(m):
        sk[i] = np.sqrt(K[i])
    for i in range(m):  # Lam / (s s^T), s = sqrt(K), then its square root
        for k in range(m):
            A[i, k] = Lam[i, k] / (sk[i] * sk[k])
    symeig.jacobi_eigh(A, w, V)
    for j in range(m):
        w[j] = np.sqrt(max(w[j], 0.0))
    for i in range(m):  # D = 2 zeta s_i (V diag(sqrt mu) V^T)_ik s_k
        for k in range(m):
            t = 0.0
            for j in range(m):
                t += V[i, j] * w[j] * V[k, j]
            D[i, k] = 2.0 * zeta * (sk[i] * t * sk[k])
    for i in range(m):  # LJM = Lam J M^-1
        for b in range(n):
            t = 0.0
            for k in range(m):
                t += Lam[i, k] * JM[k, b]
            LJM[i, b] = t
    for a in range(n):  # Nt = I - J^T LJM
        for b in range(n):
            t = 0.0
            for i in range(m):
                t += J[i, a] * LJM[i, b]
            Nt[a, b] = (1.0 if a == b else 0.0) - t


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


@njit(cache=True)
def impedance_tick(p_des, R_des, q, qd, state, k_null, d_null, k_limit, near_limits, use_gravity):
    """One tick of eq. 1 for a revolute-z chain in one call, on a controller's ``state`` (one
    record of ``state_dtype``; tau, wrench and g filled): g(q) from the joint transforms that
    ``kinematics_tick`` left there (``chain.gravity_torque``; 0 without ``use_gravity``), then
    ``impedance_torque``."""
    s = state[0]
    if use_gravity:
        chain.gravity_torque(s.T, s.mass_com, s.gravity, s.g)
    else:
        s.g[:] = 0.0
    joint = s.joint
    impedance_torque(p_des, R_des, s.p, s.R, s.J, s.xdot, s.K, s.D, s.Nt, joint[0], k_null, d_null, q, qd, s.g,
                     near_limits, joint[1], joint[2], k_limit, joint[3], s.err, s.wrench, s.tau0, s.tau, s.Re)


@njit(cache=True)
def kinematics_tick(q, qd, state):
    """``chain.fk_jacobian`` of the state's chain into its p, R, J (and T), then xdot = J qd."""
    s = state[0]
    chain.fk_jacobian(q, s.M, s.M_s, s.T, s.p, s.R, s.J)
    J, xdot = s.J, s.xdot
    for i in range(6):
        t = 0.0
        for j in range(q.shape[0]):
            t += J[i, j] * qd[j]
        xdot[i] = t


@njit(cache=True)
def refresh_tick(Minv, q, q_min, q_max, state, zeta, margin, reach):
    """The slow refresh in one call: ``damping_and_projector_kernel`` into the state's D, N^T
    and Lambda, and the limit springs' band q_lo = q_min + margin, q_hi = q_max - margin.
    Returns True if some joint is within ``reach`` of that band's edge or beyond it."""
    s = state[0]
    damping_and_projector_kernel(s.J, Minv, s.K, zeta, s.D, s.Nt, s.Lam, s.JM, s.LJM, s.A, s.V, s.w, s.sK)
    joint = s.joint
    near = False
    for j in range(q.shape[0]):
        joint[1, j] = q_min[j] + margin
        joint[2, j] = q_max[j] - margin
        if q[j] < joint[1, j] + reach or q[j] > joint[2, j] - reach:
            near = True
    return near


def warm_up() -> None:
    """Load the compiled kernels before a paced loop starts (not as a late tick mid-run)."""
    so3.warm_up()
    chain.warm_up()
    symeig.warm_up()
    z3, z6, z7, I3 = np.zeros(3), np.zeros(6), np.zeros(7), np.eye(3)
    impedance_torque(z3, I3, z3, I3, np.zeros((6, 7)), z6, z6, np.zeros((6, 6)), np.zeros((7, 7)), z7,
                     0.0, 0.0, z7, z7, z7, False, z7, z7, 0.0, np.ones(7), np.zeros(6), np.zeros(6),
                     np.zeros(7), np.zeros(7), np.zeros((3, 3)))
    st = np.zeros(1, state_dtype(7))
    st["K"], st["J"] = 1.0, np.eye(6, 7)  # a valid state: K > 0, J of full rank
    kinematics_tick(z7, z7, st)
    impedance_tick(z3, I3, z7, z7, st, 0.0, 0.0, 0.0, False, True)
    refresh_tick(np.eye(7), z7, z7, z7, st, 0.7, 0.0, 0.05)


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
        except ValueError:
            self._chain = None
        self.params = params or ImpedanceParams()
        self.params.validate()
        nv = model.nv
        self.q_min = np.asarray(q_min, float)
        self.q_max = np.asarray(q_max, float)
        self._state = np.zeros(1, state_dtype(nv))  # everything the compiled tick touches
        f = {name: self._state[name][0] for name in self._state.dtype.names}  # views of its fields
        self.kin = Kinematics(p=f["p"], R=f["R"], J=f["J"], xdot=f["xdot"], T=f["T"])
        self.kin.R[:] = np.eye(3)
        if self._chain is not None:
            for name in ("M", "M_s", "mass_com", "gravity"):
                f[name][:] = getattr(self._chain, name)
        self.K, self.D, self.Nt, self._joint, self.tau = f["K"], f["D"], f["Nt"], f["joint"], f["tau"]
        self.Nt[:] = np.eye(nv)  # N^T, the dynamically consistent null-space projector
        self._err, self.wrench, self._tau0, self._Re = f["err"], f["wrench"], f["tau0"], f["Re"]
        # wrench: the commanded Cartesian wrench (before gravity), for monitoring
        self.Lambda = f["Lam"]
        self.Lambda[:] = np.eye(6)
        self.q_posture = q_posture
        self.tau_max = tau_max
        self._q_lo, self._q_hi = self._joint[1], self._joint[2]  # the limit springs' band
        self._q_lo[:] = self.q_min + self.params.limit_margin
        self._q_hi[:] = self.q_max - self.params.limit_margin
        self._near_limits = True
        self._zero_g = np.zeros(nv)
        self._tick = 0
        self.defer_slow = False  # refresh D and N^T in after_command (one tick later), not in torque
        self._slow_due = False
        self.set_stiffness(self.params.k_trans, self.params.k_rot)

    @property
    def q_posture(self) -> np.ndarray:
        """The posture the null-space spring pulls towards (rad)."""
        return self._joint[0]

    @q_posture.setter
    def q_posture(self, q: np.ndarray) -> None:
        self._joint[0] = np.asarray(q, float)

    @property
    def tau_max(self) -> np.ndarray:
        """The joint torque limits tau is saturated at (Nm)."""
        return self._joint[3]

    @tau_max.setter
    def tau_max(self, t: np.ndarray) -> None:
        self._joint[3] = np.asarray(t, float)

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
            kinematics_tick(q, qd, self._state)
        else:
            k.p[:], k.R[:], k.J[:] = chain.fk_jacobian_ref(self.model, self.data, self.fid, q)
            np.dot(k.J, qd, out=k.xdot)
        return k

    def _refresh_slow(self, q: np.ndarray) -> None:
        """Damping, null-space projector and limit-spring activity (every ``slow_every`` ticks)."""
        Minv = pin.computeMinverse(self.model, self.data, q)  # the upper triangle only: the kernel reads that
        # Joints cannot travel 0.05 rad within one refresh period: evaluate the limit springs
        # at 1 kHz only while some joint is that close to its margin.
        self._near_limits = refresh_tick(Minv, q, self.q_min, self.q_max, self._state, self.params.zeta,
                                         self.params.limit_margin, 0.05)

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
        if self._chain is not None:  # one compiled call, gravity included
            impedance_tick(p_des, R_des, q, qd, self._state, prm.k_null, prm.d_null, prm.k_limit,
                           self._near_limits, prm.gravity)
            return self.tau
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
