"""The browser console end to end in headless Chromium (Debian's /usr/bin/chromium via Playwright).

The scenario of the issue's "Done when": the page loads with the 3D view, heatmap, six
setpoint sliders and EMERGENCY STOP visible; the heatmap changes; f_des goes from 5 to 8 N
and the measured force reaches 8 +- 0.5 N; a conflicting P entry is refused with a message
naming the entry already active; EMERGENCY STOP holds the arm still. Also: a second browser
is view-only and told so; closing the browsers leaves the loop running.
State is read from the page as a person would (the status lines "f = 5.02 N (f_des ...)").
"""
from __future__ import annotations

import re
import time

import pytest

pytest.importorskip("playwright.sync_api")
from playwright.sync_api import sync_playwright  # noqa: E402

from bench.browser import CHROMIUM, ConsoleProcess, launch  # noqa: E402

# One rerun: a software-rendered Chromium on 2 cores sometimes drops input events under load;
# a second failure is a real one.
pytestmark = [pytest.mark.slow, pytest.mark.browser, pytest.mark.flaky(reruns=1, reruns_delay=2)]

# Software WebGL (swiftshader) renders the 3D view on the CPU: at 1400 x 950 it starves the
# page's input handling on a 2-core machine; a smaller window keeps the page responsive.
VIEWPORT = {"width": 800, "height": 600}
F_RE = re.compile(r"f = (-?[\d.]+) N \(f_des (-?[\d.]+) N\)")
POS_RE = re.compile(r"sensor at \((-?[\d.]+), (-?[\d.]+), (-?[\d.]+)\) mm")


def body(page) -> str:
    return page.inner_text("body")


def wait_text(page, pattern: str | re.Pattern, timeout_s: float = 20.0) -> re.Match:
    rx = re.compile(pattern) if isinstance(pattern, str) else pattern
    t_end = time.monotonic() + timeout_s
    while True:
        m = rx.search(body(page))
        if m:
            return m
        if time.monotonic() > t_end:
            raise AssertionError(f"{rx.pattern!r} not on the page within {timeout_s} s:\n{body(page)[:3000]}")
        page.wait_for_timeout(100)


def force(page) -> tuple[float, float]:
    m = wait_text(page, F_RE)
    return float(m.group(1)), float(m.group(2))


def sensor_pos(page) -> tuple[float, float, float]:
    m = wait_text(page, POS_RE)
    return float(m.group(1)), float(m.group(2)), float(m.group(3))


def heatmap_src(page) -> str:
    return page.evaluate("""() => {
        const lab = [...document.querySelectorAll('p,div,span')].find(e => e.textContent.startsWith('Tactile image') && e.children.length === 0);
        const box = lab && lab.parentElement;
        const img = box && box.querySelector('img');
        return img ? img.src : '';
    }""")


def slider_number_input(page, label: str):
    lab = page.locator("label", has_text=label).first
    uuid = lab.get_attribute("for")
    return page.locator(f'[id="{uuid}"]').locator("xpath=..").locator("input").last


def labelled_input(page, label: str):
    """The input a viser label points at (checkbox, number box)."""
    uuid = page.locator("label", has_text=label).first.get_attribute("for")
    el = page.locator(f'[id="{uuid}"]')
    return el if el.evaluate("e => e.tagName") == "INPUT" else el.locator("input").first


def type_number(box, text: str) -> None:
    """Type into a number box and confirm with Enter (a software-rendered page may be slow)."""
    try:
        box.click(timeout=3000)
    except Exception:
        box.click(force=True)  # the panel may still be moving (a notification...)
    box.press("Control+a", timeout=15000)
    box.press_sequentially(text, delay=50, timeout=15000)  # real key events, as a person types
    try:
        box.press("Enter", timeout=15000)
    except Exception:
        box.dispatch_event("blur")


def click(locator, timeout_ms: int = 2000) -> None:
    """Click; if a notification covers the element, dispatch the click instead."""
    try:
        locator.click(timeout=timeout_ms)
    except Exception:
        try:
            locator.click(timeout=timeout_ms, force=True)
        except Exception:
            locator.dispatch_event("click")


@pytest.fixture(scope="module")
def console():
    import os

    if not os.path.exists(CHROMIUM):
        pytest.skip(f"no Chromium at {CHROMIUM}")
    c = ConsoleProcess()
    yield c
    code = c.stop()
    assert code == 0, f"console exit code {code}:\n{c.output()[-3000:]}"


def test_console_scenario(console):
    with sync_playwright() as p:
        browser = launch(p)
        page = browser.new_page(viewport=VIEWPORT)
        page.goto(console.url)
        wait_text(page, "You hold the control lock", 60)

        # first load, no clicks: 3D canvas, heatmap, six sliders, EMERGENCY STOP are visible
        assert page.locator("canvas").first.is_visible()
        assert page.get_by_role("button", name="EMERGENCY STOP").is_visible()
        for name in ("CoP_x [mm]", "CoP_y [mm]", "f [N]", "ZMP_x [mm]", "ZMP_y [mm]", "alpha_z [rad]"):
            lab = page.locator("label", has_text=name).first
            assert lab.is_visible(), name
            assert slider_number_input(page, name).is_visible(), name
        wait_text(page, r"phase: servo", 60)

        # the heatmap changes
        srcs = {heatmap_src(page)}
        for _ in range(10):
            page.wait_for_timeout(150)
            srcs.add(heatmap_src(page))
        assert len(srcs - {""}) >= 3, "heatmap image did not change"

        # f_des 5 -> 8 N: the measured force reaches 8 +- 0.5 N (generous: 20 s of simulation)
        f, f_des = force(page)
        assert f_des == pytest.approx(5.0)
        box = slider_number_input(page, "f [N]")
        for attempt in range(2):  # a software-rendered page can drop the first keystrokes
            type_number(box, "8")
            try:
                wait_text(page, r"f_des 8\.00 N", 15)
                break
            except AssertionError:
                if attempt:
                    raise
        t_end = time.monotonic() + 20.0
        inside = 0
        history = []
        while time.monotonic() < t_end and inside < 5:
            f, _ = force(page)
            history.append(f)
            inside = inside + 1 if abs(f - 8.0) <= 0.5 else 0
            page.wait_for_timeout(100)
        assert inside >= 5, f"force did not settle at 8 +- 0.5 N; last readings {history[-20:]}"

        # a conflicting P entry is refused, naming the entry already active in that row
        page.locator("label", has_text="P[ZMP_y,y]").first.scroll_into_view_if_needed()
        cb = labelled_input(page, "P[ZMP_y,y]")
        assert not cb.is_checked()
        click(cb)
        wait_text(page, r"P\[CoP_y,y\] is already active", 5)
        page.wait_for_timeout(1500)
        assert not cb.is_checked(), "refused toggle did not return to the live P"

        # a second browser sees the same state, view-only
        page2 = browser.new_page(viewport=VIEWPORT)
        page2.goto(console.url)
        wait_text(page2, "View only", 60)
        assert "You hold the control lock" in body(page)
        box2 = slider_number_input(page2, "f [N]")
        type_number(box2, "6")
        wait_text(page2, "view-only", 5)
        page.wait_for_timeout(800)
        assert force(page)[1] == pytest.approx(8.0), "a view-only browser changed a setpoint"

        # EMERGENCY STOP: the arm holds still
        click(page.get_by_role("button", name="EMERGENCY STOP"))
        wait_text(page, "safety: EMERGENCY STOP", 5)
        wait_text(page2, "safety: EMERGENCY STOP", 5)
        page.wait_for_timeout(700)
        p0 = sensor_pos(page)
        page.wait_for_timeout(2000)
        p1 = sensor_pos(page)
        moved = max(abs(a - b) for a, b in zip(p0, p1))
        assert moved < 0.3, f"arm moved {moved:.2f} mm during EMERGENCY STOP ({p0} -> {p1})"
        assert page.get_by_role("button", name="Re-arm").is_visible()

        # closing the browsers leaves the loop running (still stopped, still ticking)
        page.close()
        page2.close()
        browser.close()
    time.sleep(2.0)
    assert console.alive()
    with sync_playwright() as p:
        browser = launch(p)
        page = browser.new_page(viewport=VIEWPORT)
        page.goto(console.url)
        wait_text(page, "safety: EMERGENCY STOP", 60)
        wait_text(page, "You hold the control lock", 10)  # the lock was freed when its holder left
        t0 = int(wait_text(page, r"ticks\s+(\d+)").group(1))
        page.wait_for_timeout(1500)
        t1 = int(wait_text(page, r"ticks\s+(\d+)").group(1))
        assert t1 > t0, "the control loop stopped ticking"
        browser.close()
