"""Sensor-independent Gaussian tactile images and their barycentre features (docs/method.md §7).

Any layout's readings (``console/model/layout.py``: taxel positions in mm, value range, inversion)
become one grey-level image on a common pixel grid (``GaussianImageParams.pixel_mm``, default
2.5 mm, the Gaussian-image paper's):

1. grey value of taxel i: ``v_i = 255 (r_i - lo) / (hi - lo)`` (``255 (hi - r_i) / (hi - lo)``
   for an inverted sensor such as the BioTac), clipped to [0, 255];
2. its deviation from its k nearest neighbours n (k = 5):
   ``sigma_i = sigma_0,i + (1/k) sum_n (v_n / 255) d(i, n)``, mm, with
   ``sigma_0,i = sigma_floor * d_1,i`` (``d_1,i`` the distance to its nearest neighbour); the
   paper's ``v_n d(i, n) / max_distance`` read as a fraction of the image's extent with v in
   [0, 1] (docs/method.md §7 and §10 say why, and why the floor);
3. the image ``I(x, y) = min(255, sum_i v_i exp(-((x - x_i)^2 + (y - y_i)^2) / (2 sigma_i^2)))``
   at the pixel centres (the grid covers the taxels plus ``margin_mm``);
4. features: ``S_m = (pixel_mm / 2.5 mm)^2 sum I`` (grey levels, the paper's sum of pixels at
   its 2.5 mm pixel whatever the pixel size), barycentre ``S_x = sum I x / sum I``,
   ``S_y = sum I y / sum I`` (mm in {s}).

Vectorised and allocation-free per frame: the Gaussians are separable, so the image is one
matrix product ``E_y^T diag(v) E_x`` of per-taxel row and column factors; neighbours, squared
distances to the pixel rows and columns and every buffer are computed once per layout
(``GaussianImager``). ``tactile-console bench`` / ``python -m bench.gauss_bench`` time it.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from console.model.layout import SensorLayout, load_layout

REFERENCE_PIXEL_MM = 2.5  # S_m is expressed at the paper's pixel size


@dataclass(frozen=True)
class GaussianImageParams:
    """Pixel size (mm), neighbours k, deviation floor (fraction of the nearest-neighbour
    distance), image margin beyond the taxels (mm; None = one pitch) and the magnitude scale
    mu (mm per grey level of S_m, used by the barycentre servo, docs/method.md §7)."""

    pixel_mm: float = 2.5
    k: int = 5
    sigma_floor: float = 0.5
    margin_mm: float | None = None
    mu_mm_per_grey: float = 0.05

    def validate(self) -> None:
        if not (isinstance(self.pixel_mm, (int, float)) and math.isfinite(self.pixel_mm) and 0.05 <= self.pixel_mm <= 20):
            raise ValueError(f"pixel_mm must be within [0.05, 20] mm, got {self.pixel_mm!r}")
        if isinstance(self.k, bool) or not isinstance(self.k, int) or self.k < 1:
            raise ValueError(f"k must be a positive whole number, got {self.k!r}")
        if not (math.isfinite(self.sigma_floor) and 0 < self.sigma_floor <= 5):
            raise ValueError(f"sigma_floor must be within (0, 5], got {self.sigma_floor!r}")
        if self.margin_mm is not None and not (math.isfinite(self.margin_mm) and self.margin_mm >= 0):
            raise ValueError(f"margin_mm must be a non-negative number, got {self.margin_mm!r}")
        if not (math.isfinite(self.mu_mm_per_grey) and self.mu_mm_per_grey > 0):
            raise ValueError(f"mu must be a positive number, got {self.mu_mm_per_grey!r}")


@dataclass
class GaussianFeatures:
    """Barycentre (mm, {s}) and magnitude (grey levels at 2.5 mm pixels) of one image."""

    s_x: float
    s_y: float
    s_m: float


class GaussianImager:
    """One layout's Gaussian image, everything but the readings precomputed (docs/method.md §7)."""

    def __init__(self, layout: SensorLayout | str, params: GaussianImageParams | None = None):
        self.layout = load_layout(layout) if isinstance(layout, str) else layout
        self.params = params or GaussianImageParams()
        self.params.validate()
        prm, lay = self.params, self.layout
        pos = lay.positions_mm
        n = pos.shape[0]
        self.n = n
        a = float(prm.pixel_mm)
        margin = lay.pitch_mm if prm.margin_mm is None else float(prm.margin_mm)
        lo, hi = pos.min(axis=0) - margin, pos.max(axis=0) + margin
        centre = 0.5 * (lo + hi)
        nx = max(1, int(math.ceil((hi[0] - lo[0]) / a - 1e-9)))
        ny = max(1, int(math.ceil((hi[1] - lo[1]) / a - 1e-9)))
        self.xs = centre[0] + (np.arange(nx) - (nx - 1) / 2.0) * a  # pixel centres along {s}x (columns)
        self.ys = centre[1] + (np.arange(ny) - (ny - 1) / 2.0) * a  # along {s}y (rows, y up = row index up)
        self.shape = (ny, nx)
        self.extent_mm = (float(self.xs[0] - a / 2), float(self.xs[-1] + a / 2),
                          float(self.ys[0] - a / 2), float(self.ys[-1] + a / 2))
        # neighbours: the k nearest other taxels (fewer if the layout has fewer); taxels tied
        # with the k-th (a grid's equidistant diagonals) share its weight, so that no arbitrary
        # tie-break makes the deviation lopsided
        d = np.linalg.norm(pos[:, None, :] - pos[None, :, :], axis=-1)
        np.fill_diagonal(d, np.inf)
        k = min(prm.k, max(n - 1, 0))
        self.k = k
        self.neighbour_weights = knn_weights(d, k)  # (n, n), rows sum to 1 (0 for a lone taxel)
        self._W = self.neighbour_weights * np.where(np.isfinite(d), d, 0.0) / 255.0  # sigma_i - sigma_0,i = W v
        d1 = d.min(axis=1) if n > 1 else np.full(n, lay.pitch_mm)
        self.sigma0 = prm.sigma_floor * d1
        self._dx2 = -0.5 * (self.xs[None, :] - pos[:, 0:1]) ** 2  # (n, nx): -(x - x_i)^2 / 2
        self._dy2 = np.ascontiguousarray(-0.5 * (self.ys[:, None] - pos[None, :, 1]) ** 2)  # (ny, n)
        self._pix_scale = (a / REFERENCE_PIXEL_MM) ** 2
        # per-frame buffers
        self.grey = np.zeros(n)
        self.sigma = np.zeros(n)
        self._ex = np.zeros((n, nx))
        self._ey = np.zeros((ny, n))
        self.img = np.zeros((ny, nx))
        self._col = np.zeros(nx)
        self._row = np.zeros(ny)

    # -- the image ---------------------------------------------------------------------------
    def image(self, readings: np.ndarray) -> np.ndarray:
        """Readings (the layout's shape or flat, in its unit) -> the image (ny, nx), grey levels
        0..255, row r at y = ``ys[r]`` (increasing y), column c at x = ``xs[c]``. The returned
        array is this imager's buffer, overwritten by the next call."""
        r = np.asarray(readings)
        if r.size != self.n:
            raise ValueError(f"layout {self.layout.name}: {r.size} readings, expected {self.n}")
        v = self.layout.grey(r, self.grey)
        gauss_factors(v, self._W, self.sigma0, self._dx2, self._dy2, self.sigma, self._ex, self._ey)
        np.matmul(self._ey, self._ex, out=self.img)  # sum_i v_i e_y,i(y) e_x,i(x)
        np.minimum(self.img, 255.0, out=self.img)
        return self.img

    def image_ref(self, readings: np.ndarray) -> np.ndarray:
        """The plain formula (one Gaussian per taxel summed on the pixel grid, neighbours by a
        fresh sort), for tests of the vectorised ``image``."""
        lay, prm = self.layout, self.params
        pos = lay.positions_mm
        lo, hi = lay.value_range
        r = np.asarray(readings, dtype=float).reshape(-1)
        v = np.clip(255.0 * ((hi - r) if lay.inverted else (r - lo)) / (hi - lo), 0.0, 255.0)
        X, Y = np.meshgrid(self.xs, self.ys)
        img = np.zeros(self.shape)
        for i in range(self.n):
            d = np.hypot(*(pos - pos[i]).T)
            d[i] = np.inf
            s = prm.sigma_floor * (d.min() if self.n > 1 else lay.pitch_mm)
            if self.k:  # the k nearest; those tied with the k-th share its weight
                dk = np.sort(d)[self.k - 1]
                near, tied = d < dk - 1e-6, np.abs(d - dk) <= 1e-6
                w = near + tied * (self.k - near.sum()) / tied.sum()
                s += float(np.sum(w * v / 255.0 * np.where(np.isfinite(d), d, 0.0))) / self.k
            img += v[i] * np.exp(-((X - pos[i, 0]) ** 2 + (Y - pos[i, 1]) ** 2) / (2.0 * s * s))
        return np.minimum(img, 255.0)

    # -- features ----------------------------------------------------------------------------
    def barycentre(self, img: np.ndarray | None = None, out: np.ndarray | None = None) -> np.ndarray:
        """(S_x, S_y, S_m) of an image of this grid (default the last one) into ``out`` (3,):
        S_x, S_y in mm ({s}; (0, 0) for an empty image), S_m grey levels at 2.5 mm pixels."""
        img = self.img if img is None else img
        out = np.zeros(3) if out is None else out
        img.sum(axis=0, out=self._col)
        img.sum(axis=1, out=self._row)
        total = float(self._col.sum())
        if total > 0.0:
            out[0] = float(self._col @ self.xs) / total
            out[1] = float(self._row @ self.ys) / total
        else:
            out[0] = out[1] = 0.0
        out[2] = total * self._pix_scale
        return out

    def features(self, readings: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
        """Readings -> (S_x, S_y, S_m) (docs/method.md §7), into ``out`` (3,) if given."""
        self.image(readings)
        return self.barycentre(self.img, out)

    def features_of(self, readings: np.ndarray) -> GaussianFeatures:
        sx, sy, sm = self.features(readings)
        return GaussianFeatures(float(sx), float(sy), float(sm))


@njit(cache=True)
def gauss_factors(v, W, sigma0, dx2, dy2, sigma, ex, ey):
    """Compiled: sigma = sigma0 + W v (step 2), ex[i, c] = exp(dx2[i, c] / sigma_i^2) and
    ey[r, i] = v_i exp(dy2[r, i] / sigma_i^2) (step 3's separable factors; dx2, dy2 hold
    -(x - x_i)^2 / 2 and -(y - y_i)^2 / 2). In place, no allocation; ``image_ref`` is the
    plain formula."""
    n = v.shape[0]
    for i in range(n):
        s = sigma0[i]
        for j in range(n):
            s += W[i, j] * v[j]
        sigma[i] = s
        inv = 1.0 / (s * s)
        for c in range(dx2.shape[1]):
            ex[i, c] = math.exp(dx2[i, c] * inv)
        for r in range(dy2.shape[0]):
            ey[r, i] = v[i] * math.exp(dy2[r, i] * inv)


def warm_up() -> None:
    """Load the compiled kernel before a paced loop starts."""
    z = np.zeros(1)
    gauss_factors(z, np.zeros((1, 1)), np.ones(1), np.zeros((1, 1)), np.zeros((1, 1)), np.zeros(1),
                  np.zeros((1, 1)), np.zeros((1, 1)))


def knn_weights(d: np.ndarray, k: int, tol: float = 1e-6) -> np.ndarray:
    """(n, n) neighbour weights: row i holds 1 / k for each of the k nearest taxels of i
    (``d`` the distance matrix with inf on the diagonal); the taxels tied with the k-th
    nearest share the weight left for them."""
    n = d.shape[0]
    W = np.zeros((n, n))
    if k < 1:
        return W
    for i in range(n):
        dk = np.sort(d[i])[k - 1]
        near = d[i] < dk - tol
        tied = np.abs(d[i] - dk) <= tol
        W[i, near] = 1.0
        W[i, tied] = (k - near.sum()) / tied.sum()
    return W / k


_BY_KEY: dict[tuple, GaussianImager] = {}


def imager(layout: SensorLayout | str, params: GaussianImageParams | None = None) -> GaussianImager:
    """A cached imager per (layout, params)."""
    lay = load_layout(layout) if isinstance(layout, str) else layout
    key = (lay, params or GaussianImageParams())
    im = _BY_KEY.get(key)
    if im is None:
        im = _BY_KEY[key] = GaussianImager(lay, key[1])
    return im


def gaussian_image(readings: np.ndarray, layout: SensorLayout | str, pixel_mm: float = 2.5, k: int = 5) -> np.ndarray:
    """The Gaussian image of ``readings`` on ``layout`` (a copy), docs/method.md §7."""
    return imager(layout, GaussianImageParams(pixel_mm=pixel_mm, k=k)).image(readings).copy()
