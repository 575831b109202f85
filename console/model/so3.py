"""Rotations for the per-tick kernels: log and exp of SO(3), 3 x 3 products (docs/method.md §5).

Each compiled function (numba, no allocation) sits next to its numpy reference; the tests
check both against each other and against Pinocchio's ``log3``/``exp3``.

    exp3(w)  = I + sin(th)/th [w]x + (1 - cos(th))/th^2 [w]x^2,   th = |w|   (Rodrigues)
    log3(R)  = th / (2 sin th) (R32 - R23, R13 - R31, R21 - R12),  cos th = (tr R - 1)/2
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit


def log3_ref(R: np.ndarray) -> np.ndarray:
    """Rotation vector of R (numpy reference of ``log3``; not for th close to pi)."""
    th = math.acos(min(max(0.5 * (np.trace(R) - 1.0), -1.0), 1.0))
    v = np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])
    return 0.5 * v if th < 1e-6 else th / (2.0 * math.sin(th)) * v


@njit(cache=True)
def log3(R: np.ndarray, out: np.ndarray) -> None:
    """Rotation vector of a rotation matrix (the inverse of Rodrigues' formula), into ``out``."""
    tr = R[0, 0] + R[1, 1] + R[2, 2]
    c = min(max(0.5 * (tr - 1.0), -1.0), 1.0)
    th = math.acos(c)
    vx, vy, vz = R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]
    if th < 1e-6:  # near identity: first order
        out[0], out[1], out[2] = 0.5 * vx, 0.5 * vy, 0.5 * vz
    elif th > math.pi - 1e-4:  # near pi: R ~ -I + 2 a a^T, axis from the largest diagonal
        i = 0
        if R[1, 1] > R[i, i]:
            i = 1
        if R[2, 2] > R[i, i]:
            i = 2
        a0 = math.sqrt(max(0.5 * (R[i, i] + 1.0), 0.0))
        ax = [0.0, 0.0, 0.0]
        ax[i] = a0
        for j in range(3):
            if j != i:
                ax[j] = 0.25 * (R[i, j] + R[j, i]) / a0
        if ax[0] * vx + ax[1] * vy + ax[2] * vz < 0.0:  # the skew part gives the direction
            ax[0], ax[1], ax[2] = -ax[0], -ax[1], -ax[2]
        na = math.sqrt(ax[0] * ax[0] + ax[1] * ax[1] + ax[2] * ax[2])
        out[0], out[1], out[2] = th * ax[0] / na, th * ax[1] / na, th * ax[2] / na
    else:
        k = th / (2.0 * math.sin(th))
        out[0], out[1], out[2] = k * vx, k * vy, k * vz


def exp3_ref(w: np.ndarray) -> np.ndarray:
    """Rotation matrix of a rotation vector (numpy reference of ``exp3``)."""
    th = float(np.linalg.norm(w))
    W = np.array([[0.0, -w[2], w[1]], [w[2], 0.0, -w[0]], [-w[1], w[0], 0.0]])
    if th < 1e-9:
        return np.eye(3) + W + 0.5 * W @ W
    return np.eye(3) + math.sin(th) / th * W + (1.0 - math.cos(th)) / th**2 * W @ W


@njit(cache=True)
def exp3(w, out):
    """Rotation matrix of a rotation vector (Rodrigues' formula), into ``out``."""
    th = math.sqrt(w[0] * w[0] + w[1] * w[1] + w[2] * w[2])
    if th < 1e-9:
        a, b = 1.0, 0.5
    else:
        a, b = math.sin(th) / th, (1.0 - math.cos(th)) / (th * th)
    x, y, z = w[0], w[1], w[2]
    out[0, 0] = 1.0 - b * (y * y + z * z)
    out[1, 1] = 1.0 - b * (x * x + z * z)
    out[2, 2] = 1.0 - b * (x * x + y * y)
    out[0, 1] = -a * z + b * x * y
    out[1, 0] = a * z + b * x * y
    out[0, 2] = a * y + b * x * z
    out[2, 0] = -a * y + b * x * z
    out[1, 2] = -a * x + b * y * z
    out[2, 1] = a * x + b * y * z


@njit(cache=True)
def mm(A, B, out):
    """out = A B (3 x 3)."""
    for i in range(3):
        for j in range(3):
            out[i, j] = A[i, 0] * B[0, j] + A[i, 1] * B[1, j] + A[i, 2] * B[2, j]


@njit(cache=True)
def mmt(A, B, out):
    """out = A B^T (3 x 3)."""
    for i in range(3):
        for j in range(3):
            out[i, j] = A[i, 0] * B[j, 0] + A[i, 1] * B[j, 1] + A[i, 2] * B[j, 2]


@njit(cache=True)
def mtm(A, B, out):
    """out = A^T B (3 x 3)."""
    for i in range(3):
        for j in range(3):
            out[i, j] = A[0, i] * B[0, j] + A[1, i] * B[1, j] + A[2, i] * B[2, j]


def warm_up() -> None:
    """Load the compiled functions before a paced loop starts."""
    I3, w, M = np.eye(3), np.zeros(3), np.empty((3, 3))
    log3(I3, w)
    exp3(w, M)
    mm(I3, I3, M)
    mmt(I3, I3, M)
    mtm(I3, I3, M)
