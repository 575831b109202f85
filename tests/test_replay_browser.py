"""Replay of a recording in the console, end to end in headless Chromium (docs/recording.md).

A headless edge-servo run is recorded, then ``tactile-console serve --replay run.mcap`` shows it
(no control process, no physics). In the page: the Replay panel is there, paused at 0; Play
advances the replay time, the simulated time of the Task panel and the heatmap; scrubbing to
3 s (the slider's number box) shows the recorded state of that instant (the force of the
Status line equals the recording's); back to 0.5 s shows the approach phase; recomputing the
features with a higher cell threshold shows the comparison with the recorded ones; a live
command (a setpoint) is refused. Waits on the page's text, not on sleeps.
"""
from __future__ import annotations

import os
import re
import time

import pytest

pytest.importorskip("playwright.sync_api")
from playwright.sync_api import sync_playwright  # noqa: E402

from bench.browser import CHROMIUM, ConsoleProcess, launch  # noqa: E402
from tests.test_console_browser import (VIEWPORT, click, heatmap_src, labelled_input,  # noqa: E402
                                        slider_number_input, type_number, wait_text)

pytestmark = [pytest.mark.slow, pytest.mark.browser]

TIME_RE = re.compile(r"time (\d+\.\d\d) / (\d+\.\d\d) s, (playing|paused) at ([\d.]+)x")


@pytest.fixture(scope="module")
def recording(tmp_path_factory):
    from console.cli import backend_factory
    from console.runner import run_task

    path = tmp_path_factory.mktemp("replay") / "run.mcap"
    res = run_task("edge-servo", 4.0, backend_factory("sim"), seed=0, record=path)
    assert res.record.get("error") is None
    return path


@pytest.fixture(scope="module")
def console(recording):
    if not os.path.exists(CHROMIUM):
        pytest.skip(f"no Chromium at {CHROMIUM}")
    c = ConsoleProcess(args=("--replay", str(recording)))
    yield c
    code = c.stop()
    assert code == 0, f"console exit code {code}:\n{c.output()[-3000:]}"


def replay_time(page) -> tuple[float, str]:
    m = wait_text(page, TIME_RE)
    return float(m.group(1)), m.group(3)


def test_replay_play_pause_scrub_recompute(console, recording):
    from console.playback import load_recording

    rec = load_recording(recording)
    assert "control process" not in console.output()
    with sync_playwright() as p:
        browser = launch(p)
        page = browser.new_page(viewport=VIEWPORT)
        page.goto(console.url)
        wait_text(page, "You hold the control lock", 60)
        wait_text(page, r"Replay run\.mcap: 4\.00 s", 30)
        t, state = replay_time(page)
        assert (t, state) == (0.0, "paused")
        assert page.locator("canvas").first.is_visible()
        assert page.get_by_role("button", name="EMERGENCY STOP").is_visible()

        # play: the replay time, the simulated time and the heatmap move on
        src0 = heatmap_src(page)
        click(page.get_by_role("button", name="Play replay"))
        wait_text(page, r"playing at 1x", 10)
        t_end = time.monotonic() + 20
        while replay_time(page)[0] < 2.2:
            assert time.monotonic() < t_end, "the replay did not advance"
            page.wait_for_timeout(100)
        sim = float(wait_text(page, r"sim time (\d+\.\d\d) s").group(1))
        assert sim > 1.5
        wait_text(page, r"phase: servo", 10)
        assert heatmap_src(page) != src0
        click(page.get_by_role("button", name="Pause replay"))
        wait_text(page, r"paused at 1x", 10)

        # scrub to 3 s: the console shows the recorded state of that instant
        box = slider_number_input(page, "Replay time [s]")
        for attempt in range(2):  # a software-rendered page can drop the first keystrokes
            type_number(box, "3")
            try:
                wait_text(page, r"time 3\.00 / 4\.00 s, paused", 10)
                break
            except AssertionError:
                if attempt:
                    raise
        r = rec.state_at(3.0)
        wait_text(page, re.escape(f"f = {float(r['force']):.2f} N (f_des {float(r['s_des'][2]):.2f} N)"), 10)
        wait_text(page, re.escape(f"sim time {float(r['t']):.2f} s"), 10)
        wait_text(page, r"phase: servo", 5)

        # back to 0.5 s: still approaching the rod
        type_number(box, "0.5")
        wait_text(page, r"time 0\.50 / 4\.00 s, paused", 10)
        wait_text(page, r"phase: approach", 10)

        # recompute the features with a higher cell threshold and compare
        page.get_by_text("Recompute features").first.click()
        thr = labelled_input(page, "cell threshold [N]")
        thr.scroll_into_view_if_needed()
        type_number(thr, "0.3")
        page.wait_for_timeout(500)
        click(page.get_by_role("button", name="Recompute", exact=True))
        m = wait_text(page, r"recomputed with contact [\d.]+ N, cell 0\.3 N.*?formation differs in (\d+) of (\d+) frames", 30)
        assert int(m.group(2)) == len(rec.get("/tactile/features"))
        wait_text(page, r"max abs diff", 5)
        wait_text(page, r"alpha_z \[rad\]\s+[-+]?\d+\.\d{3}\s+[-+]?\d+\.\d{3}", 5)  # recorded, recomputed

        # a live command is refused: there is no arm behind a replay
        sp = slider_number_input(page, "f [N]")
        sp.scroll_into_view_if_needed()
        type_number(sp, "7")
        wait_text(page, r"replaying a recording", 15)
        browser.close()
    assert console.alive()
