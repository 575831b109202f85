"""Feature plots: CoP_x, CoP_y, f, ZMP_x, ZMP_y, alpha_z against time, each with its setpoint
dashed; rolling window 5 / 10 / 30 / 60 s; pause (freeze) per browser; the visible window
downloads as CSV (``console.export.window_csv``).

The data come from the feature ring in shared memory (one sample per tactile frame, 100 Hz).
``PlotData`` builds each window once per publish for all browsers, decimated to at most
``MAX_POINTS`` points (every k-th sample, newest kept) so a 60 s window costs the same as a 5 s
one, and draws the six plots into one image (``PlotStrip``, OpenCV), JPEG-encoded once for
every browser, like the heatmap. One image per update costs a browser a decode; six chart
widgets redrawn 20 times a second were the page's main cost (docs/performance.md).
"""
from __future__ import annotations

import threading

import cv2
import numpy as np

from console.jacobian import ALPHA, SHAT_NAMES, UNITS, wrap_angle_error
from panels.common import set_jpeg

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


def plotted_features(s: np.ndarray, s_des: np.ndarray) -> np.ndarray:
    """The samples as plotted: alpha_z on the setpoint's side of +-pi/2 (an edge has no
    direction, docs/method.md §3), so an edge near pi/2 is a line, not a jump of pi."""
    out = s.copy()
    ref = np.where(np.isfinite(s_des[:, ALPHA]), s_des[:, ALPHA], s[:, ALPHA])
    out[:, ALPHA] = ref + wrap_angle_error(s[:, ALPHA] - ref)
    return out


# y-range never narrower than this (units of SHAT_NAMES), so noise is not blown up to full height
MIN_SPAN = {"CoP_x": 1.0, "CoP_y": 1.0, "f": 0.5, "ZMP_x": 1.0, "ZMP_y": 1.0, "alpha_z": 0.04}
PLOT_W, PLOT_H = 360, 76  # pixels per plot
LEFT, RIGHT, TOP, BOTTOM = 52, 10, 18, 14
BLUE, RED, GREY, BLACK = (31, 119, 180), (214, 39, 40), (200, 200, 200), (20, 20, 20)


class PlotStrip:
    """Six plots (value solid, setpoint dashed) drawn into one RGB image."""

    def __init__(self):
        self.img = np.full((PLOT_H * 6, PLOT_W, 3), 255, np.uint8)

    def render(self, out: list[tuple[np.ndarray, np.ndarray, np.ndarray]], window_s: float) -> np.ndarray:
        img = self.img
        img.fill(255)
        for k, (name, (t, y, d)) in enumerate(zip(SHAT_NAMES, out)):
            self._plot(img[k * PLOT_H:(k + 1) * PLOT_H], name, t, y, d, window_s)
        return img

    @staticmethod
    def _plot(img, name, t, y, d, window_s) -> None:
        w, h = PLOT_W - LEFT - RIGHT, PLOT_H - TOP - BOTTOM
        cv2.rectangle(img, (LEFT, TOP), (LEFT + w, TOP + h), GREY, 1)
        label = f"{TITLES[name]} [{UNITS[name]}]"
        if t.size:
            label += f"   {y[-1]:+.3f}"
            if np.isfinite(d[-1]):
                label += f"   (setpoint {d[-1]:+.3f})"
        cv2.putText(img, label, (LEFT, TOP - 5), cv2.FONT_HERSHEY_SIMPLEX, 0.4, BLACK, 1, cv2.LINE_AA)
        cv2.putText(img, f"-{window_s:g} s", (LEFT, TOP + h + 11), cv2.FONT_HERSHEY_SIMPLEX, 0.33, BLACK, 1,
                    cv2.LINE_AA)
        cv2.putText(img, "now", (LEFT + w - 22, TOP + h + 11), cv2.FONT_HERSHEY_SIMPLEX, 0.33, BLACK, 1,
                    cv2.LINE_AA)
        if t.size < 2:
            return
        fin = np.isfinite(d)
        vals = np.concatenate([y, d[fin]])
        lo, hi = float(vals.min()), float(vals.max())
        span = max(hi - lo, MIN_SPAN[name])
        mid = 0.5 * (hi + lo)
        lo, hi = mid - 0.55 * span, mid + 0.55 * span
        for v, yy in ((hi, TOP + 4), (lo, TOP + h - 1)):
            cv2.putText(img, f"{v:+.2f}", (2, yy + 4), cv2.FONT_HERSHEY_SIMPLEX, 0.33, BLACK, 1, cv2.LINE_AA)
        x_px = LEFT + (t - (t[-1] - window_s)) / window_s * w

        def pts(v):
            yp = TOP + (hi - v) / (hi - lo) * h
            return np.stack([x_px, yp], axis=1).round().astype(np.int32)

        if fin.any():  # setpoint dashed: every other run of 6 samples
            sp = pts(np.where(fin, d, mid))
            for a in range(0, len(sp) - 1, 12):
                seg = sp[a:a + 7][fin[a:a + 7]]
                if len(seg) >= 2:
                    cv2.polylines(img, [seg], False, RED, 1, cv2.LINE_AA)
        cv2.polylines(img, [pts(y)], False, BLUE, 2, cv2.LINE_AA)


class PlotData:
    """Windows of the feature ring, built and drawn once per publish cycle for every browser."""

    def __init__(self, ring, rate_hz: float = 100.0):
        self.ring = ring
        self.rate = rate_hz
        self.cache: dict[str, tuple] = {}
        self.jpeg: dict[str, bytes] = {}
        self.strip = PlotStrip()
        self.count = -1
        self.version = 0  # bumped whenever new images are drawn
        self.lock = threading.Lock()

    def refresh(self, wanted: set[str]) -> None:
        """Redraw the windows in ``wanted`` from the newest samples of the feature ring."""
        n = self.ring.count
        if n == self.count and all(w in self.cache for w in wanted):
            return
        self.count = n
        self.cache = {}
        if not wanted:
            return
        longest = max(int(w) for w in wanted)
        t, s, d = self.ring.latest(int(longest * self.rate) + 10)
        s = plotted_features(s, d)
        for w in wanted:
            if t.size:
                i0 = int(np.searchsorted(t, t[-1] - float(w)))
            else:
                i0 = 0
            tt = t[i0:]
            out = []
            for j in range(6):
                a, b, c = _decimate(tt, s[i0:, j], np.where(np.isfinite(d[i0:, j]), d[i0:, j], np.nan), MAX_POINTS)
                out.append((a, np.nan_to_num(b), c))
            self.cache[w] = out
            img = self.strip.render(out, float(w))
            ok, buf = cv2.imencode(".jpg", img[:, :, ::-1], [int(cv2.IMWRITE_JPEG_QUALITY), 50])
            if ok:
                with self.lock:
                    self.jpeg[w] = buf.tobytes()
        self.version += 1


class PlotsPanel:
    """One browser's plots: window selector, freeze, and the shared plot image."""

    def __init__(self, ctx, data: PlotData):
        self.ctx = ctx
        self.data = data
        gui = ctx.gui
        self.window = gui.add_dropdown("Window [s]", WINDOWS, initial_value="10")
        self.freeze = gui.add_checkbox("Pause plots (freeze)", initial_value=False)
        self.handle = gui.add_image(data.strip.img, label="CoP_x, CoP_y, f, DZMP_x, DZMP_y, alpha_z (setpoints dashed)",
                                    format="jpeg", jpeg_quality=85)
        self.download = gui.add_button("Download the visible window (CSV)", icon=None,
                                       hint="t, the six features and their setpoints of the window shown")
        self.download.on_click(lambda e: self._download())
        self._version = -1
        self.updates = 0

    def window_csv(self) -> tuple[str, bytes]:
        """File name and CSV of the samples the plots show (the selected window of the ring)."""
        from console.export import window_csv

        w = float(self.window.value)
        t, s, d = self.data.ring.latest(int(w * self.data.rate) + 10)
        if t.size:
            i0 = int(np.searchsorted(t, t[-1] - w))
            t, s, d = t[i0:], s[i0:], d[i0:]
        t_end = f"{t[-1]:.1f}" if t.size else "0"
        return f"features-{self.window.value}s-until-{t_end}s.csv", window_csv(t, s, d)

    def _download(self) -> None:
        name, data = self.window_csv()
        try:
            self.ctx.client.send_file_download(name, data, save_immediately=True)
        except Exception as e:
            self.ctx.notify("Download failed", str(e))

    def wanted(self) -> str | None:
        return None if self.freeze.value else self.window.value

    def update(self, rec, now: float) -> None:
        w = self.wanted()
        if w is None or self.data.version == self._version:
            return
        with self.data.lock:
            jpeg = self.data.jpeg.get(w)
        if not jpeg:
            return
        self._version = self.data.version
        set_jpeg(self.handle, jpeg, self.data.strip.img)  # the bytes encoded once for all browsers
        self.updates += 1
