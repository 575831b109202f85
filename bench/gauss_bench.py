"""Benchmark: cost of one Gaussian tactile image (docs/method.md §7).

    python -m bench.gauss_bench [--layout wts0614] [--pixel-mm 0.5] [--n 5000]

Times ``GaussianImager.features`` (grey levels, k-nearest-neighbour deviations, the image as
one matrix product, barycentre and magnitude) on frames of a contact moving over the pad, and
prints the mean, p50 and p99 microseconds per image. Target: the WTS-0614 at 0.5 mm pixels in
at most 1 ms (the Gaussian-image paper's whole cycle took under 10 ms per controller).
"""
from __future__ import annotations

import argparse
import time

import numpy as np

from console.model.gaussian_image import GaussianImageParams, GaussianImager
from console.model.layout import load_layout


def frames(layout_name: str, count: int = 64) -> np.ndarray:
    """``count`` frames of a point contact circling the pad (readings in the layout's unit)."""
    lay = load_layout(layout_name)
    P = lay.positions_mm
    lo, hi = lay.value_range
    span = 0.3 * (P.max(axis=0) - P.min(axis=0))
    out = np.zeros((count, *lay.shape))
    for k in range(count):
        a = 2 * np.pi * k / count
        c = span * [np.cos(a), np.sin(a)]
        r = 0.6 * (hi - lo) * np.exp(-((P - c) ** 2).sum(1) / (2 * 2.5**2))
        out[k] = ((hi - r) if lay.inverted else (lo + r)).reshape(lay.shape)
    return out


def measure(layout_name: str = "wts0614", pixel_mm: float = 0.5, n: int = 5000) -> dict[str, float]:
    im = GaussianImager(layout_name, GaussianImageParams(pixel_mm=pixel_mm))
    fs = frames(layout_name)
    out = np.zeros(3)
    for f in fs:  # warm up (compiled kernel, caches)
        im.features(f, out)
    t = np.zeros(n)
    clock = time.perf_counter
    for i in range(n):
        f = fs[i % len(fs)]
        t0 = clock()
        im.features(f, out)
        t[i] = clock() - t0
    t *= 1e6
    return {"layout": layout_name, "pixel_mm": pixel_mm, "image_px": f"{im.shape[0]} x {im.shape[1]}",
            "mean_us": float(t.mean()), "p50_us": float(np.percentile(t, 50)), "p99_us": float(np.percentile(t, 99))}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m bench.gauss_bench", description=__doc__.split("\n")[0])
    ap.add_argument("--layout", default="wts0614")
    ap.add_argument("--pixel-mm", type=float, default=0.5)
    ap.add_argument("--n", type=int, default=5000)
    a = ap.parse_args(argv)
    m = measure(a.layout, a.pixel_mm, a.n)
    print(f"Gaussian image, {m['layout']} at {m['pixel_mm']:g} mm pixels ({m['image_px']} px): "
          f"{m['mean_us']:.0f} us mean, {m['p50_us']:.0f} us p50, {m['p99_us']:.0f} us p99 per image "
          f"(target <= 1000 us)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
