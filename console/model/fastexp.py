"""exp over an array, in loops the compiler vectorises (for the Gaussian image, docs/method.md §7).

numba calls the C library's ``exp`` one number at a time (about 5 ns each here); the Gaussian
image needs some 150 of them per pressed taxel and frame. ``exp_into`` is the textbook range
reduction with plain arithmetic only, which LLVM turns into SIMD code (about 1 ns each):

    x = k ln2 + r,   k = round(x / ln2),   |r| <= ln2 / 2
    exp(x) = 2^k exp(r),   exp(r) = sum_{j <= 13} r^j / j!     (remainder below 1e-17 relative)

with ln2 split into a high part whose product with k is exact and a low part (Cody and Waite),
and 2^k written straight into the exponent bits. Results are within one unit in the last place
of ``math.exp`` (tests/test_kernels.py). Domain: x <= 709; below -708 (where exp(x) < 3.3e-308,
a subnormal) the result is 0; NaN stays NaN. ``exp_ref`` is the same through numpy.
"""
from __future__ import annotations

import numpy as np
from numba import njit

LOG2E = 1.4426950408889634
LN2_HI = 6.93147180369123816490e-01  # ln 2 to 32 bits: k LN2_HI is exact for |k| < 2^20
LN2_LO = 1.90821492927058770002e-10  # ln 2 - LN2_HI
ROUND = 6755399441055744.0  # 1.5 2^52: (y + ROUND) - ROUND is y rounded to the nearest integer
LOWEST = -708.0  # below: 0 (exp would be subnormal)
HIGHEST = 709.0
# 1 / j!, j = 13 .. 2, for Horner's scheme
INV_FACT = (1.0 / 6227020800.0, 1.0 / 479001600.0, 1.0 / 39916800.0, 1.0 / 3628800.0, 1.0 / 362880.0,
            1.0 / 40320.0, 1.0 / 5040.0, 1.0 / 720.0, 1.0 / 120.0, 1.0 / 24.0, 1.0 / 6.0, 0.5)


def exp_ref(x: np.ndarray) -> np.ndarray:
    """exp(x) through numpy with the cut-offs of ``exp_into`` (its reference)."""
    y = np.asarray(x, dtype=float)
    return np.where(y < LOWEST, 0.0, np.exp(np.minimum(y, HIGHEST)))


@njit(cache=True, fastmath={"contract"})
def exp_chunk(x, out, bits):
    """out[c] = exp(x[c]) for c < len(out); ``bits`` (int64, as long) is work space. Fused
    multiply-adds allowed (Horner's scheme in one rounding per step); nothing else is reordered."""
    n = out.shape[0]
    c13, c12, c11, c10, c9, c8, c7, c6, c5, c4, c3, c2 = INV_FACT
    for c in range(n):
        y = x[c]
        low = y < LOWEST
        if low:  # comparisons, not min/max: a NaN stays NaN
            y = LOWEST
        elif y > HIGHEST:
            y = HIGHEST
        k = (y * LOG2E + ROUND) - ROUND
        r = (y - k * LN2_HI) - k * LN2_LO
        p = c13
        p = p * r + c12
        p = p * r + c11
        p = p * r + c10
        p = p * r + c9
        p = p * r + c8
        p = p * r + c7
        p = p * r + c6
        p = p * r + c5
        p = p * r + c4
        p = p * r + c3
        p = p * r + c2
        p = p * r + 1.0
        p = p * r + 1.0
        out[c] = 0.0 if low else p
        bits[c] = (np.int64(k) + 1023) << 52  # the bits of 2^k
    two_k = bits.view(np.float64)
    for c in range(n):
        out[c] = out[c] * two_k[c]


@njit(cache=True)
def exp_into(x, out, bits):
    """out[c] = exp(x[c]) for c < len(out) (``x`` at least as long, not overlapping ``out``:
    overlap is correct but not vectorised), in chunks of len(bits); ``bits`` (int64) is work
    space. No allocation."""
    n, nb = out.shape[0], bits.shape[0]
    for s in range(0, n, nb):
        e = min(s + nb, n)
        exp_chunk(x[s:e], out[s:e], bits[:e - s])


def warm_up() -> None:
    """Load the compiled kernels before a paced loop starts."""
    exp_into(np.zeros(1), np.zeros(1), np.zeros(1, dtype=np.int64))
