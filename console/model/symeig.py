"""Eigen-decomposition of a small symmetric matrix, compiled, in place (for eq. 1's damping, docs/method.md §5).

The impedance law needs two 6 x 6 symmetric eigen-decompositions at 50 Hz (the Cartesian
inertia's pseudo-inverse and a matrix square root). LAPACK's ``syevd`` through numpy costs
about 13 us each here, most of it call overhead; ``jacobi_eigh`` is the cyclic Jacobi method
(Rutishauser's rotations), which for a 6 x 6 matrix converges to machine precision in a handful
of sweeps, in about a microsecond, with no allocation:

    A = V diag(w) V^T,   V orthogonal,   w ascending

A rotation in the plane (p, q) zeroes A_pq (t = tan of the angle, the smaller root of
t^2 + 2 theta t - 1 = 0, theta = (A_qq - A_pp) / (2 A_pq)); sweeps stop when every
off-diagonal entry is below 1e-18 of the diagonal's scale (round-off of the largest
eigenvalue) or after 50 sweeps. ``jacobi_eigh_ref`` is numpy's ``eigh``; tests/test_kernels.py
compares them.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit


def jacobi_eigh_ref(A: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(w ascending, V) of a symmetric matrix through numpy (LAPACK), the reference."""
    return np.linalg.eigh(A)


@njit(cache=True)
def jacobi_eigh(A, w, V):
    """Eigenvalues of the symmetric ``A`` into ``w`` (ascending) and eigenvectors into the
    columns of ``V``; ``A`` is overwritten (its diagonal ends up holding w unsorted)."""
    n = A.shape[0]
    for i in range(n):
        for j in range(n):
            V[i, j] = 1.0 if i == j else 0.0
    for sweep in range(50):
        off = 0.0
        scale = 0.0
        for p in range(n):
            scale = max(scale, abs(A[p, p]))
            for q in range(p + 1, n):
                off = max(off, abs(A[p, q]))
        if off <= 1e-18 * scale or off == 0.0:
            break
        for p in range(n - 1):
            for q in range(p + 1, n):
                apq = A[p, q]
                if apq == 0.0:
                    continue
                theta = (A[q, q] - A[p, p]) / (2.0 * apq)
                if abs(theta) > 1e150:
                    t = 0.5 / theta
                else:
                    t = 1.0 / (abs(theta) + math.sqrt(theta * theta + 1.0))
                    if theta < 0.0:
                        t = -t
                c = 1.0 / math.sqrt(t * t + 1.0)
                s = t * c
                tau = s / (1.0 + c)
                A[p, p] -= t * apq
                A[q, q] += t * apq
                A[p, q] = A[q, p] = 0.0
                for r in range(n):
                    if r != p and r != q:
                        g, h = A[r, p], A[r, q]
                        A[r, p] = A[p, r] = g - s * (h + g * tau)
                        A[r, q] = A[q, r] = h + s * (g - h * tau)
                for r in range(n):
                    g, h = V[r, p], V[r, q]
                    V[r, p] = g - s * (h + g * tau)
                    V[r, q] = h + s * (g - h * tau)
    for i in range(n):
        w[i] = A[i, i]
    for i in range(1, n):  # sort ascending (insertion sort, columns of V along)
        j = i
        while j > 0 and w[j - 1] > w[j]:
            w[j - 1], w[j] = w[j], w[j - 1]
            for r in range(n):
                V[r, j - 1], V[r, j] = V[r, j], V[r, j - 1]
            j -= 1


def warm_up() -> None:
    """Load the compiled kernel before a paced loop starts."""
    jacobi_eigh(np.eye(2), np.zeros(2), np.zeros((2, 2)))
