"""Guided mode: what the running phase of the task does, in words, as it runs.

Each preset phase carries a ``note`` (static/presets/*.json); this panel shows the task's
description, the phase running (i of n, its name and note), the P entries active in it and the
features they use (also highlighted in the P grid and the law panel), and, for a teacher, can
pause the simulation at every phase change ("Pause at each phase change"; the existing
``op: pause`` command, so it needs the control lock; Start continues).
"""
from __future__ import annotations

import numpy as np

from console.model.jacobian import SHAT_NAMES, TWIST_NAMES
from console.tasks.presets import load_preset
from console.runtime.shm import text
from panels.common import Text


def active_entries(P: np.ndarray) -> list[tuple[str, str]]:
    return [(SHAT_NAMES[c], TWIST_NAMES[r]) for r, c in zip(*np.nonzero(P > 0.5))]


class GuidePanel:
    def __init__(self, ctx, projection=None):
        self.ctx = ctx
        self.projection = projection
        gui = ctx.gui
        self.md = Text(gui.add_markdown(""))
        self.pause_each = gui.add_checkbox("Pause at each phase change", initial_value=False,
                                           hint="for a teacher: the simulation pauses when a new phase starts; "
                                                "Start (Task panel) or Continue goes on")
        self.cont = gui.add_button("Continue", color="green", visible=False)
        self.cont.on_click(lambda e: ctx.send({"op": "pause", "paused": False}))
        self.highlight = gui.add_checkbox("Highlight the active P entries", initial_value=True)
        self._task = None
        self._preset = None
        self._phase = None

    def _load(self, task: str):
        if task != self._task:
            self._task = task
            try:
                self._preset = load_preset(task)
            except ValueError:
                self._preset = None
        return self._preset

    def update(self, rec, now: float) -> None:
        preset = self._load(text(rec["task"]))
        i, n = int(rec["phase_index"]), int(rec["phase_count"])
        key = (self._task, i, int(rec["phase"]))
        if self._phase is not None and key[:2] != self._phase[:2] and self._phase[0] == key[0] \
                and self.pause_each.value and self.ctx.has_control() and not bool(rec["sim_paused"]):
            self.ctx.send({"op": "pause", "paused": True})
            self.ctx.notify("Phase change", f"paused at the start of phase {i + 1}: {text(rec['phase_name'])}",
                            color="blue")
        self._phase = key
        self.cont.visible = bool(rec["sim_paused"])
        if self.projection is not None:
            self.projection.highlight = bool(self.highlight.value)
        P = np.asarray(rec["P"], float)
        ent = active_entries(P)
        feats = [f for f in SHAT_NAMES if any(f == e[0] for e in ent)]
        note = ""
        desc = ""
        if preset is not None:
            desc = preset.description
            if 0 <= i < len(preset.phases):
                note = preset.phases[i].note
        phase = text(rec["phase_name"])
        ptxt = ", ".join(f"P[{f},{a}] ({a} from {f})" for f, a in ent) or "none (the arm holds its pose)"
        t = (f"**{preset.title if preset else self._task}**  \n{desc}  \n\n"
             f"**Phase {min(i + 1, max(n, 1))} of {max(n, 1)}: {phase}**"
             f"{' (paused)' if rec['sim_paused'] else ''}  \n"
             f"{note or '(this phase has no explanation in its preset)'}  \n\n"
             f"Active P entries: {ptxt}  \nFeatures they use: {', '.join(feats) or 'none'}")
        self.md.show(t)
