"""The heatmap's raw cells and Gaussian image, and a second layout, in headless Chromium
(issue 10, Gaussian tactile images; panels/heatmap.py, docs/method.md §7).

- ``gaussian-barycenter`` on the WTS-0614: the heatmap starts on the raw 6 x 14 cells; the
  operator picks "Gaussian image" in the Heatmap dropdown; the caption says so, the S_x, S_y,
  S_m line (computed in the console process from the published frame) appears and changes, the
  image keeps changing; once the barycentre servo runs, the console's S_y agrees with the
  loop's (the status line's CoP_y, which that phase servos as S_y) and sits near its target 0;
  the 0.5 mm pixel size is picked and the caption follows.
- ``gaussian-barycenter --set layout=tekscan-4x4``: the heatmap is captioned "Tekscan 4 x 4,
  17 x 17 mm" and its picture is square (17 x 17 mm drawn at one scale), not the WTS-0614's
  6 x 14 strip.

Every wait is on what the page shows, every input repeated until the page shows its effect
(the pattern of tests/test_console_browser.py).
"""
from __future__ import annotations

import re
import time

import pytest

pytest.importorskip("playwright.sync_api")
from playwright.sync_api import sync_playwright  # noqa: E402

from bench.browser import CHROMIUM, ConsoleProcess, launch  # noqa: E402
from tests.test_console_browser import (WAIT_S, Pages, body, click, labelled_input, until,  # noqa: E402
                                        wait_text)

pytestmark = [pytest.mark.slow, pytest.mark.browser]

S_RE = re.compile(r"S_x = ([-+][\d.]+) mm, S_y = ([-+][\d.]+) mm, S_m = (\d+) \(Gaussian image, ([\d.]+) mm pixels\)")
COP_Y_RE = re.compile(r"CoP_y = ([-+][\d.]+) mm")
BAR_W, LABEL_H = 64, 22  # panels/heatmap.py: the colour bar's width and the label row under the pad


def _console(*args: str):
    import os

    if not os.path.exists(CHROMIUM):
        pytest.skip(f"no Chromium at {CHROMIUM}")
    return ConsoleProcess(task="gaussian-barycenter", args=args, env={"TACTILE_HEARTBEAT_TIMEOUT_S": "30"})


def heatmap(page) -> dict:
    """The heatmap's caption, the src of its image and the image's size in pixels."""
    return page.evaluate("""() => {
        const lab = [...document.querySelectorAll('p,div,span')].find(e => e.textContent.startsWith('Tactile image') && e.children.length === 0);
        const box = lab && lab.parentElement;
        const img = box && box.querySelector('img');
        return {caption: lab ? lab.textContent : '', src: img ? img.src : '',
                w: img ? img.naturalWidth : 0, h: img ? img.naturalHeight : 0};
    }""")


def choose(page, label: str, option: str, confirm: re.Pattern | str) -> None:
    """Pick ``option`` in the dropdown ``label``, repeated until the page shows ``confirm``."""
    def act() -> None:
        page.locator("label", has_text=label).first.scroll_into_view_if_needed()
        click(labelled_input(page, label), 3000)
        click(page.get_by_role("option", name=option, exact=True).first, 5000)

    rx = re.compile(confirm) if isinstance(confirm, str) else confirm
    until(page, lambda: rx.search(body(page)) is not None or rx.search(heatmap(page)["caption"]) is not None,
          WAIT_S, f"{option!r} in {label!r} was not taken", act=act)


def test_heatmap_switches_to_the_gaussian_image():
    console = _console()
    pages = Pages(console)
    try:
        with sync_playwright() as p, pages.explained():
            browser = launch(p)
            page = pages.open(browser)
            wait_text(page, "You hold the control lock")
            until(page, lambda: heatmap(page)["caption"] == "Tactile image (6 x 14, N per cell)", WAIT_S,
                  "the raw 6 x 14 heatmap is not the default")
            assert S_RE.search(body(page)) is None  # no Gaussian line while the raw cells show
            wait_text(page, r"phase: \w+ \((teach|barycentre)\)")  # in contact: the image has a barycentre

            choose(page, "Heatmap", "Gaussian image", S_RE)
            until(page, lambda: heatmap(page)["caption"].startswith("Tactile image (Gaussian image, 6 x 14, 2.5 mm"),
                  WAIT_S, "the caption does not name the Gaussian image")
            # the image and the barycentre line change with the frames
            srcs: set[str] = set()
            sy: set[str] = set()

            def changing() -> bool:
                srcs.add(heatmap(page)["src"])
                m = S_RE.search(body(page))
                if m and int(m.group(3)) > 0:
                    sy.add(m.group(2))
                return len(srcs - {""}) >= 3 and len(sy) >= 2

            until(page, changing, WAIT_S, "the Gaussian image or its S_y did not change")

            # the barycentre servo: the console's S_y (its own image of the published frame) is
            # the loop's (CoP_y carries S_y in that phase), at the target 0
            wait_text(page, r"phase: servo \(barycentre\)")
            seen: list[tuple[float, float]] = []

            def agrees() -> bool:
                text = body(page)
                m, c = S_RE.search(text), COP_Y_RE.search(text)
                if not (m and c):
                    return False
                s_y, cop_y = float(m.group(2)), float(c.group(1))
                seen.append((s_y, cop_y))
                return abs(s_y) < 1.0 and abs(s_y - cop_y) < 0.5

            until(page, agrees, WAIT_S, f"S_y did not settle near 0 beside the loop's (S_y, CoP_y) {seen[-5:]}")

            choose(page, "Gaussian pixel", "0.5 mm", re.compile(r"\(Gaussian image, 0\.5 mm pixels\)"))
            until(page, lambda: "0.5 mm pixels" in heatmap(page)["caption"], WAIT_S,
                  "the caption does not follow the pixel size")
            choose(page, "Heatmap", "Raw cells", re.compile(r"^Tactile image \(6 x 14, N per cell\)$"))
            until(page, lambda: S_RE.search(body(page)) is None, WAIT_S, "the Gaussian line stays with the raw cells")
            browser.close()
    finally:
        code = console.stop()
    assert code == 0, f"console exit code {code}:\n{console.output()[-3000:]}"


def test_tekscan_layout_is_drawn_4_by_4():
    console = _console("--set", "layout=tekscan-4x4")
    pages = Pages(console)
    try:
        with sync_playwright() as p, pages.explained():
            browser = launch(p)
            page = pages.open(browser)
            wait_text(page, "You hold the control lock")
            want = "Tactile image (Tekscan 4 x 4, 17 x 17 mm, N per cell)"
            until(page, lambda: heatmap(page)["caption"] == want, WAIT_S, f"no heatmap captioned {want!r}")
            srcs: set[str] = set()
            until(page, lambda: srcs.add(heatmap(page)["src"]) or len(srcs - {""}) >= 3, WAIT_S,
                  "the Tekscan heatmap did not change")
            t_end = time.monotonic() + WAIT_S
            while True:  # the picture of a 17 x 17 mm pad is square (the WTS-0614's 336 x 144 px)
                hm = heatmap(page)
                if hm["w"] and hm["caption"] == want:
                    break
                assert time.monotonic() < t_end, f"the heatmap image did not load: {hm}"
                page.wait_for_timeout(200)
            pad_w, pad_h = hm["w"] - BAR_W, hm["h"] - LABEL_H
            assert pad_w == pad_h and pad_w % 4 == 0, hm
            # and its Gaussian image is the Tekscan's, too
            choose(page, "Heatmap", "Gaussian image", S_RE)
            until(page, lambda: heatmap(page)["caption"].startswith("Tactile image (Gaussian image, Tekscan 4 x 4"),
                  WAIT_S, "the Gaussian image is not the Tekscan's")
            browser.close()
    finally:
        code = console.stop()
    assert code == 0, f"console exit code {code}:\n{console.output()[-3000:]}"
