"""Feature plots: CoP_x, CoP_y, f, ZMP_x, ZMP_y, alpha_z against time, each with its setpoint
dashed; rolling window 5 / 10 / 30 / 60 s; pause (freeze) per browser.

The data come from the feature ring in shared memory (one sample per tactile frame, 100 Hz).
``PlotData`` builds each window once per publish for all browsers, decimated to at most
``MAX_POINTS`` points (every k-th sample, newest kept) so a 60 s window costs the same as a 5 s one.
"""
from __future__ import annotations

import numpy as np

from console.jacobian import SHAT_NAMES, UNITS

WINDOWS = ("5", "10", "30", "60")
MAX_POINTS = 200  # a plot is a few hundred pixels wide
TITLES = {"CoP_x": "CoP_x", "CoP_y": "CoP_y", "f": "f", "ZMP_x": "DZMP_x (ZMP_x)", "ZMP_y": "DZMP_y (ZMP_y)",
          "alpha_z": "alpha_z"}


def _decimate(t: np.ndarray, y: np.ndarray, d: np.ndarray, n: int):
    if t.size <= n:
        return t, y, d
    step = int(np.ceil(t.size / n))
    k = (t.size // step) * step
    start = t.size - k
    sel = np.arange(start, t.size, step)
    return t[sel], y[sel], d[sel]


class PlotData:
    """Windows of the feature ring, built once per publish cycle and shared by every browser."""

    def __init__(self, ring, rate_hz: float = 100.0):
        self.ring = ring
        self.rate = rate_hz
        self.cache: dict[str, tuple] = {}
        self.count = -1

    def refresh(self, wanted: set[str]) -> None:
        n = self.ring.count
        if n == self.count and all(w in self.cache for w in wanted):
            return
        self.count = n
        self.cache = {}
        if not wanted:
            return
        longest = max(int(w) for w in wanted)
        t, s, d = self.ring.latest(int(longest * self.rate) + 10)
        for w in wanted:
            if t.size:
                i0 = int(np.searchsorted(t, t[-1] - float(w)))
            else:
                i0 = 0
            tt = t[i0:]
            out = []
            for j in range(6):
                a, b, c = _decimate(tt, s[i0:, j], d[i0:, j], MAX_POINTS)
                out.append((a, b, c))
            self.cache[w] = out


class PlotsPanel:
    def __init__(self, ctx, data: PlotData):
        self.ctx = ctx
        self.data = data
        gui = ctx.gui
        self.window = gui.add_dropdown("Window [s]", WINDOWS, initial_value="10")
        self.freeze = gui.add_checkbox("Pause plots (freeze)", initial_value=False)
        self.plots = []
        empty = np.zeros(2)
        for i, name in enumerate(SHAT_NAMES):
            unit = UNITS[name]
            series = (
                {"label": "t [s]"},
                {"label": f"{name} [{unit}]", "stroke": "#1f77b4", "width": 2},
                {"label": f"{name}_des", "stroke": "#d62728", "dash": [6, 4], "width": 1.5},
            )
            h = gui.add_uplot((empty, empty, empty), series, title=f"{TITLES[name]} [{unit}]", aspect=2.2,
                              scales={"x": {"time": False}})
            self.plots.append(h)
        self.updates = 0

    def wanted(self) -> str | None:
        return None if self.freeze.value else self.window.value

    def update(self, rec, now: float) -> None:
        w = self.wanted()
        if w is None:
            return
        out = self.data.cache.get(w)
        if not out:
            return
        for h, (t, y, d) in zip(self.plots, out):
            if t.size < 2:
                continue
            dd = np.where(np.isfinite(d), d, np.nan)
            h.data = (t, np.nan_to_num(y), dd)
        self.updates += 1
