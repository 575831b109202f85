"""Tasks from the browser (issue 8, item 8): a console started on edge-servo loads rod-explore
from the Task panel (dropdown, a parameter, "Load task"), the 3D scene changes to the cantilever,
the Estimates panel's stiffness plot fills, then edge-servo is loaded back and the rod returns.

Every wait is on what the page shows from the published state: the Task panel's title and
phase, and the Estimates panel, whose "3D scene v<N>: <n> objects: ..." line names the objects
the console's shared 3D scene (``Scene3D.set_scene``) holds, the same list every browser's 3D
view is built from, and whose "stiffness: N bins" line counts the stiffness profile's bins.

The dropdown is driven like a person would (click the select, click the option); the server
confirms it received the choice by showing "Parameters of rod-explore" (the Task panel rebuilds
the parameter inputs on the dropdown's update), so a dropped click is retried, not guessed.
The slide speed is raised to 10 mm/s so the slide (which starts about 8 s of simulated time after
the load, after the start move, the approach and the force step) fills bins within seconds.
"""
from __future__ import annotations

import re
import time

import pytest

pytest.importorskip("playwright.sync_api")
from playwright.sync_api import sync_playwright  # noqa: E402

from bench.browser import launch  # noqa: E402
from tests.test_console_browser import (body, click, labelled_input, open_console, serve_console,  # noqa: E402
                                        type_number, wait_text)

pytestmark = [pytest.mark.slow, pytest.mark.browser, pytest.mark.flaky(reruns=1, reruns_delay=2)]

BINS_RE = re.compile(r"stiffness: (\d+) bins")


def choose_task(page, name: str) -> None:
    """Select ``name`` in the Task preset dropdown; retried until the server shows its parameters
    (or, for a task without parameters, its "no parameters" folder)."""
    confirm = re.compile(rf"(Parameters of {re.escape(name)}|{re.escape(name)}: no parameters)")
    for attempt in range(4):
        lab = page.locator("label", has_text="Task preset").first
        lab.scroll_into_view_if_needed()
        box = labelled_input(page, "Task preset")
        click(box, 3000)
        try:
            click(page.get_by_role("option", name=name, exact=True).first, 5000)
            wait_text(page, confirm, 10)
            return
        except AssertionError:
            page.keyboard.press("Escape")
            if attempt == 3:
                raise


def load(page) -> None:
    click(page.get_by_role("button", name="Load task"), 3000)


@pytest.fixture(scope="module")
def console():
    yield from serve_console(task="edge-servo")


def test_load_rod_explore_and_back(console):
    with sync_playwright() as p:
        browser = launch(p)
        page = open_console(browser, console, r"3D scene v1: \d+ objects: .*\brod\b", "task edge-servo")
        assert "rod_seg_0" not in body(page)

        # rod-explore with a faster slide, from the Task panel
        choose_task(page, "rod-explore")
        for attempt in range(2):  # a software-rendered page can drop the first keystrokes
            type_number(labelled_input(page, "slide_speed_mm_s"), "10")
            page.wait_for_timeout(300)
            if labelled_input(page, "slide_speed_mm_s").input_value() in ("10", "10.0"):
                break
        load(page)
        try:
            wait_text(page, "task loaded|rod-explore loaded|Follow a flexible rod", 20)
        except AssertionError:
            load(page)  # the click was dropped
        wait_text(page, "Follow a flexible rod", 30)
        # the 3D scene is the cantilever's (a new scene version, the rod's segments)
        wait_text(page, r"3D scene v2: \d+ objects: .*rod_seg_0", 30)
        wait_text(page, r"task rod-explore: \d+ frames", 30)
        # the stiffness plot fills once the slide has started
        t_end = time.monotonic() + 150.0
        bins = 0
        while time.monotonic() < t_end:
            m = BINS_RE.search(body(page))
            bins = int(m.group(1)) if m else 0
            if bins >= 2:
                break
            page.wait_for_timeout(500)
        assert bins >= 2, f"the stiffness profile did not fill:\n{body(page)[:3000]}"

        # and back to edge-servo: the rigid rod returns
        choose_task(page, "edge-servo")
        load(page)
        try:
            wait_text(page, r"3D scene v3: \d+ objects: .*\brod\b", 30)
        except AssertionError:
            load(page)
            wait_text(page, r"3D scene v3: \d+ objects: .*\brod\b", 30)
        wait_text(page, "Edge servoing without sliding", 30)
        wait_text(page, r"task edge-servo: \d+ frames", 30)
        assert "rod_seg_0" not in body(page)
        assert "stiffness:" not in body(page)  # the estimates restarted with the new task
        browser.close()
    assert console.alive()
