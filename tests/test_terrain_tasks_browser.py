"""roll-terrain, tray-balance and surface-follow from the browser: each is chosen in the Task
panel's dropdown and loaded, the Task panel shows its title, and the Estimates panel shows its
live estimate line (``console.tasks.terrain_metrics.live_lines``: the traced profile and its error,
the tray's grasp point and the mass estimated from the moment on the pad, the rolling force).
Waits are on what the page shows, as in tests/test_console_tasks_browser.py."""
from __future__ import annotations

import pytest

pytest.importorskip("playwright.sync_api")
from playwright.sync_api import sync_playwright  # noqa: E402

from bench.browser import launch  # noqa: E402
from tests.test_console_browser import open_console, serve_console, click, wait_text  # noqa: E402
from tests.test_console_tasks_browser import choose_task  # noqa: E402

pytestmark = [pytest.mark.slow, pytest.mark.browser, pytest.mark.flaky(reruns=1, reruns_delay=2)]

CASES = (
    ("surface-follow", "Follow a curved surface", r"surface: traced path \d+ mm, \d+ points, profile error \d+\.\d+ mm RMS"),
    ("tray-balance", "Keep a hinged tray level", r"tray: grasp point at \{g\}x -?\d+\.\d mm .*the mass estimated at"),
    ("roll-terrain", "Roll a cylinder over rugged terrain", r"terrain: force RMS error \d+\.\d+ N while rolling"),
)


@pytest.fixture
def console():  # per test: a rerun starts from a fresh console on edge-servo
    yield from serve_console(task="edge-servo")


def test_terrain_tasks_load_and_show_their_estimates(console):
    with sync_playwright() as p:
        browser = launch(p)
        page = open_console(browser, console, "task edge-servo")
        for name, title, estimate in CASES:
            choose_task(page, name)
            click(page.get_by_role("button", name="Load task"), 3000)
            try:
                wait_text(page, title, 20)
            except AssertionError:
                click(page.get_by_role("button", name="Load task"), 3000)  # the click was dropped
                wait_text(page, title, 30)
            wait_text(page, rf"task {name}: \d+ frames", 30)
            wait_text(page, estimate, 90)
        browser.close()
    assert console.alive()
