"""Benchmark: the console streaming to a headless Chromium for DURATION seconds (default 60).

    python -m bench.console_bench [--duration 60] [--screenshot docs/console-edge-servo.png]

Prints (and with --json writes):
- 1 kHz lateness p99 and the share of ticks over 1 ms late, over the newest DURATION s of
  ticks (the control process's timing ring, dumped by the console at exit: TACTILE_TIMING_OUT);
- heatmap frames the browser received per second (a MutationObserver counts every new
  ``src`` of the heatmap <img> in the page);
- latency from a state change to the browser: the Status table shows the epoch time at which
  the control process published the record it displays; a MutationObserver in the page takes
  Date.now() - stamp as soon as the cell's text changed in the DOM (p50 / p95; includes the
  age of the record when the 40 Hz publisher read it);
- CPU share of the console process and of the control process (of one core, /proc).
"""
from __future__ import annotations

import argparse
import json
import os
import re
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from bench.browser import ConsoleProcess, launch

TICK = os.sysconf("SC_CLK_TCK")

OBSERVER_JS = r"""() => {
  window.__hm = []; window.__lat = [];
  let lastSrc = '';
  let img = null;
  const findImg = () => {
    if (img && document.body.contains(img)) return img;
    const lab = [...document.querySelectorAll('p,div,span')].find(e => e.textContent.startsWith('Tactile image') && e.children.length === 0);
    img = lab && lab.parentElement ? lab.parentElement.querySelector('img') : null;
    return img;
  };
  const obs = new MutationObserver(() => {
    findImg();
    if (img && img.src !== lastSrc) { lastSrc = img.src; window.__hm.push(performance.now()); }
  });
  obs.observe(document.body, {subtree: true, attributes: true, attributeFilter: ['src'], childList: true});
  // Latency: a MutationObserver (it runs right after the DOM changed, no polling) reads the
  // "published (epoch s)" cell of the Status table whenever the page mutates.
  let cell = null, last = '';
  const readCell = () => {
    if (!cell || !document.body.contains(cell)) {
      const td = [...document.querySelectorAll('td')].find(e => e.textContent.trim() === 'published (epoch s)');
      cell = td ? td.nextElementSibling : null;
    }
    if (!cell) return;
    const v = cell.textContent.trim();
    if (v !== last) { last = v; window.__lat.push(Date.now() - parseFloat(v) * 1000); }
  };
  new MutationObserver(readCell).observe(document.body, {subtree: true, childList: true, characterData: true});
}"""


def _cpu_s(pid: int) -> float:
    f = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(f[11]) + int(f[12])) / TICK  # utime + stime


def _children(pid: int) -> list[int]:
    out = []
    for t in Path(f"/proc/{pid}/task").iterdir():
        try:
            out += [int(x) for x in (t / "children").read_text().split()]
        except OSError:
            pass
    return out


def _open_plots(page) -> None:
    """Click the Feature plots folder header (it toggles), then let the plots fill."""
    try:
        page.get_by_text("Feature plots").first.click(timeout=5000)
        page.wait_for_timeout(3000)
    except Exception:
        pass


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--duration", type=float, default=60.0)
    ap.add_argument("--screenshot", type=Path, help="save a screenshot of the console here after 10 s")
    ap.add_argument("--json", type=Path, help="write the figures as JSON")
    ap.add_argument("--width", type=int, default=800, help="browser window while measuring (software WebGL)")
    ap.add_argument("--height", type=int, default=600)
    ap.add_argument("--plots-open", action="store_true",
                    help="measure with the Feature plots folder open (default: the layout of a first load, plots folded)")
    a = ap.parse_args(argv)

    from playwright.sync_api import sync_playwright

    timing_path = Path(tempfile.mkdtemp()) / "timing.json"
    os.environ["TACTILE_TIMING_OUT"] = str(timing_path)
    os.environ["TACTILE_TIMING_TICKS"] = str(int(a.duration * 1000))
    con = ConsoleProcess()
    res: dict = {"duration_s": a.duration, "viewport": [a.width, a.height]}
    try:
        kids = _children(con.proc.pid)
        with sync_playwright() as p:
            browser = launch(p)
            page = browser.new_page(viewport={"width": 1400, "height": 950})
            page.goto(con.url)
            page.get_by_text("You hold the control lock").wait_for(timeout=60000)
            page.get_by_text(re.compile("phase: servo")).first.wait_for(timeout=60000)
            page.wait_for_timeout(10000)  # ~10 s of servoing
            if a.plots_open:
                _open_plots(page)
            page.set_viewport_size({"width": a.width, "height": a.height})
            page.wait_for_timeout(1000)
            page.evaluate(OBSERVER_JS)
            c0 = _cpu_s(con.proc.pid)
            k0 = {k: _cpu_s(k) for k in kids}
            w0 = time.monotonic()
            page.wait_for_timeout(a.duration * 1000)
            wall = time.monotonic() - w0
            c1 = _cpu_s(con.proc.pid)
            k1 = {k: _cpu_s(k) for k in kids if Path(f"/proc/{k}").exists()}
            hm = page.evaluate("window.__hm")
            lat = np.array(page.evaluate("window.__lat"), dtype=float)
            if a.screenshot:  # after the measurement, with the plots shown
                page.set_viewport_size({"width": 1400, "height": 950})
                if not a.plots_open:
                    _open_plots(page)
                a.screenshot.parent.mkdir(parents=True, exist_ok=True)
                page.screenshot(path=str(a.screenshot))
                print(f"screenshot: {a.screenshot}")
            browser.close()
        res["heatmap_fps_in_browser"] = len(hm) / wall
        if lat.size:
            lat = lat[2:]  # the first samples predate the observer
            res["state_to_browser_latency_ms"] = {"p50": float(np.percentile(lat, 50)),
                                                  "p95": float(np.percentile(lat, 95)),
                                                  "max": float(lat.max()), "samples": int(lat.size)}
        res["console_cpu_share"] = (c1 - c0) / wall
        res["control_cpu_share"] = sum(k1.get(k, k0[k]) - k0[k] for k in k0) / wall
    finally:
        code = con.stop()
    if timing_path.exists():
        res["loop"] = json.loads(timing_path.read_text())
    res["console_exit_code"] = code
    lp = res.get("loop", {})
    lines = [
        f"console streaming to headless Chromium for {a.duration:.0f} s ({'plots open' if a.plots_open else 'first-load layout, plots folded'})",
        f"1 kHz lateness p99            {lp.get('late_p99_ms', float('nan')):.3f} ms   (target <= 0.2 ms)",
        f"ticks over 1 ms late          {100 * lp.get('over_1ms_share', float('nan')):.3f} %  "
        f"({lp.get('over_1ms', '?')} of {lp.get('ticks', '?')}; target < 0.1 %)",
        f"  lateness p99.9 / max        {lp.get('late_p999_ms', float('nan')):.3f} / {lp.get('late_max_ms', float('nan')):.2f} ms;"
        f" tick compute mean {lp.get('compute_mean_us', float('nan')):.0f} us",
        f"heatmap frames in the browser {res.get('heatmap_fps_in_browser', float('nan')):.1f} /s  (target >= 30)",
    ]
    L = res.get("state_to_browser_latency_ms")
    if L:
        lines.append(f"state -> browser latency      p50 {L['p50']:.0f} ms, p95 {L['p95']:.0f} ms, max {L['max']:.0f} ms"
                     "  (target <= 100 ms)")
    lines.append(f"console CPU share             {100 * res.get('console_cpu_share', float('nan')):.0f} % of one core"
                 f" (control process {100 * res.get('control_cpu_share', float('nan')):.0f} %)")
    print("\n".join(lines))
    if a.json:
        a.json.write_text(json.dumps(res, indent=2))
    return 0 if code == 0 else 1


if __name__ == "__main__":
    sys.exit(main())
