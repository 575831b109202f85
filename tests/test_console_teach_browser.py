"""The console as a teaching and tuning instrument (issue 13), end to end in headless Chromium.

On first load, without a click: the P grid (6 x 6, the entries the method does not use greyed
with the reason on hover, the one-per-row rule visible), the six feature charts with axes (uPlot,
read through viser's test hooks: two axes with units, grid, the live data), the law panel's
numbers changing. Then: a click on a free P entry sends the change (the grid and the law panel
show it), a click on an entry whose row is held is refused with the reason naming the entry
that holds the row; a setpoint step (f_des 5 -> 7 N) produces a step-response row with a rise
time. Like tests/test_console_browser.py, every check waits on what the page shows and every
input is repeated until the page shows its effect (a software-rendered page may drop one).
"""
from __future__ import annotations

import re

import pytest

pytest.importorskip("playwright.sync_api")
from playwright.sync_api import sync_playwright  # noqa: E402

from bench.browser import launch  # noqa: E402
from tests.test_console_browser import (WAIT_S, Pages, body, click, f_des_is, labelled_input, p_cell,  # noqa: E402
                                        p_on, serve_console, slider_number_input, type_number, until, wait_text)

pytestmark = [pytest.mark.slow, pytest.mark.browser, pytest.mark.flaky(reruns=1, reruns_delay=2)]  # one retry: a loaded machine can drop a first page load

CHARTS_JS = """() => {
    const u = window.__viserTestpoints && window.__viserTestpoints.uplots;
    if (!u) return null;
    return Object.values(u).map(x => ({
        title: x.chart.root.querySelector('.u-title') ? x.chart.root.querySelector('.u-title').textContent : '',
        axes: x.chart.axes.map(a => ({label: a.label, grid: !!(a.grid && a.grid.show), side: a.side})),
        n: x.chart.data[0].length,
        visible: x.chart.root.offsetParent !== null,
        xmin: x.chart.scales.x.min, xmax: x.chart.scales.x.max,
    }));
}"""
STEP_ROW_RE = re.compile(r"\bf\s+([\d.]+)→7\.00 N\s+(\d+\.\d\d)\s")  # the step table: feature, step, rise [s]


@pytest.fixture()
def console():
    yield from serve_console(env={"TACTILE_HEARTBEAT_TIMEOUT_S": "30"})


def law_numbers(page) -> str:
    return page.evaluate("() => { const t = document.querySelector('table[data-law=\"features\"]'); "
                         "return t ? t.innerText : ''; }")


def test_teaching_console(console):
    pages = Pages(console)
    with sync_playwright() as p, pages.explained():
        browser = launch(p)
        page = pages.open(browser)
        wait_text(page, "You hold the control lock")
        wait_text(page, r"phase: servo")

        # the P grid: 36 entries; the unused ones greyed with the reason; the rule per row visible
        until(page, lambda: page.locator("td[data-p]").count() == 36, WAIT_S, "no 6 x 6 P grid on the page")
        forbidden = p_cell(page, "f,x")
        assert "no" in forbidden.get_attribute("class").split()
        assert "not an entry the method uses" in forbidden.get_attribute("title")
        held = p_cell(page, "ZMP_y,y")  # row y holds P[CoP_y,y] in edge-servo
        until(page, lambda: p_on(page, "CoP_y,y"), WAIT_S, "the grid does not show the preset's P[CoP_y,y]")
        assert "held" in held.get_attribute("class").split()
        assert "P[CoP_y,y]" in held.get_attribute("title")

        # six charts with axes (time and the feature's unit), grid lines, live data
        charts: list = []

        def six_charts() -> bool:
            got = page.evaluate(CHARTS_JS)
            charts[:] = got or []
            return len(charts) == 6 and all(c["n"] > 10 and c["visible"] for c in charts)

        until(page, six_charts, WAIT_S, "six visible feature charts with data")
        units = sorted(c["axes"][1]["label"] for c in charts)
        assert units == sorted(["mm", "mm", "N", "mm", "mm", "rad"]), charts
        for c in charts:
            assert len(c["axes"]) == 2 and c["axes"][0]["label"] == "t - now [s]", c
            assert all(a["grid"] for a in c["axes"]), c
            assert c["xmax"] == 0.0 and c["xmin"] == -10.0, c  # the window's seconds up to now (default 10 s)
        assert any(c["title"].startswith("f [N]") for c in charts), charts

        def window_5s():
            click(labelled_input(page, "Window [s]"), 3000)
            click(page.get_by_role("option", name="5", exact=True).first, 3000)

        until(page, lambda: six_charts() and all(c["xmin"] == -5.0 and c["xmax"] == 0.0 for c in charts), WAIT_S,
              "the charts do not follow the 5 s window", act=window_5s, retry_s=10.0)

        # the law panel's numbers change
        seen: set[str] = set()
        until(page, lambda: seen.add(law_numbers(page)) or len(seen - {""}) >= 3, WAIT_S,
              "the law panel's numbers do not change")
        assert "s_hat = J_inv(1,1) s" in law_numbers(page)

        # a click on a free entry sends the change: P[CoP_x,x] on (the grid and the law panel show it), then off
        until(page, lambda: p_on(page, "CoP_x,x"), WAIT_S, "P[CoP_x,x] was not set",
              act=lambda: click(p_cell(page, "CoP_x,x")))
        wait_text(page, r"OK: .*CoP_x")
        until(page, lambda: not p_on(page, "CoP_x,x"), WAIT_S, "P[CoP_x,x] was not cleared",
              act=lambda: click(p_cell(page, "CoP_x,x")))
        # a conflicting entry is refused, and the reason names the entry that holds the row
        until(page, lambda: "P[CoP_y,y] is already active" in body(page), WAIT_S, "no refusal shown",
              act=lambda: click(p_cell(page, "ZMP_y,y")))
        assert p_on(page, "CoP_y,y") and not p_on(page, "ZMP_y,y")

        # a setpoint step: f_des 5 -> 7 N gives a step-response row with a rise time
        until(page, lambda: f_des_is(page, 7.0), WAIT_S, "f_des 7 N was not published",
              act=lambda: type_number(slider_number_input(page, "f [N]"), "7"))
        m = wait_text(page, STEP_ROW_RE)
        rise = float(m.group(2))
        assert 0.0 < rise < 4.0, m.group(0)
        assert float(m.group(1)) == pytest.approx(5.0, abs=0.6)  # from the measured force before the step
        wait_text(page, r"f: step \+[\d.]+ -> \+7\.000 N: rise \d+\.\d\d s, overshoot")
        browser.close()
