"""The WTS-0614's cell grid as the simulated sensor samples it (``backends/sim_sensor.py``, steps
2 and 4): the cover's sample points (``SUB`` x ``SUB`` per cell), the Gaussian point-spread
transfer from samples to cells along one axis (``psf_transfer``) and its band of nonzero rows
(``band``, for the compiled kernel), and the cells' centres as flat arrays in {s}.
"""
from __future__ import annotations

import math

import numpy as np

from console.model.robot import CELL_PITCH_M, CELL_X_M, CELL_Y_M, N_COLS, N_ROWS

N_CELLS = N_ROWS * N_COLS
SUB = 2  # samples per cell along each axis


def sample_grid(sub: int = SUB) -> tuple[np.ndarray, np.ndarray]:
    """Sample points of the cover in {s} (z = 0), ``sub`` x ``sub`` per cell, row-major
    (index ky * sub * N_COLS + kx), and the flat cell index of each."""
    h = CELL_PITCH_M / sub
    kx, ky = np.arange(sub * N_COLS), np.arange(sub * N_ROWS)
    X, Y = np.meshgrid((kx + 0.5) * h - N_COLS * CELL_PITCH_M / 2, (ky + 0.5) * h - N_ROWS * CELL_PITCH_M / 2)
    KX, KY = np.meshgrid(kx, ky)
    cell = (KY // sub) * N_COLS + KX // sub
    pts = np.stack([X.ravel(), Y.ravel(), np.zeros(X.size)], axis=1)
    return np.ascontiguousarray(pts), cell.ravel().astype(np.int64)


def psf_transfer(n_cells: int, sigma_m: float, sub: int = SUB) -> np.ndarray:
    """(n_cells, sub * n_cells) share of each sample's load that a Gaussian point-spread of
    standard deviation ``sigma_m`` puts on each cell along one axis: the Gaussian integrated
    over the cell, shares under 1e-6 dropped, renormalised over the cells of the array (what
    would fall beyond the active area is folded back, so every column sums to 1).
    sigma 0: plain binning."""
    h = CELL_PITCH_M / sub
    centres = (np.arange(sub * n_cells) + 0.5) * h
    if sigma_m <= 0.0:
        T = np.zeros((n_cells, sub * n_cells))
        T[np.arange(sub * n_cells) // sub, np.arange(sub * n_cells)] = 1.0
        return T
    edges = np.arange(n_cells + 1) * CELL_PITCH_M
    erf = np.vectorize(math.erf)
    cdf = 0.5 * (1.0 + erf((edges[:, None] - centres[None, :]) / (sigma_m * math.sqrt(2.0))))
    T = np.diff(cdf, axis=0)
    T[T < 1e-6 * T.sum(axis=0, keepdims=True)] = 0.0
    return np.ascontiguousarray(T / T.sum(axis=0, keepdims=True))


def band(T: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per column of a transfer matrix, the first and one past the last nonzero row."""
    nz = T != 0.0
    lo = nz.argmax(axis=0)
    hi = T.shape[0] - nz[::-1].argmax(axis=0)
    return lo.astype(np.int64), hi.astype(np.int64)


# the cells' centres in {s} (m), flat in row-major order (index i * N_COLS + j)
CELL_X_FLAT_M = np.ascontiguousarray(np.broadcast_to(CELL_X_M[None, :], (N_ROWS, N_COLS)).reshape(-1))
CELL_Y_FLAT_M = np.ascontiguousarray(np.broadcast_to(CELL_Y_M[:, None], (N_ROWS, N_COLS)).reshape(-1))
