"""The FRI driver and the whole loop against the emulated KRC over loopback UDP, with the
emulated WTS on a pty: real bytes, every injected fault with its safe reaction, reported in the
published state and the Bring-up panel (docs/method.md §8, §9).

The loop runs in this process (SCHED_FIFO, no garbage collector, like the control process);
the KRC emulator is a subprocess driven by fault lines on its stdin."""
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from backends.lwr_fri import FriParams
from backends.wts_serial import WtsParams
from console.cli import backend_factory
from console.runtime.shm import Channels, text
from panels.bringup import bringup_text, diagnostics

# Real time on a shared 2-core machine: a test that lost packets to another process's load
# (the KRC then drops to MON, as a real one would) is run again, at most twice.
pytestmark = [pytest.mark.slow, pytest.mark.flaky(reruns=2)]
ROOT = Path(__file__).resolve().parent.parent


def _free_udp_port() -> int:
    import socket

    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class Emulator:
    def __init__(self, tmp: Path, *extra: str):
        self.port = _free_udp_port()
        self.link = str(tmp / "ttyWTS")
        self.stats = tmp / "krc.json"
        self.err = open(tmp / "emulator.log", "w")
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "console", "emulate", "fri", "--port", str(self.port), "--wts", "--wts-link",
             self.link, "--stats", str(self.stats), "--duration", "900", *extra], cwd=ROOT, stdin=subprocess.PIPE,
            stdout=subprocess.PIPE, stderr=self.err, text=True, env=dict(os.environ, PYTHONUNBUFFERED="1"))
        t_end = time.monotonic() + 60
        while time.monotonic() < t_end:
            line = self.proc.stdout.readline()
            if "WTS-0614 on" in line:
                return
            if not line and self.proc.poll() is not None:
                break
        raise RuntimeError("the emulator did not start: " + (tmp / "emulator.log").read_text())

    def fault(self, kind: str, *args: float) -> None:
        d = {"fault": kind}
        if args:
            d["arg"] = args[0]
        if len(args) > 1:
            d["arg2"] = args[1]
        self.proc.stdin.write(json.dumps(d) + "\n")
        self.proc.stdin.flush()

    def stop(self) -> dict:
        if self.proc.poll() is None:
            self.proc.terminate()
            self.proc.wait(10)
        self.err.close()
        return json.loads(self.stats.read_text()) if self.stats.exists() else {}


@pytest.fixture(scope="module")
def realtime():
    """The loop answers 1 kHz packets from this process: SCHED_FIFO as the control process has."""
    import gc

    gc.collect()
    gc.disable()  # a full collection of the test process pauses longer than the 5 ms FRI watchdog
    try:
        old = os.sched_getscheduler(0), os.sched_getparam(0)
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(10))
    except (OSError, AttributeError):
        old = None
    yield old is not None
    if old is not None:
        os.sched_setscheduler(0, old[0], old[1])
    gc.enable()


@pytest.fixture(scope="module")
def rig(tmp_path_factory, realtime):
    from console.runtime.control_process import ControlProcess

    tmp = tmp_path_factory.mktemp("fri")
    emu = Emulator(tmp)
    ch = Channels()
    factory = backend_factory("hardware", fri=FriParams(host="127.0.0.1", port=emu.port),
                              wts=WtsParams(device=emu.link, calibration=None))
    proc = ControlProcess(ch.names, "edge-servo", factory, 0, os.getppid())
    yield emu, proc
    proc.close()
    ch.close()
    emu.stop()


def tick(proc, n: int) -> None:
    import gc

    for i in range(n):
        proc.loop.tick()
        if i % 500 == 499:
            gc.collect(0)


def published(proc):
    proc._publish_diag()
    proc.publish()
    return proc.ch.state.read()


def recover(proc, timeout_s: float = 6.0) -> None:
    """Tick until the link is healthy and commanding, re-arming a latched fault when allowed."""
    arm = proc.backend.arm
    t_end = time.monotonic() + timeout_s
    while time.monotonic() < t_end:
        tick(proc, 20)
        L = proc.loop
        if L.safety.latched:
            L.rearm()
        elif L.safety.state == "ok" and arm.commanding:
            return
    raise AssertionError(f"no recovery: {proc.loop.safety.reason} / {arm.diagnostics()}")


def fri_dropped(proc) -> bool:
    """The KRC left CMD on its own (answers missed on a loaded machine), not for a tested fault."""
    return "FRI" in proc.loop.safety.reason or not proc.backend.arm.commanding


def link_troubles(arm) -> tuple:
    """The driver's counts of link trouble: any change means the loop held for the link."""
    d = arm.diagnostics()
    return d["lost"], d["late"], d["timeouts"], d["faults"], d["krc_miss_counter"]


def retried_on_link_loss(proc, segment, tries: int = 3) -> None:
    """Run ``segment`` (asserting what it tests) again from a recovered link when the FRI link
    itself dropped under it: a test of sensor faults or of jogging is not a test of this
    machine's scheduling (test_edge_servo_run_settles_like_the_simulation counts misses)."""
    arm = proc.backend.arm
    for i in range(tries):
        before = link_troubles(arm)
        try:
            segment()
            return
        except AssertionError:
            if i == tries - 1 or not (fri_dropped(proc) or link_troubles(arm) != before):
                raise
        proc.loop.set_paused(True)
        recover(proc)


def test_commands_and_answers(rig):
    emu, proc = rig
    recover(proc)
    arm = proc.backend.arm

    def healthy_500_cycles():
        d0 = arm.diagnostics()
        tick(proc, 500)
        d = arm.diagnostics()
        assert d["state"] == "CMD" and d["quality"] in ("OK", "PERFECT") and d["control"] == "joint impedance"
        assert d["robot"] == "ok" and d["power"] == "0x7f" and d["krl_status"] == "command mode (friStart done)"
        assert d["krl_strategy"] == 30 and d["krl_request"] == "start"
        assert d["answered"] in (d["received"], d["received"] - 1)  # the newest may be in flight
        assert (d["lost"], d["faults"]) == (d0["lost"], d0["faults"])

    retried_on_link_loss(proc, healthy_500_cycles)
    assert proc.backend.compensates_gravity and proc.loop.impedance.params.gravity is False
    rec = published(proc)
    diag = diagnostics(rec)
    assert diag["fri"]["state"] == "CMD" and diag["wts"]["connected"]
    assert "packets received / answered" in bringup_text(rec)
    assert proc.loop.frames > 30  # tactile frames from the plant's pad over the pty


FAULTS = [
    ("loss", (3,), "FRI measurement(s) lost", False),
    ("late", (8,), "no FRI measurement for 5 ms", False),
    ("truncate", (2,), "FRI measurement(s) lost", False),
    ("corrupt", (2,), "FRI measurement(s) lost", False),
    ("disconnect", (0.5,), "no FRI measurement for 5 ms", True),
    ("quality", (0.5, 0), "FRI quality dropped to UNACCEPTABLE", True),  # friComm.h: UNACCEPTABLE = 0
    ("error", (0.5, 0x0010), "KRC error 0x0010", True),
    ("drive", (5, 0.5), "drive 5 off (power 0x6f)", True),
    ("warning", (0.5, 0x0004), "KRC warning 0x0004", True),
    ("stop", (), "FRI state changed CMD -> MON", False),
]


@pytest.mark.parametrize("kind,args,reason,persists", FAULTS, ids=[f"{f[0]}-{f[1]}" for f in FAULTS])
def test_fault_holds_reports_and_rearms(rig, kind, args, reason, persists):
    emu, proc = rig
    recover(proc)
    arm = proc.backend.arm
    q0 = arm.state.q.copy()
    bad0 = arm.bad
    emu.fault(kind, *args)
    t_end = time.monotonic() + 2.0
    while not proc.loop.safety.latched and time.monotonic() < t_end:
        tick(proc, 5)
    L = proc.loop
    assert L.safety.state == "hold" and L.safety.latched, L.safety.reason
    assert reason in L.safety.reason
    tick(proc, 100)
    rec = published(proc)
    assert reason in text(rec["reason"]) and rec["latched"] == 1
    assert reason in diagnostics(rec)["fri"]["fault"]
    assert reason in bringup_text(rec) and "Re-arm" in bringup_text(rec)
    if persists:  # re-arming is refused while the cause is there
        ok, msg = L.rearm()
        assert not ok and "cannot re-arm" in msg and L.safety.latched
    if kind in ("truncate", "corrupt"):
        assert arm.bad - bad0 == args[0]  # dropped and counted, never a crash
    t_end = time.monotonic() + 2.0  # a pulled cable: the KRC's MON shows once packets come back
    while kind == "disconnect" and arm.diagnostics()["state"] != "MON" and time.monotonic() < t_end:
        tick(proc, 10)
    d = arm.diagnostics()
    assert d["state"] == "MON" or kind in ("late", "loss", "truncate", "corrupt") and not persists
    assert np.abs(arm.state.q - q0).max() < 2e-3  # held where it was
    assert d["answered"] >= d["received"] - 1  # every measurement answered, also while held
    recover(proc)
    assert proc.loop.safety.state == "ok" and not proc.loop.safety.latched


def test_tactile_faults(rig):
    """Sensor faults on the same rig: CRC/truncation dropped and counted; a frame gap longer than
    50 ms holds the approach (not latched), an unplug holds and reports until replugged."""
    emu, proc = rig
    recover(proc)
    wts = proc.backend.sensor
    L = proc.loop

    def corrupt_and_truncate():
        L.set_paused(False)  # the guarded approach: the arm moves, the sensor watches
        tick(proc, 200)
        d0 = wts.diagnostics()
        emu.fault("wts-corrupt", 2)
        emu.fault("wts-truncate", 1)  # 30 ms without a good frame: under the 50 ms watchdog
        tick(proc, 300)
        d1 = wts.diagnostics()
        assert d1["crc_errors"] - d0["crc_errors"] >= 2 and d1["truncated"] - d0["truncated"] >= 1
        assert L.safety.state == "ok", (L.safety.reason, L.phase)

    def frame_gap():
        L.set_paused(False)
        emu.fault("wts-loss", 12)
        reasons = set()
        for _ in range(60):
            tick(proc, 5)
            reasons.add(L.safety.reason)
        assert any(r.startswith("no tactile frame for") for r in reasons), reasons
        assert L.safety.state == "ok", L.safety.reason  # frames flow again: the hold cleared itself

    try:
        retried_on_link_loss(proc, corrupt_and_truncate)
        retried_on_link_loss(proc, frame_gap)
        emu.fault("wts-disconnect", 0.8)
        seen = ""
        for _ in range(100):
            tick(proc, 5)
            if "unplugged" in L.safety.reason:
                seen = L.safety.reason
                rec = published(proc)
                assert "unplugged" in text(rec["reason"]) and "unplugged" in bringup_text(rec)
                break
        assert seen and not L.safety.latched, (L.safety.reason, wts.diagnostics())
        for _ in range(400):
            tick(proc, 10)
            if wts.diagnostics()["connected"] and L.safety.state == "ok":
                break
        if L.safety.state != "ok" and fri_dropped(proc):
            recover(proc)
        d = wts.diagnostics()
        assert d["connected"] and d["reconnects"] >= 1 and L.safety.state == "ok", (L.safety.reason, L.phase)
    finally:
        L.set_paused(True)
        tick(proc, 10)


def test_jog_rate_limited_inside_workspace(rig):
    emu, proc = rig
    recover(proc)
    L = proc.loop
    assert L.paused

    def jog_2mm():
        p0 = L.x_des.p.copy()
        assert "jog z +2" in L.jog("z", 2.0)
        tick(proc, 100)  # 10 mm/s: 1 mm in 100 ms
        assert L.x_des.p[2] - p0[2] == pytest.approx(0.001, abs=2e-4)
        tick(proc, 300)
        assert L.x_des.p[2] - p0[2] == pytest.approx(0.002, abs=1e-5)

    retried_on_link_loss(proc, jog_2mm)
    with pytest.raises(ValueError, match="within"):
        L.jog("z", 50.0)
    with pytest.raises(ValueError, match="workspace"):
        for _ in range(400):
            L.jog("z", 5.0)
    L.set_paused(False)
    with pytest.raises(ValueError, match="paused"):
        L.jog("x", 1.0)
    L.set_paused(True)
    tick(proc, 10)
