"""Setpoints: one slider (with its number box) per s_des component, with units and ranges.

A slider's change is sent when the operator lets go of it or holds it still (``Bound``: quiet
for 0.35 s), never while dragging; its number box commits on Enter or when left, never per
keystroke (``panels.commit_inputs``). The widget is not overwritten from the live state while
it is being edited. An unused setpoint ('-' in the papers' tables) shows as
"(unused)" in its label and keeps the slider at the middle of its range.
"""
from __future__ import annotations

import math

from console.model.jacobian import SHAT_NAMES, UNITS
from console.tasks.presets import SETPOINT_RANGES
from panels.common import Bound

LABELS = {"CoP_x": "CoP_x", "CoP_y": "CoP_y", "f": "f", "ZMP_x": "ZMP_x", "ZMP_y": "ZMP_y", "alpha_z": "alpha_z"}
STEPS = {"mm": 0.1, "N": 0.1, "rad": 0.01}


class SetpointsPanel:
    def __init__(self, ctx):
        self.ctx = ctx
        gui = ctx.gui
        self.bound: dict[str, Bound] = {}
        self.handles = {}
        self._used = {}
        with gui.add_folder("Setpoints s_des"):
            for name in SHAT_NAMES:
                lo, hi = SETPOINT_RANGES[name]
                unit = UNITS[name]
                step = STEPS[unit]
                h = gui.add_slider(f"{LABELS[name]} [{unit}]", min=round(lo, 2), max=round(hi, 2), step=step,
                                   initial_value=0.0, hint=f"{name}_des, {lo:g} .. {hi:g} {unit}")
                self.handles[name] = h
                self.bound[name] = Bound(h, lambda v, n=name: self._apply(n, v))
                self._used[name] = True

    def _apply(self, name: str, value: float) -> None:
        self.ctx.send({"op": "setpoint", "name": name, "value": float(value)})

    def update(self, rec, now: float) -> None:
        s_des = rec["s_des"]
        for i, name in enumerate(SHAT_NAMES):
            v = float(s_des[i])
            used = math.isfinite(v)
            h = self.handles[name]
            if used != self._used[name]:
                self._used[name] = used
                unit = UNITS[name]
                h.label = f"{LABELS[name]} [{unit}]" + ("" if used else " (unused)")
            if used:
                lo, hi = SETPOINT_RANGES[name]
                self.bound[name].sync(round(min(max(v, lo), hi), 4))
