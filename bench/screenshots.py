"""Screenshots of the console for docs/, and a tour of every task that counts the browser's
console errors:

    python -m bench.screenshots [--out docs] [--tasks edge-servo,tray-balance] [--no-teach]

Starts the console on the edge-servo task and opens it in the headless Chromium of the tests
(``bench/browser.py``), then

- the teaching views: steps f_des from 5 to 7 N so the charts and the step table have a step,
  and saves docs/teach-closeup.png, docs/teach-law.png and docs/teach-plots.png;
- the tour: loads every task from the Task panel (dropdown, "Load task", as an operator would)
  and saves its first view, with the camera the task chose (``Experiment``), as
  docs/screenshots/task-NAME.jpg; then the law panel (docs/screenshots/law.jpg) and the
  bring-up panel (docs/screenshots/bringup.jpg).

Every error the page logs in its console (and every uncaught page error) is printed with the
step it happened in; the exit code is 1 if there was any, or if a task did not load.
"""
from __future__ import annotations

import argparse
import re
import sys
import time
from pathlib import Path

from bench.browser import ConsoleProcess, launch
from console.tasks.presets import load_preset, preset_names

VIEWPORT = {"width": 1400, "height": 950}
LOAD_S = 90.0  # a task load rebuilds the plant in the control process; a loaded machine is slow
SETTLE_MS = 5000  # after a load: the start move under way, the 3D view drawn


def _close_notes(page) -> None:
    """Close the notifications (viser's "Software WebGL rendering detected"...) before a shot."""
    for b in page.locator(".mantine-Notification-closeButton").all():
        try:
            b.click(timeout=2000)
        except Exception:
            pass


def _panel_shot(page, heading: str, path: Path, target: str | None = None, **kw) -> None:
    """Scroll the control panel so that ``heading`` (or the element ``target``, a CSS selector)
    is at its top, then take the page."""
    el = page.locator(target).first if target else page.get_by_text(heading, exact=True).first
    el.scroll_into_view_if_needed()
    el.evaluate("e => e.scrollIntoView({block: 'start'})")
    _close_notes(page)
    page.wait_for_timeout(1500)
    page.screenshot(path=str(path), **kw)
    print(f"screenshot: {path}", flush=True)


def _choose(page, label: str, option: str) -> None:
    """Pick ``option`` in the viser dropdown labelled ``label``."""
    lab = page.locator("label", has_text=label).first
    lab.scroll_into_view_if_needed()
    page.locator(f'[id="{lab.get_attribute("for")}"]').click()
    page.get_by_role("option", name=option, exact=True).first.click(timeout=10_000)


def _body(page) -> str:
    try:
        return page.inner_text("body", timeout=30_000)
    except Exception:
        return ""


def _wait(page, pattern: str, timeout_s: float) -> bool:
    rx = re.compile(pattern)
    t_end = time.monotonic() + timeout_s
    while time.monotonic() < t_end:
        if rx.search(_body(page)):
            return True
        page.wait_for_timeout(250)
    return False


def load_task(page, name: str) -> bool:
    """Choose ``name`` in the Task panel and press "Load task", again until the page shows
    the task running (its title and the Estimates panel's "task NAME: N frames")."""
    title = re.escape(load_preset(name).title)
    shown = rf"(Parameters of {re.escape(name)}|{re.escape(name)}: no parameters)"
    for _ in range(4):  # a busy software-rendered page may drop a click
        try:
            _choose(page, "Task preset", name)
        except Exception:
            page.keyboard.press("Escape")
            continue
        if not _wait(page, shown, 15):
            continue
        page.get_by_role("button", name="Load task").click()
        if _wait(page, rf"task {re.escape(name)}: \d+ frames", LOAD_S) and _wait(page, title, 10):
            return True
    return False


def teach_shots(page, out: Path) -> None:
    """The close-up, law and plots views of edge-servo after an f_des step 5 -> 7 N."""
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
    _close_notes(page)
    page.screenshot(path=str(out / "teach-closeup.png"))
    print(f"screenshot: {out / 'teach-closeup.png'}")
    _panel_shot(page, "Control law: P, J_inv and the chain", out / "teach-law.png")
    _panel_shot(page, "Feature plots", out / "teach-plots.png")


def tour(page, names: list[str], out: Path, step: list[str]) -> list[str]:
    """Every task's first view, then the law and bring-up panels; the tasks that did not load."""
    shots = out / "screenshots"
    shots.mkdir(parents=True, exist_ok=True)
    failed = []
    for name in names:
        step[0] = f"loading {name}"
        if not load_task(page, name):
            print(f"tour: {name} did not load", flush=True)
            failed.append(name)
            continue
        page.wait_for_timeout(SETTLE_MS)
        top = page.get_by_text("You hold the control lock").first
        top.evaluate("e => e.scrollIntoView({block: 'start'})")
        _close_notes(page)
        path = shots / f"task-{name}.jpg"
        page.screenshot(path=str(path), type="jpeg", quality=80)
        print(f"screenshot: {path}", flush=True)
    step[0] = "law panel"
    _panel_shot(page, "", shots / "law.jpg", target="table:has(td[data-p])", type="jpeg", quality=85)
    step[0] = "bring-up panel"
    page.get_by_text("Bring-up", exact=True).first.click()
    _panel_shot(page, "Bring-up", shots / "bringup.jpg", type="jpeg", quality=85)
    return failed


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", type=Path, default=Path("docs"))
    ap.add_argument("--tasks", default="", help="comma-separated task names for the tour (default: every task)")
    ap.add_argument("--no-teach", action="store_true", help="skip the teaching views (teach-*.png)")
    ap.add_argument("--no-tour", action="store_true", help="skip the tour of the tasks")
    a = ap.parse_args(argv)
    names = [n.strip() for n in a.tasks.split(",") if n.strip()] or preset_names()
    unknown = sorted(set(names) - set(preset_names()))
    if unknown:
        print(f"bench.screenshots: error: unknown task(s) {', '.join(unknown)}; valid: {', '.join(preset_names())}",
              file=sys.stderr)
        return 2

    from playwright.sync_api import sync_playwright  # lazy: a test dependency; --help works without it

    a.out.mkdir(parents=True, exist_ok=True)
    errors: list[str] = []
    step = ["first load"]
    failed: list[str] = []
    con = ConsoleProcess(env={"TACTILE_HEARTBEAT_TIMEOUT_S": "30"})
    try:
        with sync_playwright() as p:
            browser = launch(p)
            page = browser.new_page(viewport=VIEWPORT)
            page.set_default_timeout(120_000)
            page.on("console", lambda m: errors.append(f"[{step[0]}] {m.text}") if m.type == "error" else None)
            page.on("pageerror", lambda e: errors.append(f"[{step[0]}] uncaught: {e}"))
            page.goto(con.url)
            page.get_by_text("You hold the control lock").wait_for(timeout=120_000)
            page.get_by_text(re.compile("phase: servo")).first.wait_for(timeout=120_000)
            page.wait_for_timeout(3000)
            if not a.no_teach:
                step[0] = "teaching views"
                teach_shots(page, a.out)
            if not a.no_tour:
                failed = tour(page, names, a.out, step)
            browser.close()
    finally:
        code = con.stop()
    for e in errors:
        print(f"browser console error: {e}")
    print(f"bench.screenshots: {len(errors)} browser console error(s); "
          + (f"tasks that did not load: {', '.join(failed)}" if failed else "every task loaded"))
    return 0 if code == 0 and not errors and not failed else 1


if __name__ == "__main__":
    sys.exit(main())
