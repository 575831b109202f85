"""Benchmark: what recording at full rate costs the 1 kHz control process (docs/performance.md).

    python -m bench.record_bench [--duration 240] [--window 1] [--foxglove] [--json out.json]
    python -m bench.record_bench --micro      # per-record costs: headless hook, tick, conversion

This process is the console process (viser server, the ``Console`` with its publisher and
recorder tap, ``panels/server.py``) over a real control process (spawned as ``serve`` does).
After a warm-up it alternates windows of ``--window`` seconds (default 1 s, so that the
background load of a shared machine falls alike on both) with recording off and on: one MCAP
file (``Console.start_recording``: every record at 250 Hz, every tactile frame) whose sink is
attached to the recorder tap in the on windows and detached in the off windows, in the same
run; each window's per-tick lateness comes from the control process's timing ring. Prints the lateness p99 (and p99.9, max, ticks over 1 ms late) pooled
over the off windows and over the on windows, the per-window p99s, the console process's CPU
share in each condition and the recording's data rate. ``--foxglove`` also streams to the
Foxglove bridge (no client connected) in the on windows.
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from console.cli import backend_factory
from console.recording.convert import Converter
from console.recording.headless import LoopPublisher
from console.recording.sinks import FoxgloveBridge
from console.runtime.loop import ControlLoop
from console.runtime.shm import TIMING_CAPACITY, Channels, RecordRing
from console.tasks.presets import load_preset
from panels.server import Console, pick_port, start_control, stop_control

TICK = os.sysconf("SC_CLK_TCK")


def _cpu_s() -> float:
    f = Path("/proc/self/stat").read_text().rsplit(")", 1)[1].split()
    return (int(f[11]) + int(f[12])) / TICK


def _stats(late: np.ndarray) -> dict:
    if late.size == 0:
        return {}
    return {"ticks": int(late.size), "late_p99_ms": float(np.percentile(late, 99) * 1e3),
            "late_p999_ms": float(np.percentile(late, 99.9) * 1e3), "late_max_ms": float(late.max() * 1e3),
            "over_1ms": int((late > 1e-3).sum())}


def micro(reps: int = 15) -> int:
    """The per-record costs, best of ``reps``: the headless hook, a tick, the conversion."""

    class Block:  # a ring nobody drains
        def __init__(self):
            self.ring, self.failed, self.consumed = RecordRing.local(capacity=4096), False, 0

    pre = load_preset("edge-servo")
    loop = ControlLoop(backend_factory("sim")(pre.scene, 0), pre, history_s=12)
    blk = Block()
    pub = LoopPublisher(loop, blk, realtime=True)
    loop.run(6.0, hook=pub)  # a state pressing the rod
    recs, _, _ = blk.ring.read_since(0)
    sub = recs[-500:]
    hooks, ticks, convs = [], [], []
    n = 0
    for _ in range(reps):
        t0 = time.perf_counter()
        for _ in range(200):
            pub()
        hooks.append((time.perf_counter() - t0) / 200 * 1e6)
        t0 = time.perf_counter()
        for _ in range(200):
            loop.tick()
        ticks.append((time.perf_counter() - t0) / 200 * 1e6)
        conv, n = Converter(), 0
        t0 = time.perf_counter()
        for r in sub:
            n += len(conv.record(r))
        convs.append((time.perf_counter() - t0) / len(sub) * 1e6)
    print(f"best of {reps}: headless hook {min(hooks):.1f} us per call (every 4 ticks), tick {min(ticks):.1f} us, "
          f"record -> messages {min(convs):.1f} us per record ({n / len(sub):.2f} messages)")
    return 0


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--duration", type=float, default=240.0, help="measured seconds (off + on windows alternating)")
    ap.add_argument("--window", type=float, default=1.0, help="seconds per window (short: background load falls alike on both)")
    ap.add_argument("--warmup", type=float, default=8.0, help="seconds before the first window")
    ap.add_argument("--foxglove", action="store_true", help="also stream to the Foxglove bridge while recording")
    ap.add_argument("--json", type=Path)
    ap.add_argument("--micro", action="store_true", help="only the per-record costs (hook, tick, conversion)")
    a = ap.parse_args(argv)
    if a.micro:
        return micro()

    import viser  # lazy: the server is started only by the console-cost pass


    if a.window * 1000 > TIMING_CAPACITY:
        print(f"--window must be at most {TIMING_CAPACITY / 1000:.0f} s (the timing ring)", file=sys.stderr)
        return 2
    ch = Channels()
    started = start_control(ch, "edge-servo", backend_factory("sim"), 0)
    if started is None:
        return 1
    proc, conn, scene, beating = started
    out_dir = Path(tempfile.mkdtemp(prefix="record-bench-"))
    server = viser.ViserServer(host="127.0.0.1", port=pick_port("127.0.0.1", 8099), verbose=False)
    console = Console(server, ch, proc, conn, scene, task="edge-servo", record_dir=out_dir)
    bridge = FoxgloveBridge("127.0.0.1", 0) if a.foxglove else None
    windows: list[dict] = []
    late = {"off": [], "on": []}
    cpu = {"off": [0.0, 0.0], "on": [0.0, 0.0]}  # CPU s, wall s
    rec_bytes, rec_s = 0, 0.0  # file size, seconds recorded (the on windows)
    try:
        time.sleep(a.warmup)
        if console.start_recording(origin="bench"):
            return 1
        sink = console.sink
        console.tap.remove_sink(sink)
        n_win = max(2, int(round(a.duration / a.window)))
        quiet = n_win > 40
        for k in range(n_win):
            on = k % 2 == 1
            if on:
                console.tap.add_sink(sink)
                if bridge is not None:
                    console.tap.add_sink(bridge)
            _, _, n0 = ch.state.timing(1)
            c0, w0 = _cpu_s(), time.monotonic()
            time.sleep(a.window)
            _, _, n1 = ch.state.timing(1)
            c1, w1 = _cpu_s(), time.monotonic()
            lt, _, _ = ch.state.timing(n1 - n0)
            if on:
                console.tap.remove_sink(sink)
                if bridge is not None:
                    console.tap.remove_sink(bridge)
            key = "on" if on else "off"
            late[key].append(lt)
            cpu[key][0] += c1 - c0
            cpu[key][1] += w1 - w0
            s = _stats(lt)
            windows.append(dict(s, recording=on))
            if not quiet or k % 20 == 19:
                print(f"window {k + 1:3d}/{n_win} recording {'on ' if on else 'off'}: p99 {s['late_p99_ms']:.4f} ms, "
                      f"max {s['late_max_ms']:.3f} ms, {s['over_1ms']} ticks over 1 ms", flush=True)
        console.tap.add_sink(sink)  # stop_recording detaches and closes it
        console.stop_recording(origin="bench")
        last = console.last_record
        rec_bytes, rec_s = last.get("bytes", 0), cpu["on"][1]
        if console.record_error:
            print(f"recording failed: {console.record_error}", file=sys.stderr)
    finally:
        console.close()
        server.stop()
        if bridge is not None:
            bridge.close()
        stop_control(ch, proc, beating, None)
        ch.close()
    res = {"window_s": a.window, "foxglove": a.foxglove, "windows": windows}
    for key in ("off", "on"):
        res[key] = dict(_stats(np.concatenate(late[key])), console_cpu_share=cpu[key][0] / max(cpu[key][1], 1e-9),
                        window_p99_ms=[float(np.percentile(x, 99) * 1e3) for x in late[key]])
    res["recording_kB_per_s"] = rec_bytes / max(rec_s, 1e-9) / 1e3
    off, on = res["off"], res["on"]
    ratio = on["late_p99_ms"] / off["late_p99_ms"] if off["late_p99_ms"] > 0 else float("nan")
    res["p99_ratio_on_off"] = ratio
    pairs = [b / a for a, b in zip(off["window_p99_ms"], on["window_p99_ms"]) if a > 0]
    res["paired_window_p99_ratio_median"] = float(np.median(pairs)) if pairs else float("nan")
    print(f"\n1 kHz lateness with recording off / on ({len(late['off'])} + {len(late['on'])} windows of {a.window:g} s, "
          f"same run{', Foxglove bridge on too' if a.foxglove else ''}):")
    for key, d in (("off", off), ("on ", on)):
        print(f"  recording {key}: p99 {d['late_p99_ms']:.4f} ms, p99.9 {d['late_p999_ms']:.4f} ms, max "
              f"{d['late_max_ms']:.3f} ms, {d['over_1ms']} of {d['ticks']} ticks over 1 ms; console CPU "
              f"{100 * d['console_cpu_share']:.0f} % of a core; window p99s "
              + (" ".join(f"{x:.4f}" for x in d["window_p99_ms"]) if len(d["window_p99_ms"]) <= 12 else
                 f"median {np.median(d['window_p99_ms']):.4f} ms"))
    print(f"  p99 on / off = {ratio:.3f} pooled, {res['paired_window_p99_ratio_median']:.3f} median of adjacent "
          f"window pairs  (target: within 10 %)\n  recording {res['recording_kB_per_s']:.0f} kB/s")
    if a.json:
        a.json.write_text(json.dumps(res, indent=2))
    for f in out_dir.glob("*.mcap"):
        f.unlink()
    out_dir.rmdir()
    return 0


if __name__ == "__main__":
    sys.exit(main())
