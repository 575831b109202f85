"""What the panels show, without a browser: the task parameters' ranges are printed once, the
law tables sit in a box that fits the panel."""
from __future__ import annotations

from console.tasks.presets import load_preset
from panels.law import law_html
from panels.task import ranges_markdown
from tests.test_teach import _rec


def test_task_parameter_ranges_printed_once():
    params = load_preset("edge-servo").params.values()
    md = ranges_markdown(params)
    assert "[[" not in md and "]]" not in md
    kp = next(p for p in params if p.name == "kp_alpha")
    assert f"- `kp_alpha` [{kp.lo:g}, {kp.hi:g}]" in md


def test_law_tables_sit_in_a_box_that_scrolls_rather_than_clips():
    h = law_html(_rec())
    assert h.count('<div class="lawbox">') == 1 and "overflow-x:auto" in h
    assert h.index('<div class="lawbox">') < h.index('data-law="features"') < h.index('data-law="twist"')
