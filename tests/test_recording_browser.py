"""Recording, parameter files and the CSV download from the console page, in headless Chromium.

A live console: Start recording shows the file growing; a bad parameter file uploaded is
refused with its line and field, a good one changes f_des; Stop recording leaves a file whose
event log names the browser that made the change; the plot window downloads as CSV; Save
parameters downloads TOML that loads back. Waits on the page's text, not on sleeps; no typing
(a software-rendered page under load drops keystrokes).
"""
from __future__ import annotations

import csv
import io
import os
import re

import pytest

pytest.importorskip("playwright.sync_api")
from playwright.sync_api import sync_playwright  # noqa: E402

from bench.browser import CHROMIUM, ConsoleProcess, launch  # noqa: E402
from tests.test_console_browser import VIEWPORT, click, wait_text  # noqa: E402

pytestmark = [pytest.mark.slow, pytest.mark.browser]


@pytest.fixture(scope="module")
def console(tmp_path_factory):
    if not os.path.exists(CHROMIUM):
        pytest.skip(f"no Chromium at {CHROMIUM}")
    c = ConsoleProcess(args=("--record-dir", str(tmp_path_factory.mktemp("recordings"))))
    yield c
    code = c.stop()
    assert code == 0, f"console exit code {code}:\n{c.output()[-3000:]}"


def test_record_params_and_csv_from_the_page(console, tmp_path):
    from console.params_file import parse_params
    from console.playback import load_recording

    with sync_playwright() as p:
        browser = launch(p)
        page = browser.new_page(viewport=VIEWPORT, accept_downloads=True)
        page.goto(console.url)
        wait_text(page, "You hold the control lock", 60)
        wait_text(page, r"phase: servo", 60)
        page.get_by_text("Recording and parameter files").first.click()
        wait_text(page, r"Not recording \(directory", 10)

        # record; meanwhile a bad parameter file is refused, a good one changes f_des from this page
        click(page.get_by_role("button", name="Start recording"))
        m = wait_text(page, r"Recording to (\S+\.mcap)\s+([\d.]+) (kB|MB), ([\d.]+) s", 15)
        path = m.group(1)
        wait_text(page, r"Recording to \S+\s+[\d.]+ (kB|MB), [1-9][\d.]* s", 15)  # it grows
        bad = tmp_path / "bad.toml"
        bad.write_text("[setpoints]\nf = 5.0\n\n[gains]\nkp = [0.3, 0.3]\n")
        with page.expect_file_chooser(timeout=15000) as fc:
            click(page.get_by_role("button", name="Load parameters (TOML)"))
        fc.value.set_files(str(bad))
        wait_text(page, re.escape("bad.toml line 5: gains.kp must have 6 numbers"), 15)
        assert re.search(r"f_des 5\.00 N", page.inner_text("body"))  # nothing changed
        good = tmp_path / "good.toml"
        good.write_text("[setpoints]\nCoP_y = 0.0\nf = 6.0\nalpha_z = 0.2\n")
        with page.expect_file_chooser(timeout=15000) as fc:
            click(page.get_by_role("button", name="Load parameters (TOML)"))
        fc.value.set_files(str(good))
        wait_text(page, r"f_des 6\.00 N", 15)
        wait_text(page, r"OK: parameters set \(setpoints\) from good\.toml", 10)
        click(page.get_by_role("button", name="Stop recording"))
        wait_text(page, r"Recorded \S+\.mcap", 15)

        # the visible plot window as CSV
        page.get_by_text("Feature plots").first.click()
        with page.expect_download(timeout=15000) as dl:
            click(page.get_by_role("button", name="Download the visible window (CSV)"))
        rows = list(csv.DictReader(io.StringIO(open(dl.value.path()).read())))
        assert dl.value.suggested_filename.startswith("features-10s-")
        assert len(rows) > 500 and {"t", "CoP_y", "f", "alpha_z", "f_des"} <= set(rows[0])
        assert float(rows[-1]["t"]) - float(rows[0]["t"]) == pytest.approx(10.0, abs=0.05)
        assert float(rows[-1]["f_des"]) == 6.0

        # save the parameters: TOML that loads back with the live values
        with page.expect_download(timeout=15000) as dl:
            click(page.get_by_role("button", name="Save parameters (TOML)"))
        saved = parse_params(open(dl.value.path()).read())
        assert saved["setpoints"]["f"] == 6.0
        assert saved["projection"]["entries"] == [["CoP_y", "y"], ["f", "z"], ["alpha_z", "w_z"]]
        browser.close()

    rec = load_recording(path)
    assert not rec.truncated and rec.duration_s > 1.0
    events = [e["text"] for e in rec.get("/events").msgs]
    assert any(re.match(r"recording started by browser #\d+", e) for e in events), events
    assert any(re.match(r"params by browser #\d+: parameters set \(setpoints\) from good\.toml", e)
               for e in events), events
    assert rec.latest("/control/setpoints", rec.duration_s)["s_des"]["f"] == 6.0
