"""Benchmark: the console streaming to a headless Chromium for DURATION seconds (default 60).

    python -m bench.console_bench [--duration 60] [--floor] [--json out.json] [--screenshot docs/console-edge-servo.png]

Prints (and with --json writes):
- 1 kHz lateness p99 and the share of ticks over 1 ms late, over the newest DURATION s of
  ticks (the control process's timing ring, dumped by the console at exit: TACTILE_TIMING_OUT);
  with ``--floor`` beside it that of a trivial SCHED_FIFO loop (``bench/floor_loop.py``);
- the control process's compute time per tick (``loop.compute_mean_us``: everything it does in
  a period) and of it the control tick's own (``loop.tick_mean_us``, ``ControlLoop.tick``),
  against the headless edge-servo tick measured just before the console starts (``headless``:
  the run's mean, back to back and paced at 1 kHz, ``console.runs.bench.headless_ticks``;
  ``compute_to_headless_tick`` is issue 22's ratio; ``--no-headless`` skips it);
- heatmap frames the browser received per second (a MutationObserver counts every new
  ``src`` of the heatmap <img> in the page);
- latency from a state change to the browser: the Status table shows the epoch time at which
  the control process published the record it displays; a MutationObserver in the page takes
  Date.now() - stamp as soon as the cell's text changed in the DOM (p50 / p95; includes the
  age of the record when the 40 Hz publisher read it), and its stages (``LatencyTrace``);
- CPU share of the console process and of the control process (of one core, /proc);
- scene updates per second received on the websocket, in the same run, by two clients: a
  websocket client that only receives (``ReceiveOnlyClient``: it keeps up by construction) and
  the software-rendered Chromium (its websocket frames, through Playwright). A scene update is
  one websocket message (one batch) carrying at least one 3D-scene message; also counted: the
  scene messages in them and the updates of the tactile image on the pad (per-browser pacing,
  ``panels.pacing``: each browser gets its own rate).
"""
from __future__ import annotations

import argparse
import json
import os
import re
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import msgspec
import numpy as np
import viser
import zstandard
from websockets.sync.client import connect

from bench.browser import ConsoleProcess, launch
from panels.pacing import SILENT_S

TICK = os.sysconf("SC_CLK_TCK")

OBSERVER_JS = r"""() => {
  window.__hm = []; window.__lat = []; window.__dom = [];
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
    if (v !== last) { last = v; const now = Date.now(); window.__lat.push(now - parseFloat(v) * 1000); window.__dom.push([v, now]); }
  };
  new MutationObserver(readCell).observe(document.body, {subtree: true, childList: true, characterData: true});
}"""


# Before the page loads: the main thread's arrival time of every batch from viser's websocket
# worker (it receives and decodes the websocket messages, then posts each batch to the page),
# and the "published (epoch s)" value a batch carries, for the latency's stages.
WORKER_JS = r"""(() => {
  const W = window.Worker;
  window.__main = [];
  const KEY = 'published (epoch s) | ';
  function Hooked(url, opts) {
    const w = new W(url, opts);
    w.addEventListener('message', (ev) => {
      const d = ev.data;
      if (!d || d.type !== 'message_batch') return;
      const t = Date.now();
      for (const m of d.messages) {
        const c = m && m.type === 'GuiUpdateMessage' && m.updates ? m.updates._markdown : undefined;
        if (typeof c === 'string') {
          const k = c.indexOf(KEY);
          if (k >= 0) window.__main.push([c.substr(k + KEY.length, 24).split(' ')[0], t]);
        }
      }
    });
    return w;
  }
  Hooked.prototype = W.prototype;
  window.Worker = Hooked;
})();"""
STAMP_RE = re.compile(r"published \(epoch s\) \| ([0-9.]+) \|.*?record age \| ([0-9]+) ms", re.S)

GUI_TYPES = {"NotificationShowMessage", "NotificationUpdateMessage", "RemoveNotificationMessage",
             "SetGuiPanelLabelMessage", "ResetGuiMessage", "ThemeConfigurationMessage", "RunJavascriptMessage",
             "LocalStorageGetItemRequestMessage", "LocalStorageSetItemMessage", "FileTransferStartDownload",
             "FileTransferPart", "RegisterCommandMessage", "CommandUpdateMessage", "RemoveCommandMessage"}
PAD_IMAGE = "/s/tactile"


class SceneCounter:
    """Counts the scene updates in viser's websocket messages (wire format of viser 1.x:
    uncompressed and compressed lengths, zstd msgpack {"messages": [...]}, binary buffers)."""

    def __init__(self):

        self._z = zstandard.ZstdDecompressor()
        self.lock = __import__("threading").Lock()
        self.counting = False
        self.batches = self.updates = self.messages = self.pad = 0
        self.errors = 0
        self.trace: LatencyTrace | None = None

    def feed(self, data: bytes) -> None:
        if not self.counting or not isinstance(data, (bytes, bytearray)) or len(data) < 16:
            return

        try:
            n_in, n_c = int.from_bytes(data[:8], "little"), int.from_bytes(data[8:16], "little")
            inner = msgspec.msgpack.decode(self._z.decompress(bytes(data[16:16 + n_c]), max_output_size=n_in))
        except Exception:
            self.errors += 1
            return
        msgs = inner.get("messages", ()) if isinstance(inner, dict) else ()
        if self.trace is not None:
            self.trace.batch(msgs, inner.get("timestampSec"), time.monotonic())
        scene = [m for m in msgs if isinstance(m, dict) and not str(m.get("type", "")).startswith("Gui")
                 and m.get("type") not in GUI_TYPES]
        with self.lock:
            self.batches += 1
            if scene:
                self.updates += 1
                self.messages += len(scene)
                if any(m.get("name") == PAD_IMAGE for m in scene):
                    self.pad += 1

    def rates(self, wall: float) -> dict:
        return {"scene_updates_per_s": self.updates / wall, "scene_messages_per_s": self.messages / wall,
                "pad_image_updates_per_s": self.pad / wall, "websocket_messages_per_s": self.batches / wall,
                "undecoded": self.errors}


class LatencyTrace:
    """The stages of the state -> browser latency, per value of the Status table's "published
    (epoch s)" cell (the epoch time at which the control process published the record shown):

    - publish -> console: the record's age when the console built the text (the table's own
      "record age": the 40 Hz publisher's read, the text refresh every 4th cycle);
    - console -> batch: from then until viser serialized the batch carrying it (its
      ``timestampSec``, the console's monotonic clock: viser's window, the threads);
    - batch -> socket: until the Chromium's websocket received it (Playwright's frame event,
      in this process);
    - socket -> page: until the page's main thread got the batch from viser's websocket worker
      (its decode, its pacing of batches, a busy main thread; ``WORKER_JS``);
    - page -> DOM: until the cell's text changed in the DOM (React's render; ``OBSERVER_JS``).

    The clocks: time.time() / Date.now() (the system's) and time.monotonic() / perf_counter()
    (Linux CLOCK_MONOTONIC, the same in every process), related by one offset taken here."""

    STAGES = ("publish -> console", "console -> batch", "batch -> socket", "socket -> page", "page -> DOM")

    def __init__(self):
        self.offset = time.time() - time.monotonic()
        self.sent: dict[str, tuple[float, float, float]] = {}  # value -> (age s, batch t, socket t)

    def batch(self, msgs, stamp, t_socket: float) -> None:
        for m in msgs:
            c = m.get("updates", {}).get("_markdown") if isinstance(m, dict) and m.get("type") == "GuiUpdateMessage" else None
            if isinstance(c, str) and "published (epoch s)" in c:
                hit = STAMP_RE.search(c)
                if hit and hit.group(1) not in self.sent:
                    self.sent[hit.group(1)] = (float(hit.group(2)) * 1e-3, float(stamp or "nan"), t_socket)

    def stages(self, main: list, dom: list) -> dict:
        """Per stage p50 / p95 / max in ms over the values seen at every stage."""
        at_main = {v: t * 1e-3 - self.offset for v, t in main}
        rows = []
        for v, t in dom:
            if v in self.sent and v in at_main:
                age, t_batch, t_sock = self.sent[v]
                t_pub = float(v) - self.offset
                t_dom = t * 1e-3 - self.offset
                rows.append([age, t_batch - (t_pub + age), t_sock - t_batch, at_main[v] - t_sock, t_dom - at_main[v],
                             t_dom - t_pub])
        if not rows:
            return {}
        a = np.array(rows) * 1e3
        out = {name: {"p50": float(np.percentile(a[:, i], 50)), "p95": float(np.percentile(a[:, i], 95)),
                      "max": float(a[:, i].max()), "mean": float(a[:, i].mean())}
               for i, name in enumerate(self.STAGES + ("total",))}
        out["samples"] = len(rows)
        return out


class ReceiveOnlyClient:
    """A websocket client of the console that only receives (it never answers the pacing
    probes, never renders): every message is read at once and counted."""

    def __init__(self, url: str, counter: SceneCounter):


        self.url = url.replace("http://", "ws://")
        self.counter = counter
        self.proto = f"viser-v{viser.__version__}"
        self.stop = threading.Event()
        self.thread = threading.Thread(target=self._run, daemon=True)
        self.connected = threading.Event()
        self.thread.start()

    def _run(self) -> None:


        with connect(self.url, subprotocols=[self.proto], max_size=None, open_timeout=60) as ws:
            # viser counts a client as connected (and the console builds its panels and scene)
            # once it reported its camera: one message, then it only receives
            ws.send(msgspec.msgpack.encode({
                "type": "ViewerCameraMessage", "wxyz": [1.0, 0.0, 0.0, 0.0], "position": [1.4, -1.1, 0.9],
                "fov": 1.0, "near": 0.01, "far": 100.0, "image_height": 600, "image_width": 800,
                "look_at": [0.45, 0.0, 0.3], "up_direction": [0.0, 0.0, 1.0]}))
            self.connected.set()
            while not self.stop.is_set():
                try:
                    data = ws.recv(timeout=0.5)
                except TimeoutError:
                    continue
                except Exception:
                    return
                self.counter.feed(data)

    def close(self) -> None:
        self.stop.set()
        self.thread.join(5)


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


def _toggle_plots(page) -> None:
    """Click the Feature plots folder header (it toggles), then let the page settle."""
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
    ap.add_argument("--floor", action="store_true",
                    help="run a trivial SCHED_FIFO 1 kHz loop beside the console while measuring (bench/floor_loop.py): "
                         "the machine's floor for ticks over 1 ms late")
    ap.add_argument("--no-headless", action="store_true",
                    help="skip the headless edge-servo tick measured before the console starts (issue 22's ratio)")
    ap.add_argument("--fold-plots", action="store_true",
                    help="measure with the Feature plots folder folded (default: the layout of a first load, charts open)")
    a = ap.parse_args(argv)

    from playwright.sync_api import sync_playwright  # lazy: Playwright is a test/bench extra, loaded only to drive the browser

    headless = None
    if not a.no_headless:  # the same machine, the minute before: issue 22's ratio is taken in one run
        from console.cli import backend_factory  # lazy: the plant and its numba kernels, only with the headless tick
        from console.runs.bench import headless_ticks  # lazy: likewise
        headless = headless_ticks(backend_factory("sim"))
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
            chromium = SceneCounter()
            trace = LatencyTrace()
            page.on("websocket", lambda ws: ws.on("framereceived", chromium.feed))
            page.add_init_script(WORKER_JS)
            page.goto(con.url)
            page.get_by_text("You hold the control lock").wait_for(timeout=60000)
            page.get_by_text(re.compile("phase: servo")).first.wait_for(timeout=60000)
            fast = SceneCounter()
            receiver = ReceiveOnlyClient(con.url, fast)
            receiver.connected.wait(60)
            t_conn = time.monotonic()
            page.wait_for_timeout(10000)  # ~10 s of servoing
            # the receiver never answers a pacing probe: after SILENT_S it gets the full rate

            page.wait_for_timeout(max(0.0, SILENT_S + 3.0 - (time.monotonic() - t_conn)) * 1000)
            if a.fold_plots:
                _toggle_plots(page)
            page.set_viewport_size({"width": a.width, "height": a.height})
            page.wait_for_timeout(1000)
            page.evaluate(OBSERVER_JS)
            page.evaluate("window.__main = []")
            chromium.trace = trace
            fast.counting = chromium.counting = True
            floor = None
            if a.floor:
                floor_path = timing_path.with_name("floor.json")
                floor = subprocess.Popen([sys.executable, "-m", "bench.floor_loop", "--duration", str(a.duration),
                                          "--json", str(floor_path)], cwd=Path(__file__).resolve().parent.parent)
            c0 = _cpu_s(con.proc.pid)
            k0 = {k: _cpu_s(k) for k in kids}
            w0 = time.monotonic()
            page.wait_for_timeout(a.duration * 1000)
            wall = time.monotonic() - w0
            if floor is not None:
                try:
                    floor.wait(30)
                    res["floor_loop"] = json.loads(floor_path.read_text())
                except (subprocess.TimeoutExpired, OSError, ValueError):
                    floor.kill()
            fast.counting = chromium.counting = False
            res["receive_only_client"] = fast.rates(wall)
            res["chromium"] = chromium.rates(wall)
            res["chromium_view_panel"] = re.findall(r"3D: [^\n]*", page.inner_text("body"))
            receiver.close()
            c1 = _cpu_s(con.proc.pid)
            k1 = {k: _cpu_s(k) for k in kids if Path(f"/proc/{k}").exists()}
            hm = page.evaluate("window.__hm")
            lat = np.array(page.evaluate("window.__lat"), dtype=float)
            res["latency_stages_ms"] = trace.stages(page.evaluate("window.__main"), page.evaluate("window.__dom")[2:])
            if a.screenshot:  # after the measurement, with the plots shown
                page.set_viewport_size({"width": 1400, "height": 950})
                if a.fold_plots:
                    _toggle_plots(page)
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
    if headless is not None:
        res["headless"] = headless
        comp = lp.get("compute_mean_us", float("nan"))
        res["compute_to_headless_tick"] = comp / headless["run_tick_mean_us"]
        res["compute_to_paced_headless_tick"] = comp / headless["paced_tick_mean_us"]
    lines = [
        f"console streaming to headless Chromium for {a.duration:.0f} s ({'plots folded' if a.fold_plots else 'first-load layout, charts open'})",
        f"1 kHz lateness p99            {lp.get('late_p99_ms', float('nan')):.3f} ms   (target <= 0.2 ms)",
        f"ticks over 1 ms late          {100 * lp.get('over_1ms_share', float('nan')):.3f} %  "
        f"({lp.get('over_1ms', '?')} of {lp.get('ticks', '?')}; target < 0.1 %)",
        f"  lateness p99.9 / max        {lp.get('late_p999_ms', float('nan')):.3f} / {lp.get('late_max_ms', float('nan')):.2f} ms;"
        f" tick compute mean {lp.get('compute_mean_us', float('nan')):.0f} us"
        f" (of it the control tick {lp.get('tick_mean_us', float('nan')):.0f} us, the process's own work"
        f" {lp.get('compute_mean_us', float('nan')) - lp.get('tick_mean_us', float('nan')):.0f} us)",
        f"heatmap frames in the browser {res.get('heatmap_fps_in_browser', float('nan')):.1f} /s  (target >= 30)",
    ]
    if headless is not None:
        lines.insert(4, f"  against the headless edge-servo tick measured just before: "
                        f"{res['compute_to_headless_tick']:.2f}x its {headless['run_tick_mean_us']:.0f} us (target <= 2.5x; "
                        f"back to back {headless['tick_mean_us']:.0f} us), "
                        f"{res['compute_to_paced_headless_tick']:.2f}x the same tick paced at 1 kHz "
                        f"({headless['paced_tick_mean_us']:.0f} us)")
    fl = res.get("floor_loop")
    if fl:
        lines.insert(3, f"  the machine's floor: a trivial SCHED_FIFO loop beside it {100 * fl['over_1ms_share']:.3f} % "
                        f"over 1 ms late ({fl['over_1ms']} of {fl['ticks']}; {fl['scheduling']})")
    for key, who in (("receive_only_client", "receive-only websocket client"), ("chromium", "software-rendered Chromium")):
        r = res.get(key)
        if r:
            lines.append(f"scene updates to the {who}: {r['scene_updates_per_s']:.1f} /s "
                         f"({r['scene_messages_per_s']:.0f} scene messages/s, tactile image on the pad "
                         f"{r['pad_image_updates_per_s']:.1f} /s)")
    if res.get("chromium_view_panel"):
        lines.append(f"  the Chromium's View panel: {res['chromium_view_panel'][0]}")
    L = res.get("state_to_browser_latency_ms")
    if L:
        lines.append(f"state -> browser latency      p50 {L['p50']:.0f} ms, p95 {L['p95']:.0f} ms, max {L['max']:.0f} ms"
                     "  (target <= 100 ms)")
    st = res.get("latency_stages_ms") or {}
    if st:
        lines.append(f"  its stages ({st['samples']} values seen at every stage), ms: p50 / p95 / max")
        for name in LatencyTrace.STAGES + ("total",):
            v = st[name]
            lines.append(f"    {name:20s} {v['p50']:6.1f} / {v['p95']:6.1f} / {v['max']:6.1f}")
    lines.append(f"console CPU share             {100 * res.get('console_cpu_share', float('nan')):.0f} % of one core"
                 f" (control process {100 * res.get('control_cpu_share', float('nan')):.0f} %)")
    print("\n".join(lines))
    if a.json:
        a.json.write_text(json.dumps(res, indent=2))
    return 0 if code == 0 else 1


if __name__ == "__main__":
    sys.exit(main())
