"""Recording, export, parameter files and the Foxglove bridge (docs/recording.md).

- a headless run recorded to MCAP reads back with the mcap library (summary, schemas, every
  channel at its rate) and its features equal the live run's History;
- the CSV export of that recording has the live run's values (exactly: shortest round-trip
  floats), with --from / --to and a refused unknown signal (exit 2, valid names listed);
- a recording run killed with SIGKILL (the whole process group: run and recorder) reads back
  up to at most the last second before the kill; killing only the run lets the recorder
  finish the file;
- an unwritable path and a full disk are clear errors and the run goes on;
- parameter files round-trip and a bad one is refused with the line and field at fault;
- a WebSocket client of the Foxglove bridge receives the channel advertisements and messages.
"""
from __future__ import annotations

import asyncio
import csv
import json
import math
import os
import signal
import struct
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parent.parent
PY = sys.executable


def _env():
    return dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""),
                PYTHONUNBUFFERED="1")


def _factory():
    from console.cli import backend_factory

    return backend_factory("sim")


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    """A 4 s edge-servo run recorded headless: (RunResult, path)."""
    from console.runs.runner import run_task

    path = tmp_path_factory.mktemp("rec") / "run.mcap"
    res = run_task("edge-servo", 4.0, _factory(), seed=0, record=path)
    assert res.record.get("error") is None, res.record
    return res, path


@pytest.mark.slow
def test_headless_recording_reads_back_with_mcap(recorded):
    from mcap.reader import make_reader

    from console.recording.schema import SCHEMAS, TOPICS

    res, path = recorded
    assert res.record["lost_records"] == 0
    with open(path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        counts = {c.topic: summary.statistics.channel_message_counts.get(i, 0) for i, c in summary.channels.items()}
        schemas = {s.id: s for s in summary.schemas.values()}
        for c in summary.channels.values():
            assert c.message_encoding == "json"
            s = schemas[c.schema_id]
            assert s.encoding == "jsonschema" and s.name == TOPICS[c.topic]
            assert json.loads(s.data)["title"] == s.name and SCHEMAS[s.name]["properties"]
    assert set(counts) == set(TOPICS)
    assert counts["/robot/joint_state"] == counts["/robot/command"] == 1000  # 250 Hz
    assert counts["/tactile/features"] == counts["/tactile/frame"] == counts["/tactile/image"] == res.loop.frames
    for topic in ("/control/setpoints", "/control/projection", "/control/gains", "/task/phase", "/timing",
                  "/events", "/scene"):
        assert counts[topic] >= 1, topic

    feats, frames, events = [], [], []
    with open(path, "rb") as f:
        for _, ch, m in make_reader(f).iter_messages(topics=["/tactile/features", "/tactile/frame", "/events"]):
            d = json.loads(m.data)
            {"/tactile/features": feats, "/tactile/frame": frames, "/events": events}[ch.topic].append(d)
    h = res.loop.history
    assert len(feats) == h.n
    got = np.array([[d["s_hat"][k] for k in ("CoP_x", "CoP_y", "f", "ZMP_x", "ZMP_y", "alpha_z")] for d in feats])
    np.testing.assert_array_equal(np.array([d["frame_t"] for d in feats]), h.t[:h.n])
    np.testing.assert_array_equal(got, h.s_hat[:h.n])
    last = np.array(frames[-1]["pressure"])
    np.testing.assert_allclose(last, res.loop.last_frame, atol=6e-5)  # rounded to 0.1 mN
    kinds = [e["kind"] for e in events]
    assert "recording" in kinds and "phase" in kinds  # approach -> servo


@pytest.mark.slow
def test_export_csv_matches_live_run(recorded, tmp_path):
    res, path = recorded
    out = tmp_path / "out.csv"
    p = subprocess.run([PY, "-m", "console", "export", str(path), "--csv", str(out), "--signals",
                        "frame_t,CoP_y,f,alpha_z,f_des,contact"], cwd=ROOT, env=_env(),
                       capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, p.stderr
    with open(out) as f:
        rows = list(csv.DictReader(f))
    h = res.loop.history
    assert len(rows) == h.n  # one row per tactile frame (the busiest channel of the signals)
    for i in (0, h.n // 2, h.n - 1):
        r = rows[i]
        assert float(r["frame_t"]) == h.t[i]
        assert float(r["CoP_y"]) == h.s_hat[i, 1]
        assert float(r["f"]) == h.s_hat[i, 2]
        assert float(r["alpha_z"]) == h.s_hat[i, 5]
        assert float(r["f_des"]) == h.s_des[i, 2]
    assert rows[-1]["contact"] == "1"
    # joints and torques: a row per joint state (250 Hz), the features held between frames
    out_j = tmp_path / "joints.csv"
    p = subprocess.run([PY, "-m", "console", "export", str(path), "--csv", str(out_j), "--signals", "q1", "tau7",
                        "CoP_y"], cwd=ROOT, env=_env(), capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, p.stderr
    with open(out_j) as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == 1000
    st = res.loop.backend.read_state()
    assert abs(float(rows[-1]["q1"]) - st.q[0]) < 1e-3 and abs(float(rows[-1]["tau7"]) - st.tau[6]) < 0.5
    assert float(rows[-1]["CoP_y"]) == h.s_hat[h.n - 1, 1]

    # --from / --to: seconds from the start of the recording
    out2 = tmp_path / "win.csv"
    p = subprocess.run([PY, "-m", "console", "export", str(path), "--csv", str(out2), "--from", "1", "--to", "2"],
                       cwd=ROOT, env=_env(), capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, p.stderr
    with open(out2) as f:
        rows = list(csv.DictReader(f))
    ts = [float(r["time_s"]) for r in rows]
    assert 95 <= len(rows) <= 101 and min(ts) >= 1.0 and max(ts) <= 2.0
    assert {"CoP_x", "f", "alpha_z_des", "force", "contact"} <= set(rows[0])

    # an unknown signal: exit 2 naming the valid ones
    p = subprocess.run([PY, "-m", "console", "export", str(path), "--csv", str(tmp_path / "x.csv"), "--signals",
                        "CoP_y,bogus"], cwd=ROOT, env=_env(), capture_output=True, text=True, timeout=120)
    assert p.returncode == 2
    assert "unknown signal(s) bogus" in p.stderr and "CoP_y" in p.stderr and "q1" in p.stderr


DRIVER = textwrap.dedent("""
    import sys, time
    from console.recording.headless import LoopPublisher

    orig = LoopPublisher.__call__
    last = [-1.0]

    def hook(self):  # print the simulated time every 50 ms of it (the test's witness of progress)
        orig(self)
        t = float(self.rec["t"])
        if t - last[0] >= 0.05:
            last[0] = t
            print(f"t={t:.3f}", flush=True)

    LoopPublisher.__call__ = hook
    from console.cli import main
    sys.exit(main(["run", "--duration", "60", "--record", sys.argv[1]]))
""")


def _run_until(path: Path, t_kill: float, whole_group: bool) -> float:
    """Start a recording run, SIGKILL it once it printed t >= t_kill; the newest t it printed."""
    p = subprocess.Popen([PY, "-c", DRIVER, str(path)], cwd=ROOT, env=_env(), stdout=subprocess.PIPE,
                         stderr=subprocess.STDOUT, text=True, start_new_session=True)
    t_seen = -1.0
    try:
        deadline = time.monotonic() + 180
        for line in p.stdout:
            if line.startswith("t="):
                t_seen = float(line[2:])
                if t_seen >= t_kill:
                    break
            assert time.monotonic() < deadline, "the run did not get far enough"
        if whole_group:
            os.killpg(p.pid, signal.SIGKILL)  # the run and its recorder process
        else:
            os.kill(p.pid, signal.SIGKILL)  # the run only: the recorder notices and finishes the file
        rest = p.stdout.read()  # lines printed before the kill
        for line in rest.splitlines():
            if line.startswith("t="):
                t_seen = max(t_seen, float(line[2:]))
    finally:
        p.wait(30)
        p.stdout.close()
    return t_seen


@pytest.mark.slow
def test_sigkill_loses_at_most_the_last_second(tmp_path):
    from console.recording.playback import load_recording

    path = tmp_path / "killed.mcap"
    t_kill = _run_until(path, 3.0, whole_group=True)
    # the loop was at most one print interval (50 ms) past the last printed t when killed
    rec = load_recording(path)
    fe = rec.arrays("/tactile/features")
    js = rec.arrays("/robot/joint_state")
    t_last = float(js["t"][-1])
    print(f"SIGKILL at t <= {t_kill + 0.05:.3f} s; the recording reads back to t = {t_last:.3f} s "
          f"(truncated: {rec.truncated})")
    assert t_last >= t_kill + 0.05 - 1.0, f"killed at t ~ {t_kill:.3f} s, recording ends at {t_last:.3f} s"
    assert t_last <= t_kill + 0.5
    # what was read is complete and consistent: 250 Hz joints, 100 Hz frames from the start
    assert len(js["t"]) >= 250 * (t_last - 0.1) and len(fe["t"]) >= 100 * (t_last - 0.1) - 2
    assert np.all(np.diff(js["t"]) > 0)
    assert rec.latest("/control/setpoints", 0.0) is not None

    # killing only the run: the recorder process sees its parent gone and finishes the file
    path2 = tmp_path / "killed-run-only.mcap"
    t_kill2 = _run_until(path2, 1.0, whole_group=False)
    deadline = time.monotonic() + 30
    while True:
        rec2 = load_recording(path2)
        if not rec2.truncated or time.monotonic() > deadline:
            break
        time.sleep(0.5)
    assert not rec2.truncated, rec2.read_error
    assert float(rec2.arrays("/robot/joint_state")["t"][-1]) >= t_kill2 - 0.05


@pytest.mark.slow
def test_unwritable_path_and_full_disk_are_clear_errors(tmp_path, monkeypatch):
    import errno

    from console.recording.sinks import McapSink, RecordError, WatchedFile
    from console.recording.tap import RingSource, Tap
    from console.runtime.shm import RecordRing

    with pytest.raises(RecordError, match="cannot record to /proc/no-such-dir/run.mcap: "):
        McapSink("/proc/no-such-dir/run.mcap")
    if os.path.exists("/dev/full"):
        with pytest.raises(RecordError, match="recording to /dev/full failed: no space left on the device"):
            McapSink("/dev/full")

    # the disk fills while recording: the tap reports it, drops the file and goes on
    budget = [200_000]
    real_write = WatchedFile.write

    def write(self, b):
        budget[0] -= len(b)
        if budget[0] < 0:
            e = OSError(errno.ENOSPC, "No space left on device")
            self.error = self.error or e
            raise e
        return real_write(self, b)

    monkeypatch.setattr(WatchedFile, "write", write)
    ring = RecordRing.local()
    errors = []
    tap = Tap(RingSource(ring), on_error=lambda sink, msg: errors.append(msg))
    sink = McapSink(tmp_path / "full.mcap")
    tap.add_sink(sink)
    for _ in range(40):
        for r in _records(50):
            ring.append(r)
        tap.cycle(flush=True)
    assert errors == [f"recording to {tmp_path / 'full.mcap'} failed: no space left on the device (disk full)"]
    assert tap.sinks == [] and tap.cycle() == 0  # dropped; the tap goes on
    monkeypatch.undo()

    # the command line: the error is printed, the run completes, the exit status says so
    target = "/dev/full" if os.path.exists("/dev/full") else "/proc/no-such-dir/run.mcap"
    p = subprocess.run([PY, "-m", "console", "run", "--duration", "1", "--record", target], cwd=ROOT, env=_env(),
                       capture_output=True, text=True, timeout=300)
    assert p.returncode == 1, p.stdout + p.stderr
    assert f"tactile-console: error: recording to {target} failed" in p.stderr or \
        f"tactile-console: error: cannot record to {target}" in p.stderr, p.stderr
    assert "the run goes on without recording" in p.stderr and "recording FAILED" in p.stderr
    assert "simulated 1.00 s" in p.stdout  # control went on


GOOD = """\
[setpoints]
CoP_y = 0.0
f = 6.0
alpha_z = 0.1

[projection]
entries = [["CoP_y", "y"], ["f", "z"], ["alpha_z", "w_z"]]
a1 = 1
a2 = 1
formation = "auto"

[gains]
kp = [0.3, 0.3, 0.6, 0.004, 0.004, 0.2]
ki = [0.5, 0.5, 6.0, 0.01, 0.01, 0.5]
max_step_mm = 0.5
max_step_rad = 0.01

[impedance]
k_trans = 1200.0
k_rot = 50.0
zeta = 0.7

[task]
approach_speed = 8
"""


def test_params_file_round_trip_and_apply(tmp_path):
    from console.runtime.loop import ControlLoop
    from console.runtime.commands import apply_params
    from console.runtime.params_file import dump_params, load_params_file, parse_params
    from console.tasks.presets import load_preset

    f = tmp_path / "p.toml"
    f.write_text(GOOD)
    p = load_params_file(f)
    assert p["task"] == {"approach_speed": 8}  # passed through untouched
    assert p["setpoints"]["CoP_x"] is None and p["setpoints"]["f"] == 6.0
    again = parse_params(dump_params(p))
    for k in ("setpoints", "projection", "gains", "impedance", "task"):
        assert again[k] == p[k], k

    pre = load_preset("edge-servo")
    loop = ControlLoop(_factory()(pre.scene, 0), pre)
    apply_params(loop, p)
    assert loop.s_des[2] == 6.0 and loop.s_des[5] == 0.1 and math.isnan(loop.s_des[0])
    assert loop.impedance.params.k_trans == 1200.0
    assert sorted(loop.P.entries()) == sorted([("CoP_y", "y"), ("f", "z"), ("alpha_z", "w_z")])

    # what a live record shows saves as a file that loads back to the same values
    from console.runtime.params_file import params_from_record
    from console.runtime.shm import STATE_DTYPE
    from console.runtime.snapshot import fill_state

    r = np.zeros((), STATE_DTYPE)
    fill_state(r, loop, loop.backend, -1)
    q = parse_params(dump_params(params_from_record(r)))
    assert q["gains"]["kp"] == p["gains"]["kp"] and q["impedance"]["k_trans"] == 1200.0
    assert q["projection"]["entries"] == [["CoP_y", "y"], ["f", "z"], ["alpha_z", "w_z"]]


@pytest.mark.parametrize("text, message", [
    (GOOD.replace("kp = [0.3, 0.3, 0.6, 0.004, 0.004, 0.2]", "kp = [0.3, 0.3]"),
     "p.toml line 13: gains.kp must have 6 numbers"),
    (GOOD.replace("f = 6.0", "f = 60.0"), "p.toml line 3: setpoints.f = 60.0 is outside [0, 15]"),
    (GOOD.replace('["CoP_y", "y"], ["f", "z"]', '["CoP_y", "y"], ["ZMP_y", "y"], ["f", "z"]'),
     "p.toml line 7: projection.entries: P row y: P[CoP_y,y] is already active"),
    (GOOD.replace("zeta = 0.7", "zeta = 7"), "p.toml line 21: impedance.zeta must be a number in [0.1, 2]"),
    (GOOD.replace("a2 = 1", "a2 = 2"), "p.toml line 9: projection.a2 must be 0 or 1"),
    (GOOD.replace("max_step_mm = 0.5", "max_stepmm = 0.5"), "p.toml line 15: unknown key gains.max_stepmm"),
    (GOOD.replace("[impedance]", "[impedence]"), "p.toml line 18: unknown table [impedence]"),
    (GOOD.replace("CoP_y = 0.0\n", ""), "p.toml line 1: active P entries need a setpoint: CoP_y"),
    (GOOD.replace("f = 6.0", "f = 6.0 N"), "p.toml line 3: not valid TOML"),
])
def test_bad_params_file_is_refused_with_line_and_field(tmp_path, text, message):
    from console.runtime.params_file import ParamsFileError, load_params_file

    f = tmp_path / "p.toml"
    f.write_text(text)
    with pytest.raises(ParamsFileError) as e:
        load_params_file(f)
    assert str(e.value).startswith(message), str(e.value)


def test_bad_params_file_on_the_command_line(tmp_path):
    f = tmp_path / "params.toml"
    f.write_text(GOOD.replace("kp = [0.3, 0.3, 0.6, 0.004, 0.004, 0.2]", "kp = [0.3, 0.3]"))
    p = subprocess.run([PY, "-m", "console", "run", "--duration", "1", "--params", str(f)], cwd=ROOT, env=_env(),
                       capture_output=True, text=True, timeout=120)
    assert p.returncode == 2
    assert "params.toml line 13: gains.kp must have 6 numbers" in p.stderr
    assert "simulated" not in p.stdout  # refused before anything ran


def _records(n: int = 60):
    """Synthetic state records of a loop at 250 Hz."""
    from console.runtime.shm import STATE_DTYPE

    out = []
    for i in range(n):
        r = np.zeros((), STATE_DTYPE)
        r["t"], r["epoch"], r["ticks"], r["frames"] = 0.004 * i, 1.7e9 + 0.004 * i, 4 * i, i // 2
        r["R_s"] = r["R_des"] = np.eye(3)
        r["pressure"] = np.full((6, 14), 0.1 * (i % 5), np.float32)
        r["s_des"] = [np.nan, 0.0, 5.0, np.nan, np.nan, 0.2]
        r["rate_1k"] = 1000.0 if i > 30 else 0.0
        out.append(r)
    return out


def test_foxglove_bridge_advertises_and_streams():
    websockets = pytest.importorskip("websockets")
    from console.recording.schema import TOPICS
    from console.recording.sinks import FoxgloveBridge
    from console.recording.tap import RingSource, Tap
    from console.runtime.shm import RecordRing

    ring = RecordRing.local()
    bridge = FoxgloveBridge("127.0.0.1", 0)
    tap = Tap(RingSource(ring), poll_s=0.02)
    tap.add_sink(bridge)
    tap.start()
    assert bridge.port > 0 and bridge.url.startswith("ws://127.0.0.1:")

    async def client():
        async with websockets.connect(bridge.url, subprotocols=["foxglove.sdk.v1"], open_timeout=10) as ws:
            chans = {}
            while not chans:
                d = json.loads(await asyncio.wait_for(ws.recv(), 10))
                if d["op"] == "advertise":
                    chans = {c["id"]: c for c in d["channels"]}
            subs = list(chans)
            await ws.send(json.dumps({"op": "subscribe", "subscriptions": [
                {"id": k, "channelId": c} for k, c in enumerate(subs)]}))
            got: dict[str, list] = {}
            t_end = time.monotonic() + 20
            while time.monotonic() < t_end and not {"/tactile/features", "/robot/joint_state"} <= set(got):
                for r in _records():
                    ring.append(r)
                try:
                    m = await asyncio.wait_for(ws.recv(), 2)
                except asyncio.TimeoutError:
                    continue
                if isinstance(m, bytes) and m[0] == 1:  # message data: opcode, subscription id, log time, payload
                    sid, log_ns = struct.unpack_from("<IQ", m, 1)
                    topic = chans[subs[sid]]["topic"]
                    got.setdefault(topic, []).append((log_ns, json.loads(m[13:])))
            return chans, got

    try:
        chans, got = asyncio.run(client())
    finally:
        tap.close()
    assert {c["topic"] for c in chans.values()} == set(TOPICS)
    for c in chans.values():
        assert c["encoding"] == "json" and c["schemaEncoding"] == "jsonschema"
        assert json.loads(c["schema"])["title"] == TOPICS[c["topic"]]
    ns, feat = got["/tactile/features"][0]
    assert feat["s_des"]["CoP_x"] is None and feat["s_des"]["f"] == 5.0
    assert abs(ns * 1e-9 - 1.7e9) < 1.0
    assert len(got["/robot/joint_state"][0][1]["position"]) == 7


@pytest.mark.slow
def test_console_records_from_the_shared_ring_and_logs_commands(tmp_path):
    """The console's recorder: Console.start_recording over a live control process (viser
    server in this process, no browser); every record of the ring, commands in the event log
    with who sent them, EMERGENCY STOP among them."""
    import viser

    from console.recording.playback import load_recording
    from console.runtime.shm import Channels
    from panels.server import Console, start_control, stop_control

    ch = Channels()
    started = start_control(ch, "edge-servo", _factory(), 0)
    assert started is not None
    proc, conn, scene, beating = started
    server = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    con = Console(server, ch, proc, conn, scene, task="edge-servo", record_dir=tmp_path)
    try:
        assert con.start_recording(origin="test") is None
        time.sleep(2.0)
        assert con.submit_from({"op": "setpoint", "name": "f", "value": 6.0}, "test client")
        assert con.submit_from({"op": "estop"}, "test client")
        time.sleep(1.5)
        st = con.record_status()
        assert st["active"] and st["messages"] > 0 and st["bytes"] > 0
        con.stop_recording(origin="test")
        assert con.tap.source.lost == 0
    finally:
        con.close()
        server.stop()
        stop_control(ch, proc, beating, None)
        ch.close()
    rec = load_recording(st["path"])
    assert not rec.truncated
    js = rec.arrays("/robot/joint_state")
    ticks = js["ticks"]
    assert np.all(np.diff(ticks) == 4), "a record of the ring was missed"  # every record, 250 Hz
    events = [m["text"] for m in rec.get("/events").msgs]
    assert any(e.startswith("recording started by test") for e in events), events
    assert any(e.startswith("setpoint by test client: f setpoint = 6") for e in events), events
    assert any(e.startswith("EMERGENCY STOP by test client") for e in events), events
    assert any(e.startswith("EMERGENCY STOP: operator EMERGENCY STOP") for e in events), events  # the safety change
    assert rec.latest("/control/setpoints", rec.duration_s)["s_des"]["f"] == 6.0
    assert rec.latest("/task/phase", rec.duration_s)["safety"] == "estop"


@pytest.mark.slow
def test_recording_console_killed_keeps_all_but_the_last_second(tmp_path):
    from bench.browser import ConsoleProcess
    from console.recording.playback import load_recording

    c = ConsoleProcess(args=("--record", str(tmp_path)))
    try:
        m = None
        t_end = time.monotonic() + 30
        while m is None and time.monotonic() < t_end:
            import re

            m = re.search(r"recording to (\S+\.mcap)", c.output())
            time.sleep(0.2)
        assert m, c.output()
        path = Path(m.group(1))
        time.sleep(5.0)
        t_kill = time.time()
        c.proc.kill()  # SIGKILL
        c.proc.wait(10)
    finally:
        c.stop()
    rec = load_recording(path)
    t_last = rec.t1_ns * 1e-9  # log times are wall-clock epochs in the console
    print(f"console SIGKILLed; its recording ends {t_kill - t_last:.3f} s before the kill")
    assert t_kill - t_last <= 1.0, f"the recording ends {t_kill - t_last:.2f} s before the kill"
    assert len(rec.get("/robot/joint_state")) > 250 * 3


def test_record_ring_every_record_once_and_laps_counted():
    from console.runtime.shm import STATE_DTYPE, FeatureRing, RecordRing

    ring = RecordRing.local(capacity=16)
    r = np.zeros((), STATE_DTYPE)
    seen, got = 0, []
    for i in range(40):
        r["seq"] = i
        ring.append(r)
        if i % 5 == 4:
            recs, seen, lost = ring.read_since(seen)
            assert lost == 0
            got += [int(x["seq"]) for x in recs]
    assert got == list(range(40))
    for i in range(40, 80):  # the reader falls behind by more than the ring
        r["seq"] = i
        ring.append(r)
    recs, seen, lost = ring.read_since(seen)
    assert [int(x["seq"]) for x in recs] == list(range(65, 80)) and lost == 25 and seen == 80

    fr = FeatureRing(create=True, capacity=64)
    try:
        t = np.arange(100) * 0.01
        fr.refill(t, np.tile(t[:, None], 6), np.zeros((100, 6)))
        tt, s, _ = fr.latest(200)
        np.testing.assert_array_equal(tt, t[-63:])
        np.testing.assert_array_equal(s[:, 2], t[-63:])
    finally:
        fr.close()


def test_sinks_come_and_go_while_the_tap_writes(tmp_path):
    """Recording started and stopped while the tap writes, with the bridge on: no deadlock
    (foxglove-sdk's writer calls back into Python under its own lock; one thread at a time)."""
    import faulthandler
    import threading

    from console.recording.sinks import FoxgloveBridge, McapSink
    from console.recording.tap import RingSource, Tap
    from console.runtime.shm import RecordRing

    ring = RecordRing.local()
    recs = _records(250)
    stop = threading.Event()

    def feed():
        i = 0
        while not stop.is_set():
            r = recs[i % 250]
            r["ticks"], r["frames"], r["epoch"] = 4 * i, i // 2, 1.7e9 + 0.004 * i
            ring.append(r)
            i += 1
            time.sleep(0.002)

    faulthandler.dump_traceback_later(120, exit=True)  # a deadlock fails loudly instead of hanging
    try:
        feeder = threading.Thread(target=feed, daemon=True)
        feeder.start()
        tap = Tap(RingSource(ring), poll_s=0.005).start()
        bridge = FoxgloveBridge("127.0.0.1", 0)
        tap.add_sink(bridge)
        for k in range(60):
            s = McapSink(tmp_path / f"{k % 3}.mcap")
            tap.add_sink(s)
            time.sleep(0.03)
            tap.remove_sink(s)
            s.close()
        stop.set()
        feeder.join(2)
        assert tap.close() == []
        assert bridge.messages > 0
    finally:
        faulthandler.cancel_dump_traceback_later()
