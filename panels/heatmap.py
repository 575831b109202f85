"""Tactile heatmap: the live 6 x 14 image in newtons with CoP, CoC, edge line and contact outline.

The image is rendered once per tactile frame with numpy + OpenCV (``HeatmapRenderer``),
JPEG-encoded once, and the same bytes go to every browser's ``gui.add_image`` element
(viser would otherwise encode it again per browser). Layout: {s}x to the right (14 cells),
{s}y up (6 cells), as if looking at the pad's sensing face from the object.

Markers: CoP = white cross, CoC = cyan ring, edge orientation = cyan line through the CoC at
alpha_z (drawn for an edge contact formation), binarized contact outline = white contour
(cells above the feature extractor's threshold). Colour scale: 0 to the cell saturation
(the cell saturation, 2.9 N), in newtons, on the right.
"""
from __future__ import annotations

import math
import threading

import cv2
import numpy as np

from console.robot import CELL_PITCH_M, CELL_SATURATION_N, N_COLS, N_ROWS
from console.features import FeatureParams
from panels.common import set_jpeg

CELL_PX = 24
PAD_PX = 12  # pixels per cell of the image drawn on the pad in 3D (panels/view3d.py)
SCALE_MAX_N = CELL_SATURATION_N
GAMMA = 0.5  # colour = (f / saturation) ** GAMMA: light loads (0.1-0.5 N per cell) stay visible
BAR_W = 64
PITCH_MM = CELL_PITCH_M * 1e3


def _lut() -> np.ndarray:
    ramp = np.arange(256, dtype=np.uint8).reshape(-1, 1)
    bgr = cv2.applyColorMap(ramp, cv2.COLORMAP_INFERNO).reshape(256, 3)
    return bgr[:, ::-1].copy()  # RGB


class HeatmapRenderer:
    """Pressure image -> RGB image with markers -> JPEG bytes (once per frame, for all browsers)."""

    def __init__(self, params: FeatureParams | None = None):
        self.params = params or FeatureParams()
        self.lut = _lut()
        self.h, self.w = N_ROWS * CELL_PX, N_COLS * CELL_PX
        self.img = np.zeros((self.h + 22, self.w + BAR_W, 3), np.uint8)
        self._bar = self._make_bar()
        self.jpeg: bytes = b""
        self.frame = -1
        self.pad_img = np.zeros((N_ROWS * PAD_PX, N_COLS * PAD_PX, 3), np.uint8)
        self.pad_bytes: bytes = b""
        self.pad_frame = -1
        self.count = 0  # frames rendered
        self._lock = threading.Lock()
        self.render(np.zeros((N_ROWS, N_COLS)), None, None, 0.0, False, "none", 0)

    def _make_bar(self) -> np.ndarray:
        bar = np.full((self.h + 22, BAR_W, 3), 255, np.uint8)
        ramp = (np.linspace(1, 0, self.h) ** GAMMA * 255).astype(np.uint8)
        bar[:self.h, 6:20] = self.lut[ramp][:, None, :]
        for v in (0.0, 0.1, 0.5, 1.0, 2.0, SCALE_MAX_N):
            y = int(round(self._bar_y(v)))
            cv2.line(bar, (20, y), (24, y), (0, 0, 0), 1)
            cv2.putText(bar, f"{v:.1f}", (26, min(max(y + 4, 9), self.h - 2)), cv2.FONT_HERSHEY_SIMPLEX, 0.33,
                        (0, 0, 0), 1, cv2.LINE_AA)
        cv2.putText(bar, "N/cell", (4, self.h + 15), cv2.FONT_HERSHEY_SIMPLEX, 0.36, (0, 0, 0), 1, cv2.LINE_AA)
        return bar

    def _bar_y(self, v: float) -> float:
        """Row of the colour bar whose colour is that of ``v`` newtons."""
        return (1.0 - (v / SCALE_MAX_N) ** GAMMA) * (self.h - 1)

    def to_px(self, x_mm: float, y_mm: float) -> tuple[int, int]:
        """{s} coordinates (mm) -> pixel (u right = +x, v down = -y)."""
        u = (x_mm / PITCH_MM + N_COLS / 2.0) * CELL_PX
        v = (N_ROWS / 2.0 - y_mm / PITCH_MM) * CELL_PX
        return int(round(u)), int(round(v))

    def render(self, pressure: np.ndarray, cop, coc, alpha: float, contact: bool, kind: str,
               frame: int, force: float = 0.0) -> bytes:
        p = np.asarray(pressure, dtype=float)
        flip = p[::-1]  # row 0 (y most negative) at the bottom
        idx = (np.clip(flip / SCALE_MAX_N, 0.0, 1.0) ** GAMMA * 255.0).astype(np.uint8)
        cells = self.lut[idx]  # (6, 14, 3)
        heat = np.repeat(np.repeat(cells, CELL_PX, axis=0), CELL_PX, axis=1)
        img = self.img
        img[:] = 255
        img[:self.h, :self.w] = heat
        img[:, self.w:] = self._bar
        # cell grid
        img[:self.h, ::CELL_PX][:, :N_COLS] = (img[:self.h, ::CELL_PX][:, :N_COLS] * 0.6).astype(np.uint8)
        img[:self.h:CELL_PX, :self.w] = (img[:self.h:CELL_PX, :self.w] * 0.6).astype(np.uint8)
        if contact:
            prm = self.params
            thr = max(prm.cell_threshold_n, prm.rel_threshold * float(p.max()))
            mask = (flip > thr).astype(np.uint8)
            big = np.repeat(np.repeat(mask, CELL_PX, axis=0), CELL_PX, axis=1)
            contours, _ = cv2.findContours(big, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
            cv2.drawContours(img[:self.h, :self.w], contours, -1, (255, 255, 255), 2)
            if coc is not None and np.all(np.isfinite(coc)):
                c = self.to_px(coc[0], coc[1])
                cv2.circle(img, c, 7, (0, 230, 255), 2, cv2.LINE_AA)
                if kind == "edge" and math.isfinite(alpha):
                    L = 0.5 * self.w
                    dx, dy = math.cos(alpha) * L, -math.sin(alpha) * L
                    cv2.line(img, (int(c[0] - dx), int(c[1] - dy)), (int(c[0] + dx), int(c[1] + dy)),
                             (0, 230, 255), 2, cv2.LINE_AA)
            if cop is not None and np.all(np.isfinite(cop)):
                u, v = self.to_px(cop[0], cop[1])
                cv2.line(img, (u - 8, v), (u + 8, v), (255, 255, 255), 2)
                cv2.line(img, (u, v - 8), (u, v + 8), (255, 255, 255), 2)
        pad = self._pad(p, cop, coc, alpha, contact, kind)
        label = (f"f = {force:.2f} N   {kind} contact   frame {frame}" if contact
                 else f"no contact   frame {frame}")
        cv2.putText(img, label, (4, self.h + 16), cv2.FONT_HERSHEY_SIMPLEX, 0.42, (20, 20, 20), 1, cv2.LINE_AA)
        ok, buf = cv2.imencode(".jpg", img[:, :, ::-1], [int(cv2.IMWRITE_JPEG_QUALITY), 90])
        data = buf.tobytes() if ok else self.jpeg
        with self._lock:
            self.jpeg = data
            self.frame = frame
            self.count += 1
            if pad is not None:
                self.pad_bytes, self.pad_frame = pad, frame
        return data

    def _pad(self, p: np.ndarray, cop, coc, alpha: float, contact: bool, kind: str) -> bytes | None:
        """The cells as they lie on the sensing face, for the pad in 3D: image column = +{s}x,
        image row = +{s}y (viser draws an image's rows towards its node's +y), with the CoP
        cross and the edge line; JPEG once per frame for every browser."""
        idx = (np.clip(p / SCALE_MAX_N, 0.0, 1.0) ** GAMMA * 255.0).astype(np.uint8)
        img = self.pad_img
        img[:] = np.repeat(np.repeat(self.lut[idx], PAD_PX, axis=0), PAD_PX, axis=1)
        img[::PAD_PX] = (img[::PAD_PX] * 0.55).astype(np.uint8)
        img[:, ::PAD_PX] = (img[:, ::PAD_PX] * 0.55).astype(np.uint8)

        def px(x_mm: float, y_mm: float) -> tuple[int, int]:
            return (int(round((x_mm / PITCH_MM + N_COLS / 2.0) * PAD_PX)),
                    int(round((y_mm / PITCH_MM + N_ROWS / 2.0) * PAD_PX)))

        if contact:
            if coc is not None and np.all(np.isfinite(coc)) and kind == "edge" and math.isfinite(alpha):
                c = px(coc[0], coc[1])
                L = N_COLS * PAD_PX
                dx, dy = math.cos(alpha) * L, math.sin(alpha) * L
                cv2.line(img, (int(c[0] - dx), int(c[1] - dy)), (int(c[0] + dx), int(c[1] + dy)), (0, 230, 255), 2,
                         cv2.LINE_AA)
            if cop is not None and np.all(np.isfinite(cop)):
                u, v = px(cop[0], cop[1])
                cv2.line(img, (u - 7, v), (u + 7, v), (255, 255, 255), 2)
                cv2.line(img, (u, v - 7), (u, v + 7), (255, 255, 255), 2)
        ok, buf = cv2.imencode(".jpg", img[:, :, ::-1], [int(cv2.IMWRITE_JPEG_QUALITY), 85])
        return buf.tobytes() if ok else None


class HeatmapPanel:
    """One browser's heatmap element; shows the renderer's newest JPEG."""

    def __init__(self, ctx, renderer: HeatmapRenderer):
        self.ctx = ctx
        self.renderer = renderer
        self.handle = ctx.gui.add_image(renderer.img, label="Tactile image (6 x 14, N per cell)",
                                        format="jpeg", jpeg_quality=90)
        self._frame = -2
        self.sent = 0

    def update(self, rec, now: float) -> None:
        r = self.renderer
        if r.frame == self._frame:
            return
        with r._lock:
            data, frame = r.jpeg, r.frame
        self._frame = frame
        set_jpeg(self.handle, data, r.img)  # the bytes encoded once for all browsers
        self.sent += 1
