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

Compiled and allocation-free per frame (``gaussian_image_kernel``, ``barycentre_kernel``): the
Gaussians are separable, ``exp(-((x - x_i)^2 + (y - y_i)^2) / (2 sigma_i^2)) = e_x,i(x) e_y,i(y)``,
so the image is the sum over the *pressed* taxels (v_i != 0; the others add exactly nothing) of
the outer products ``v_i e_y,i e_x,i^T``: one row and one column of exponentials per pressed
taxel (``console/model/fastexp.py``, vectorised) and one multiply-add per pixel and pressed
taxel. Neighbour lists, squared distances to the pixel rows and columns and every buffer are
computed once per layout (``GaussianImager``). ``image_ref`` and ``barycentre_ref`` are the plain
numpy formulas the tests hold the kernels to; ``tactile-console bench``, ``python -m
bench.gauss_bench`` and ``python -m bench.kernels_bench`` time it.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from console.model import fastexp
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
        # sigma_i - sigma_0,i = sum_j W_ij v_j (step 2) as neighbour lists, j ascending
        W = self.neighbour_weights * np.where(np.isfinite(d), d, 0.0) / 255.0
        rows = [np.flatnonzero(W[i]) for i in range(n)]
        self._nb_start = np.cumsum([0] + [len(j) for j in rows]).astype(np.int64)
        self._nb_idx = np.concatenate([np.zeros(0, np.int64)] + [j.astype(np.int64) for j in rows])
        self._nb_w = np.concatenate([np.zeros(0)] + [W[i, j] for i, j in enumerate(rows)])
        d1 = d.min(axis=1) if n > 1 else np.full(n, lay.pitch_mm)
        self.sigma0 = prm.sigma_floor * d1
        self._dx2 = np.ascontiguousarray(-0.5 * (self.xs[None, :] - pos[:, 0:1]) ** 2)  # (n, nx): -(x - x_i)^2 / 2
        self._dy2 = np.ascontiguousarray(-0.5 * (self.ys[None, :] - pos[:, 1:2]) ** 2)  # (n, ny): -(y - y_i)^2 / 2
        self._pix_scale = (a / REFERENCE_PIXEL_MM) ** 2
        lo_v, hi_v = lay.value_range
        # step 1 as (r - ref) * gain: (r - lo) 255 / (hi - lo), or for an inverted sensor
        # (r - hi) (-255 / (hi - lo)), bit for bit (hi - r) 255 / (hi - lo)
        scale = 255.0 / (hi_v - lo_v)
        self._grey_ref, self._grey_gain = (float(hi_v), -scale) if lay.inverted else (float(lo_v), scale)
        # per-frame buffers
        self.grey = np.zeros(n)
        self.sigma = np.zeros(n)
        self.pressed = np.zeros(n, dtype=np.int64)  # the first n_pressed: taxels with v_i != 0
        self.n_pressed = 0
        self._args = np.zeros(n * (nx + ny))  # the exponents of ex, then of ey, pressed taxels in turn
        self._ex = np.zeros((n, nx))  # row p: e_x of the p-th pressed taxel
        self._ey = np.zeros((n, ny))  # row p: v_i e_y of the p-th pressed taxel
        self._bits = np.zeros(1024, dtype=np.int64)
        self.img = np.zeros((ny, nx))
        self._col = np.zeros(nx)
        self._row = np.zeros(ny)

    # -- the image ---------------------------------------------------------------------------
    def image(self, readings: np.ndarray) -> np.ndarray:
        """Readings (the layout's shape or flat, in its unit) -> the image (ny, nx), grey levels
        0..255, row r at y = ``ys[r]`` (increasing y), column c at x = ``xs[c]``. The returned
        array is this imager's buffer, overwritten by the next call."""
        self.n_pressed = gaussian_image_kernel(*self._image_args(readings))
        return self.img

    def _image_args(self, readings: np.ndarray) -> tuple:
        r = np.asarray(readings, dtype=float)
        if r.size != self.n:
            raise ValueError(f"layout {self.layout.name}: {r.size} readings, expected {self.n}")
        return (r.reshape(-1), self._grey_ref, self._grey_gain, self.sigma0, self._nb_start, self._nb_idx,
                self._nb_w, self._dx2, self._dy2, self.grey, self.sigma, self.pressed, self._args, self._ex,
                self._ey, self._bits, self.img)

    def image_ref(self, readings: np.ndarray) -> np.ndarray:
        """The plain formula (one Gaussian per taxel summed on the pixel grid, neighbours by a
        fresh sort), for tests of the compiled ``image``."""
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
        if img.shape != self.shape:
            raise ValueError(f"image of shape {img.shape}, this grid is {self.shape}")
        out = np.zeros(3) if out is None else out
        barycentre_kernel(img, self.xs, self.ys, self._pix_scale, self._col, self._row, out)
        return out

    def barycentre_ref(self, img: np.ndarray) -> np.ndarray:
        """The numpy formula of ``barycentre`` (step 4), for the tests of the kernel."""
        col, row = img.sum(axis=0), img.sum(axis=1)
        total = float(col.sum())
        if total > 0.0:
            return np.array([float(col @ self.xs) / total, float(row @ self.ys) / total, total * self._pix_scale])
        return np.array([0.0, 0.0, total * self._pix_scale])

    def features(self, readings: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
        """Readings -> (S_x, S_y, S_m) (docs/method.md §7), into ``out`` (3,) if given; the image
        is left in ``img`` (``image`` then ``barycentre``, in one compiled call)."""
        out = np.zeros(3) if out is None else out
        self.n_pressed = gaussian_features_kernel(*self._image_args(readings), self.xs, self.ys, self._pix_scale,
                                                  self._col, self._row, out)
        return out

    def features_of(self, readings: np.ndarray) -> GaussianFeatures:
        sx, sy, sm = self.features(readings)
        return GaussianFeatures(float(sx), float(sy), float(sm))


@njit(cache=True)
def gaussian_image_kernel(r, ref, gain, sigma0, nb_start, nb_idx, nb_w, dx2, dy2, grey, sigma, pressed,
                          args, ex, ey, bits, img):
    """Steps 1-3 compiled, in place, no allocation; returns how many taxels are pressed.

    grey[i] = v_i = (r_i - ref) gain clipped to [0, 255] (step 1); sigma[i] = sigma0[i] + sum
    over the neighbour list of i (``nb_start``, ``nb_idx``, ``nb_w``: W_ij = w_ij d(i, j) / 255)
    of W_ij v_j (step 2); ``pressed`` lists the
    taxels with v_i != 0 and, for the p-th of them, ex[p] = exp(dx2[i] / sigma_i^2),
    ey[p] = v_i exp(dy2[i] / sigma_i^2) (``dx2``, ``dy2``: -(x - x_i)^2 / 2, -(y - y_i)^2 / 2 at
    the pixel columns and rows; ``args``: their exponents, flat, work space); then
    img = min(255, sum_p ey[p] ex[p]^T) (step 3). A taxel with v_i = 0 adds exactly 0 to every
    pixel, so leaving it out changes nothing; a NaN reading counts as pressed and makes the
    image NaN, as the formula does.

    Not 20 arguments, here or in any kernel called per frame or tick: CPython 3.11 files a freed
    20-tuple on a free list it never takes from, so a 20-argument call keeps 200 bytes per call
    (up to 2000 calls) until a full collection."""
    m = image_products(r, ref, gain, sigma0, nb_start, nb_idx, nb_w, dx2, dy2, grey, sigma, pressed,
                       args, ex, ey, bits, img)
    ny, nx = img.shape
    for y in range(ny):
        for x in range(nx):
            if img[y, x] > 255.0:
                img[y, x] = 255.0
    return m


@njit(cache=True)
def image_products(r, ref, gain, sigma0, nb_start, nb_idx, nb_w, dx2, dy2, grey, sigma, pressed,
                   args, ex, ey, bits, img):
    """Steps 1-3 of ``gaussian_image_kernel`` but the clipping at 255."""
    n = r.shape[0]
    for i in range(n):
        v = (r[i] - ref) * gain
        if v < 0.0:  # comparisons: a NaN stays NaN (as np.clip)
            v = 0.0
        elif v > 255.0:
            v = 255.0
        grey[i] = v
    m = 0
    for i in range(n):
        s = sigma0[i]
        for t in range(nb_start[i], nb_start[i + 1]):
            s += nb_w[t] * grey[nb_idx[t]]
        sigma[i] = s
        if grey[i] != 0.0:
            pressed[m] = i
            m += 1
    ny, nx = img.shape
    ax, ay = args[:m * nx], args[m * nx:m * (nx + ny)]
    for p in range(m):
        i = pressed[p]
        inv = 1.0 / (sigma[i] * sigma[i])
        for x in range(nx):
            ax[p * nx + x] = dx2[i, x] * inv
        for y in range(ny):
            ay[p * ny + y] = dy2[i, y] * inv
    fastexp.exp_into(ax, ex.reshape(ex.size)[:m * nx], bits)  # every exponential in two long runs
    fastexp.exp_into(ay, ey.reshape(ey.size)[:m * ny], bits)
    for p in range(m):
        v = grey[pressed[p]]
        for y in range(ny):
            ey[p, y] = v * ey[p, y]
    if m == 0:
        img[:, :] = 0.0
    else:
        np.dot(ey[:m].T, ex[:m], img)  # sum_p ey[p] ex[p]^T: one BLAS product, into img
    return m


@njit(cache=True)
def sum_rows_cols(img, col, row, clip):
    """Column sums of ``img`` into ``col``, row sums into ``row``; with ``clip`` each pixel is
    first clipped at 255 in place (step 3's min, in the same pass)."""
    ny, nx = img.shape
    for x in range(nx):
        col[x] = 0.0
    for y in range(ny):
        if clip:
            for x in range(nx):
                if img[y, x] > 255.0:
                    img[y, x] = 255.0
        s0 = s1 = s2 = s3 = 0.0  # four partial sums: no chain of dependent adds
        x = 0
        while x + 4 <= nx:
            v0, v1, v2, v3 = img[y, x], img[y, x + 1], img[y, x + 2], img[y, x + 3]
            col[x] += v0
            col[x + 1] += v1
            col[x + 2] += v2
            col[x + 3] += v3
            s0 += v0
            s1 += v1
            s2 += v2
            s3 += v3
            x += 4
        while x < nx:
            col[x] += img[y, x]
            s0 += img[y, x]
            x += 1
        row[y] = (s0 + s1) + (s2 + s3)


@njit(cache=True)
def barycentre_of_sums(col, row, xs, ys, pix_scale, out):
    """out = (sum col x / total, sum row y / total, total pix_scale), (0, 0) for an empty image."""
    total = 0.0
    sx = 0.0
    for x in range(col.shape[0]):
        total += col[x]
        sx += col[x] * xs[x]
    sy = 0.0
    for y in range(row.shape[0]):
        sy += row[y] * ys[y]
    if total > 0.0:
        out[0] = sx / total
        out[1] = sy / total
    else:
        out[0] = out[1] = 0.0
    out[2] = total * pix_scale


@njit(cache=True)
def barycentre_kernel(img, xs, ys, pix_scale, col, row, out):
    """Step 4 compiled: column sums into ``col``, row sums into ``row``, and
    out = (sum col x / total, sum row y / total, total pix_scale) ((0, 0) for an empty image)."""
    sum_rows_cols(img, col, row, False)
    barycentre_of_sums(col, row, xs, ys, pix_scale, out)


@njit(cache=True)
def gaussian_features_kernel(r, ref, gain, sigma0, nb_start, nb_idx, nb_w, dx2, dy2, grey, sigma, pressed,
                             args, ex, ey, bits, img, xs, ys, pix_scale, col, row, out):
    """Steps 1-4 in one call: ``gaussian_image_kernel`` with the clipping and the sums of
    ``barycentre_kernel`` in one pass over the image; returns how many taxels are pressed."""
    m = image_products(r, ref, gain, sigma0, nb_start, nb_idx, nb_w, dx2, dy2, grey, sigma, pressed,
                       args, ex, ey, bits, img)
    sum_rows_cols(img, col, row, True)
    barycentre_of_sums(col, row, xs, ys, pix_scale, out)
    return m


def warm_up() -> None:
    """Load the compiled kernels before a paced loop starts."""
    fastexp.warm_up()
    lay = load_layout("tekscan-4x4")
    GaussianImager(lay).features(np.linspace(0.0, 1.0, lay.n_taxels), np.zeros(3))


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
