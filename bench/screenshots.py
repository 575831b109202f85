"""Screenshots of the teaching views for docs/ (the close-up with the tactile image on the pad,
the control-law panel with the P grid, the feature charts with a step response):

    python -m bench.screenshots [--out docs]

Starts the console on the edge-servo task, opens it in the headless Chromium of the tests
(``bench/browser.py``), steps f_des from 5 to 7 N so the charts and the step table have a step,
and saves docs/teach-closeup.png, docs/teach-law.png and docs/teach-plots.png.
"""
from __future__ import annotations

import argparse
import re
import sys
from pathlib import Path

from bench.browser import ConsoleProcess, launch


def _panel_shot(page, heading: str, path: Path, height: int = 950) -> None:
    """Scroll the control panel so that ``heading`` is at its top, then take the page."""
    page.get_by_text(heading, exact=True).first.scroll_into_view_if_needed()
    page.evaluate("""(h) => { const e = [...document.querySelectorAll('*')].find(x => x.textContent.trim() === h
                       && x.children.length === 0); if (e) e.scrollIntoView({block: 'start'}); }""", heading)
    page.wait_for_timeout(1500)
    page.screenshot(path=str(path))
    print(f"screenshot: {path}")


def _choose(page, label: str, option: str) -> None:
    """Pick ``option`` in the viser dropdown labelled ``label``."""
    lab = page.locator("label", has_text=label).first
    page.locator(f'[id="{lab.get_attribute("for")}"]').click()
    page.get_by_role("option", name=option, exact=True).click()


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", type=Path, default=Path("docs"))
    a = ap.parse_args(argv)
    from playwright.sync_api import sync_playwright  # lazy: Playwright is a test/bench extra, loaded only to drive the browser

    a.out.mkdir(parents=True, exist_ok=True)
    con = ConsoleProcess(env={"TACTILE_HEARTBEAT_TIMEOUT_S": "30"})
    try:
        with sync_playwright() as p:
            browser = launch(p)
            page = browser.new_page(viewport={"width": 1400, "height": 950})
            page.set_default_timeout(120_000)
            page.goto(con.url)
            page.get_by_text("You hold the control lock").wait_for(timeout=120_000)
            page.get_by_text(re.compile("phase: servo")).first.wait_for(timeout=120_000)
            page.wait_for_timeout(3000)
            # f_des 5 -> 7 N: a step for the charts and the step-response table
            for _ in range(6):  # a busy software-rendered page may drop the input: again until shown
                lab = page.locator("label", has_text="f [N]").first
                box = page.locator(f'[id="{lab.get_attribute("for")}"]').locator("xpath=..").locator("input").last
                try:
                    box.click(timeout=10_000)
                    box.press("Control+a")
                    box.press_sequentially("7", delay=50)
                    box.press("Enter")
                    page.get_by_text("f_des 7.00 N").first.wait_for(timeout=15_000)
                    break
                except Exception:
                    continue
            try:
                page.get_by_text(re.compile(r"f: step \+?[\d.]+ -> \+7\.000 N: rise")).first.wait_for(timeout=120_000)
            except Exception:
                print("the step was not measured in time; screenshots without it")
            page.get_by_role("button", name="Contact close-up").click()
            _choose(page, "Plot drawing", "charts")
            page.wait_for_timeout(6000)
            page.screenshot(path=str(a.out / "teach-closeup.png"))
            print(f"screenshot: {a.out / 'teach-closeup.png'}")
            _panel_shot(page, "Control law: P, J_inv and the chain", a.out / "teach-law.png")
            _panel_shot(page, "Feature plots", a.out / "teach-plots.png")
            browser.close()
    finally:
        code = con.stop()
    return 0 if code == 0 else 1


if __name__ == "__main__":
    sys.exit(main())
