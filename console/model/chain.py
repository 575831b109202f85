"""Forward kinematics and Jacobian of a serial chain of revolute-z joints, compiled (docs/method.md §5).

The controller's arm model (Pinocchio, from the URDF) is a chain of 7 joints that each rotate
about their own z axis. Per tick the loop needs the pose of the sensor frame {s} and its
Jacobian in the base's orientation (Pinocchio's ``LOCAL_WORLD_ALIGNED``):

    T_i = T_{i-1} M_i Rz(q_i),   T_s = T_7 M_s            (M_i: joint i's placement in link i-1)
    J_i = [ z_i x (p_s - o_i) ; z_i ]                      (o_i, z_i: origin and z axis of T_i)

and eq. 1's gravity torque from the same T_i (link k: mass m_k, centre of mass c_k = T_k l_k,
l_k its lever in the joint frame; g the gravity vector of the model):

    g_i(q) = -z_i . sum_{k >= i} m_k (c_k - o_i) x g       (the static part of Pinocchio's RNEA)

``SerialChain.from_model`` reads M_i, M_s, the links' masses and levers from a Pinocchio model
and refuses any other joint type; ``fk_jacobian`` and ``gravity_torque`` are the compiled
kernels (no allocation), ``fk_jacobian_ref`` and ``gravity_torque_ref`` their references through
Pinocchio itself. One call replaces three Pinocchio calls and their copies:
about a fifth of the time in a tight loop, more on a loaded core (docs/performance.md).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin
from numba import njit


@dataclass
class SerialChain:
    """The placements of a revolute-z chain: ``M`` (n, 4, 4) joints, ``M_s`` (4, 4) the frame;
    ``mass_com`` (n, 4) each link's mass and centre of mass (joint frame), ``gravity`` (3,)."""

    M: np.ndarray
    M_s: np.ndarray
    mass_com: np.ndarray
    gravity: np.ndarray

    @classmethod
    def from_model(cls, model: pin.Model, frame_id: int) -> "SerialChain":
        n = model.njoints - 1
        for i in range(1, n + 1):
            kind = model.joints[i].shortname()
            if kind != "JointModelRZ" or model.parents[i] != i - 1:
                raise ValueError(f"joint {model.names[i]!r} is {kind} under joint {model.parents[i]}: "
                                 "the compiled kinematics needs a serial chain of revolute-z joints")
        f = model.frames[frame_id]
        if f.parentJoint != n:
            raise ValueError(f"frame {f.name!r} hangs on joint {f.parentJoint}, not on the last joint {n}")
        M = np.array([model.jointPlacements[i].homogeneous for i in range(1, n + 1)])
        mc = np.array([[model.inertias[i].mass, *model.inertias[i].lever] for i in range(1, n + 1)])
        return cls(M=np.ascontiguousarray(M), M_s=np.ascontiguousarray(f.placement.homogeneous),
                   mass_com=np.ascontiguousarray(mc), gravity=np.array(model.gravity.linear, dtype=float))


@njit(cache=True)
def fk_jacobian(q, M, M_s, T, p, R, J):
    """T_s of the chain at q into p (3), R (3 x 3), and its Jacobian into J (6 x n); ``T`` is a
    (n, 4, 4) work buffer left holding every T_i."""
    n = q.shape[0]
    for i in range(n):
        c, s = np.cos(q[i]), np.sin(q[i])
        Mi, Ti = M[i], T[i]
        if i == 0:
            Ti[:, :] = Mi
        else:
            A = T[i - 1]
            for r in range(3):  # T_i = T_{i-1} M_i (rigid transforms: the last row stays 0 0 0 1)
                for k in range(4):
                    v = A[r, 0] * Mi[0, k] + A[r, 1] * Mi[1, k] + A[r, 2] * Mi[2, k]
                    Ti[r, k] = v + A[r, 3] if k == 3 else v
            Ti[3, 0], Ti[3, 1], Ti[3, 2], Ti[3, 3] = 0.0, 0.0, 0.0, 1.0
        for r in range(3):  # ... Rz(q_i): only the first two columns change
            x, y = Ti[r, 0], Ti[r, 1]
            Ti[r, 0] = c * x + s * y
            Ti[r, 1] = -s * x + c * y
    A = T[n - 1]
    for r in range(3):  # T_s = T_n M_s
        for k in range(3):
            R[r, k] = A[r, 0] * M_s[0, k] + A[r, 1] * M_s[1, k] + A[r, 2] * M_s[2, k]
        p[r] = A[r, 0] * M_s[0, 3] + A[r, 1] * M_s[1, 3] + A[r, 2] * M_s[2, 3] + A[r, 3]
    for i in range(n):
        zx, zy, zz = T[i, 0, 2], T[i, 1, 2], T[i, 2, 2]
        dx, dy, dz = p[0] - T[i, 0, 3], p[1] - T[i, 1, 3], p[2] - T[i, 2, 3]
        J[0, i] = zy * dz - zz * dy
        J[1, i] = zz * dx - zx * dz
        J[2, i] = zx * dy - zy * dx
        J[3, i], J[4, i], J[5, i] = zx, zy, zz


@njit(cache=True)
def gravity_torque(T, mass_com, gravity, out):
    """g(q) of the chain into ``out`` (n), from the T_i that ``fk_jacobian`` left in ``T``:
    out_i = -z_i . ((S_i - m_i o_i) x g), with m_i, S_i the mass and first moment
    sum_{k >= i} m_k c_k of links i..n, accumulated from the tip."""
    n = mass_com.shape[0]
    gx, gy, gz = gravity[0], gravity[1], gravity[2]
    m, sx, sy, sz = 0.0, 0.0, 0.0, 0.0
    for i in range(n - 1, -1, -1):
        Ti = T[i]
        mk, lx, ly, lz = mass_com[i, 0], mass_com[i, 1], mass_com[i, 2], mass_com[i, 3]
        ox, oy, oz = Ti[0, 3], Ti[1, 3], Ti[2, 3]
        m += mk
        sx += mk * (Ti[0, 0] * lx + Ti[0, 1] * ly + Ti[0, 2] * lz + ox)
        sy += mk * (Ti[1, 0] * lx + Ti[1, 1] * ly + Ti[1, 2] * lz + oy)
        sz += mk * (Ti[2, 0] * lx + Ti[2, 1] * ly + Ti[2, 2] * lz + oz)
        rx, ry, rz = sx - m * ox, sy - m * oy, sz - m * oz
        out[i] = -(Ti[0, 2] * (ry * gz - rz * gy) + Ti[1, 2] * (rz * gx - rx * gz) + Ti[2, 2] * (rx * gy - ry * gx))


def gravity_torque_ref(model: pin.Model, data: pin.Data, q: np.ndarray) -> np.ndarray:
    """g(q) through Pinocchio (``computeGeneralizedGravity``): the reference of ``gravity_torque``."""
    return pin.computeGeneralizedGravity(model, data, q).copy()


def fk_jacobian_ref(model: pin.Model, data: pin.Data, frame_id: int, q: np.ndarray
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(p, R, J) of the frame through Pinocchio: the reference of ``fk_jacobian``."""
    pin.computeJointJacobians(model, data, q)
    H = pin.updateFramePlacement(model, data, frame_id).homogeneous
    J = pin.getFrameJacobian(model, data, frame_id, pin.LOCAL_WORLD_ALIGNED)
    return H[:3, 3].copy(), H[:3, :3].copy(), J.copy()


def warm_up() -> None:
    """Load the compiled kernel before a paced loop starts."""
    n = 7
    T = np.zeros((n, 4, 4))
    fk_jacobian(np.zeros(n), np.tile(np.eye(4), (n, 1, 1)), np.eye(4), T, np.zeros(3), np.zeros((3, 3)),
                np.zeros((6, n)))
    gravity_torque(T, np.zeros((n, 4)), np.zeros(3), np.zeros(n))
