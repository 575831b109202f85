"""Replay: play / pause, scrub and speed of a recording shown in the console, and features
recomputed from the recorded frames with other thresholds, compared with the recorded ones
(``console.recording.replay``; docs/recording.md).

The replay is shared by every browser (one replay clock, like the one live arm); the controls
need the control lock. The time slider follows the replay and seeks when the operator lets go
of it (``Bound``).
"""
from __future__ import annotations

import math
from dataclasses import fields

import numpy as np

from console.model.features import FeatureParams
from console.model.jacobian import SHAT_NAMES, UNITS
from console.recording.replay import SPEEDS
from panels.common import Bound, Text

def fmt(v: float, digits: int = 3) -> str:
    return f"{v:.{digits}f}" if math.isfinite(v) else "-"


THRESHOLDS = {  # FeatureParams field -> label
    "contact_force_n": "contact force threshold [N]",
    "cell_threshold_n": "cell threshold [N]",
    "rel_threshold": "relative cell threshold [-]",
    "edge_ratio": "edge elongation ratio [-]",
    "min_edge_cells": "min cells of an edge",
}


class ReplayPanel:
    def __init__(self, ctx, replay):
        self.ctx = ctx
        self.replay = replay
        gui = ctx.gui
        rec = replay.rec
        started = rec.session.get("started") or rec.meta.get("session", {}).get("started", "")
        self.head = gui.add_markdown(
            f"**Replay** `{rec.path.name}`: {rec.duration_s:.2f} s, {rec.messages} messages"
            + (f", recorded {started}" if started else "") + (" (cut off: the writer was killed)" if rec.truncated else ""))
        self.play = gui.add_button("Play replay", color="green", icon=None)
        self.play.on_click(lambda e: self._do(replay.play))
        self.pause = gui.add_button("Pause replay", icon=None)
        self.pause.on_click(lambda e: self._do(replay.pause))
        dur = max(round(rec.duration_s, 2), 0.01)
        self.slider = Bound(gui.add_slider("Replay time [s]", min=0.0, max=dur, step=0.01, initial_value=0.0),
                            lambda v: self._do(lambda: replay.seek(float(v))), settle_s=0.15, hold_s=0.5)
        self.speed = Bound(gui.add_dropdown("Replay speed", tuple(f"{s:g}x" for s in SPEEDS), initial_value="1x"),
                           lambda v: self._do(lambda: replay.set_speed(float(v.rstrip("x")))), settle_s=0.0)
        self.status = Text(gui.add_markdown(""))
        with gui.add_folder("Recompute features", expand_by_default=False):
            gui.add_markdown("Features of the recorded frames with other thresholds (docs/method.md section 3), "
                             "compared with the recorded features.")
            d = FeatureParams()
            self.inputs = {}
            for f in fields(FeatureParams):
                v = getattr(d, f.name)
                step = 1 if isinstance(v, int) else 0.001
                self.inputs[f.name] = gui.add_number(THRESHOLDS.get(f.name, f.name), initial_value=v, step=step)
            self.go = gui.add_button("Recompute", icon=None)
            self.go.on_click(lambda e: self._recompute())
            self.show = gui.add_checkbox("Show recomputed features in the console", initial_value=False)
            self.show.on_update(lambda e: self._show(e))
            self.compare = gui.add_markdown("")
        self._cmp = ""

    def _do(self, fn) -> None:
        if not self.ctx.has_control():
            self.ctx.notify("View only", "The replay controls need the control lock: press 'Take control'.",
                            color="yellow")
            return
        try:
            fn()
        except ValueError as e:
            self.ctx.notify("Refused", str(e))

    def params(self) -> FeatureParams:
        kw = {}
        for f in fields(FeatureParams):
            v = self.inputs[f.name].value
            kw[f.name] = int(v) if f.type in (int, "int") else float(v)
        return FeatureParams(**kw)

    def _recompute(self) -> None:
        if not self.ctx.has_control():
            self._do(lambda: None)
            return
        self.compare.content = "recomputing..."
        try:
            self.replay.set_recompute(self.params(), show=bool(self.show.value))
        except ValueError as e:
            self.ctx.notify("Refused", str(e))
            self.compare.content = f"**Refused:** {e}"

    def _show(self, event) -> None:
        if getattr(event, "client", None) is None:
            return
        if self.replay.recomputed is None:
            self._recompute()
        else:
            self.replay.set_recompute(None, show=bool(self.show.value))

    def update(self, rec, now: float) -> None:
        r = self.replay
        self.slider.sync(round(r.time_s, 2))
        self.speed.sync(f"{r.speed:g}x")
        state = "playing" if r.playing else "paused"
        t = f"time **{r.time_s:.2f}** / {r.duration:.2f} s, **{state}** at {r.speed:g}x"
        self.status.show(t)
        rc = r.recomputed
        if rc is None:
            return
        fe = r.rec.arrays("/tactile/features")

        i = int(np.searchsorted(fe["time_s"], r.time_s, side="right")) - 1
        sm = rc.summary
        rows = ["| feature | recorded | recomputed | max abs diff | mean abs diff |", "|---|---|---|---|---|"]
        for j, n in enumerate(SHAT_NAMES):
            a = fe["s_hat"][i, j] if i >= 0 else float("nan")
            b = rc.s_hat[i, j] if i >= 0 else float("nan")
            rows.append(f"| {n} [{UNITS[n]}] | {fmt(float(a), 3)} | {fmt(float(b), 3)} | "
                        f"{sm[n]['max']:.4f} | {sm[n]['mean']:.4f} |")
        p = rc.params
        c = ("\n".join(rows) + f"\n\nrecomputed with contact {p.contact_force_n:g} N, cell {p.cell_threshold_n:g} N, "
             f"relative {p.rel_threshold:g}, edge ratio {p.edge_ratio:g}, {p.min_edge_cells} cells: "
             f"formation differs in {sm['formation_differs']} of {sm['frames']} frames, contact in "
             f"{sm['contact_differs']}" + (f"; {rc.bad_frames} bad frames" if rc.bad_frames else "")
             + (" (shown in the console)" if r.show_recomputed else ""))
        if c != self._cmp:
            self._cmp = c
            self.compare.content = c
