"""Task: preset selector (static/presets), current phase, start / pause / reset, single step."""
from __future__ import annotations

from console.presets import load_preset, preset_names
from console.shm import PHASE_CODES, text


class TaskPanel:
    def __init__(self, ctx):
        self.ctx = ctx
        gui = ctx.gui
        names = preset_names()
        self.select = gui.add_dropdown("Task preset", names, initial_value=names[0] if names else "")
        self.load = gui.add_button("Load task", icon=None)
        self.load.on_click(lambda e: ctx.send({"op": "load_task", "task": self.select.value}))
        self.start = gui.add_button("Start", color="green")
        self.start.on_click(lambda e: ctx.send({"op": "pause", "paused": False}))
        self.pause = gui.add_button("Pause")
        self.pause.on_click(lambda e: ctx.send({"op": "pause", "paused": True}))
        self.step = gui.add_button("Single step (10 ms)", disabled=True)
        self.step.on_click(lambda e: ctx.send({"op": "step"}))
        self.reset = gui.add_button("Reset task")
        self.reset.on_click(lambda e: ctx.send({"op": "reset"}))
        self.info = gui.add_markdown("")
        self._task = ""
        self._text = ""
        self._paused = None

    def update(self, rec, now: float) -> None:
        task = text(rec["task"])
        if task != self._task:
            self._task = task
            if task in self.select.options:
                self.select.value = task
            try:
                self._title = load_preset(task).title
            except ValueError:
                self._title = task
        paused = bool(rec["sim_paused"])
        if paused != self._paused:
            self._paused = paused
            self.step.disabled = not paused
        phase = PHASE_CODES[int(rec["phase"])]
        paused_txt = "  \nsimulation **paused**" if paused else ""
        t = (f"**{self._title}**  \nphase: **{phase}** ({text(rec['phase_name'])})"
             f"{paused_txt}  \nsim time {rec['t']:.2f} s")
        if t != self._text:
            self._text = t
            self.info.content = t
