"""What the panels show, without a browser: the task parameters' ranges are printed once."""
from __future__ import annotations

from console.tasks.presets import load_preset
from panels.task import ranges_markdown


def test_task_parameter_ranges_printed_once():
    params = load_preset("edge-servo").params.values()
    md = ranges_markdown(params)
    assert "[[" not in md and "]]" not in md
    kp = next(p for p in params if p.name == "kp_alpha")
    assert f"- `kp_alpha` [{kp.lo:g}, {kp.hi:g}]" in md
