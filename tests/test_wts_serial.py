"""The WTS-0614 driver against the emulated sensor on a pseudo-terminal: real bytes, every
sensor fault with its safe reaction (docs/method.md §8, §9)."""
import json
import threading
import time

import numpy as np
import pytest

from backends import wts_protocol as wp
from backends.emulators.faults import Fault
from backends.emulators.wts_emulator import EmulatedWts, pattern
from backends.wts_serial import Calibration, WtsParams, WtsSensor
from console.runtime.backend import BackendError


class Device:
    """The emulated sensor served by a thread (a pty needs nobody else)."""

    def __init__(self, tmp_path, **kw):
        self.dev = EmulatedWts(str(tmp_path / "ttyWTS"), **kw)
        self.stop = threading.Event()
        self.lock = threading.Lock()
        self.t = threading.Thread(target=self._run, daemon=True)
        self.t.start()

    def _run(self):
        while not self.stop.is_set():
            with self.lock:
                self.dev.service()
            time.sleep(0.0005)

    def fault(self, kind, *args):
        with self.lock:
            self.dev.inject(Fault(0.0, kind, args), time.monotonic())

    def close(self):
        self.stop.set()
        self.t.join(1)
        self.dev.close()


def newest(sensor, wait_s=0.3):
    t_end = time.monotonic() + wait_s
    f = None
    while time.monotonic() < t_end:
        g = sensor.poll()
        f = g or f
        time.sleep(0.005)
    return f


@pytest.fixture
def rig(tmp_path):
    made = []

    def make(dev_kw=None, **params):
        d = Device(tmp_path, **(dev_kw or {}))
        params.setdefault("calibration", str(tmp_path / "cal.json"))
        s = WtsSensor(WtsParams(device=d.dev.device, **params))
        made.append((d, s))
        return d, s

    yield make
    for d, s in made:
        s.close()
        d.close()


def test_info_and_frames_in_newtons(rig):
    d, s = rig()
    d.dev.set_pressure(pattern("plate", 2.0))
    f = newest(s)
    assert f is not None and f.pressure.shape == (6, 14)
    assert f.pressure.sum() == pytest.approx(2.0, abs=0.05)
    diag = s.diagnostics()
    assert diag["matrix"].startswith("6 x 14") and diag["firmware"] == "1.5" and diag["serial"] == 614001
    assert diag["temperature_c"] == pytest.approx(31.5, abs=0.5) and diag["connected"]
    assert 80 < s.rate_hz <= 110 or s.frames > 20


@pytest.mark.parametrize("crc_preamble,big", [(True, False), (False, True), (False, False), (True, True)])
def test_asymmetric_pattern_through_the_wire(rig, crc_preamble, big):
    """One lit native cell and an L-shaped load arrive where the documented mapping puts them,
    for both CRC conventions and both cell byte orders (device and host configured alike)."""
    fmt = wp.FrameFormat(crc_preamble, big)
    d, s = rig({"fmt": fmt}, crc_preamble=crc_preamble, big_endian_cells=big)
    load = np.zeros((6, 14))
    load[0, :] = 0.5  # row 0 ({s}y = -8.5 mm) fully loaded
    load[1:4, 0] = 1.0  # column 0 ({s}x = -22.1 mm), rows 1-3
    load[5, 13] = 2.0  # the opposite corner
    d.dev.set_pressure(load)
    f = newest(s)
    assert np.allclose(f.pressure, load, atol=0.002)
    # on the wire, native cell k = 6 j + i (x fastest, res_x = 6): the corner is the last cell
    native = d.dev.cellmap.to_native(d.dev.raw_counts())
    assert native[83] == d.dev.raw_counts()[5, 13] and native[1] == d.dev.raw_counts()[1, 0]


def test_mismatched_crc_convention_drops_everything(tmp_path):
    d = Device(tmp_path, fmt=wp.FrameFormat(crc_preamble=False))
    try:
        with pytest.raises(BackendError, match="cannot open"):
            WtsSensor(WtsParams(device=d.dev.device, calibration=None, reply_timeout_s=0.2))
    finally:
        d.close()


@pytest.mark.parametrize("kind", ["corrupt", "truncate"])
def test_corrupt_and_truncated_frames_dropped_and_counted(rig, kind):
    d, s = rig()
    d.dev.set_pressure(pattern("press", 2.0))
    assert newest(s, 0.2) is not None
    d.fault(kind, 4)
    time.sleep(0.2)
    f = newest(s, 0.2)
    diag = s.diagnostics()
    key = "crc_errors" if kind == "corrupt" else "truncated"
    assert diag[key] >= 3 and diag["dropped"] >= 4  # a truncated frame is cut where its CRC would be
    assert f is not None and np.isfinite(f.pressure).all()  # good frames keep flowing
    assert diag["connected"]


def test_lost_and_late_frames_leave_gaps_only(rig):
    d, s = rig()
    assert newest(s, 0.2) is not None
    n0 = s.frames
    t0 = time.monotonic()
    d.fault("loss", 10)
    time.sleep(0.3)
    sent = (time.monotonic() - t0) * 100.0  # frames the 100 Hz device sent meanwhile (a loaded sleep overshoots)
    got = s.frames - n0
    assert sent - 10 - 3 <= got <= sent - 10 + 2, (got, sent)  # 10 frames missing, the rest arrived
    d.fault("late", 120)
    time.sleep(0.06)
    assert s.diagnostics()["frame_age_ms"] > 40  # the loop's 50 ms watchdog will see the gap
    time.sleep(0.2)
    assert s.diagnostics()["frame_age_ms"] < 30


def test_unplug_is_reported_and_reopened(rig):
    d, s = rig(reopen_s=0.1)
    assert newest(s, 0.2) is not None
    d.fault("disconnect", 0.5)
    time.sleep(0.15)
    with pytest.raises(BackendError, match="unplugged"):
        s.poll()
    assert not s.diagnostics()["connected"] and "unplugged" in s.diagnostics()["state"]
    time.sleep(0.9)
    f = newest(s, 0.3)
    assert f is not None and s.diagnostics()["connected"] and s.reconnects == 1


def test_commands_tare_threshold_gain(rig):
    d, s = rig({"cell_offset_counts": 30.0})
    time.sleep(0.1)
    assert newest(s, 0.2).pressure.sum() > 0.5  # the offsets read as load
    assert "tare" in s.command("tare")
    time.sleep(0.1)
    assert newest(s, 0.2).pressure.sum() < 0.01
    assert s.diagnostics()["last_command"] == "tare: ok"
    s.command("threshold", value=40)
    s.command("gain", value=100)
    time.sleep(0.15)
    assert s.threshold == 40 and d.dev.threshold == 40 and s.frontend_gain == 100
    with pytest.raises(ValueError, match="0-4095"):
        s.command("threshold", value=9999)
    with pytest.raises(ValueError, match="unknown sensor command"):
        s.command("explode")


def test_zero_and_gain_calibration_saved_and_loaded(rig, tmp_path):
    d, s = rig({"cell_offset_counts": 40.0, "cell_gain_spread": 0.15, "seed": 3})
    time.sleep(0.1)
    s.command("zero", frames=20)
    time.sleep(0.4)
    assert "zero from 20 frames" in s.diagnostics()["last_command"]
    assert newest(s, 0.1).pressure.sum() < 0.05
    d.dev.set_pressure(pattern("plate", 3.0))
    time.sleep(0.1)
    before = newest(s, 0.1).pressure
    assert before.std() > 0.003  # uneven cells before the gain calibration
    s.command("calibrate", load_n=3.0, frames=20)
    time.sleep(0.4)
    after = newest(s, 0.1).pressure
    assert after.sum() == pytest.approx(3.0, abs=0.03) and after.std() < 0.001
    d.dev.set_pressure(pattern("press", 2.0))
    time.sleep(0.1)
    assert newest(s, 0.1).pressure.sum() == pytest.approx(2.0, rel=0.03)
    s.command("save")
    cal = Calibration.load(str(tmp_path / "cal.json"))
    assert np.allclose(cal.gain, s.cal.gain) and np.allclose(cal.zero, s.cal.zero)
    # loaded at start by the next driver on the same file
    s.close()
    s2 = WtsSensor(WtsParams(device=d.dev.device, calibration=str(tmp_path / "cal.json")))
    try:
        assert "loaded from" in s2.diagnostics()["calibration"]
        assert newest(s2, 0.2).pressure.sum() == pytest.approx(2.0, rel=0.03)
    finally:
        s2.close()


def test_gain_calibration_refused_without_a_plate(rig):
    d, s = rig()
    d.dev.set_pressure(pattern("press", 1.0))
    time.sleep(0.1)
    s.command("calibrate", load_n=1.0, frames=10)
    time.sleep(0.3)
    assert "refused" in s.diagnostics()["last_command"]
    with pytest.raises(ValueError, match="known load"):
        s.command("calibrate", load_n=-1)


def test_sensor_only_backend_runs_the_loop_paused(rig):
    """sensor-only: the same ControlLoop, no arm; frames reach the features, nothing moves."""
    from backends.hardware import HardwareBackend
    from console.runtime.loop import ControlLoop
    from console.tasks.presets import load_preset

    d, s = rig()
    b = HardwareBackend(None, s)
    assert b.name == "sensor-only" and not b.has_arm and b.paced_by_device
    loop = ControlLoop(b, load_preset("edge-servo"))
    loop.set_paused(True)
    d.dev.set_pressure(pattern("press", 2.0))
    loop.run(0.3)
    assert loop.frames > 15 and loop.features.force == pytest.approx(2.0, abs=0.1)
    assert loop.safety.state == "ok" and b.read_state().t == pytest.approx(0.3, abs=0.01)
    assert "calibration" in b.diagnostics()["wts"]
    assert "zeroing" in b.device_command({"op": "device", "target": "sensor", "action": "zero"})
    d.fault("disconnect", 0.3)
    loop.run(0.1)
    assert loop.safety.state == "hold" and "unplugged" in loop.safety.reason and not loop.safety.latched
    loop.run(0.8)
    assert loop.safety.state == "ok"


def test_sensor_process_relays_frames_commands_and_unplug(tmp_path):
    """WtsProcess: the same sensor read in a child process (as the hardware backends use it)."""
    from backends.wts_serial import WtsProcess

    d = Device(tmp_path)
    s = None
    try:
        d.dev.set_pressure(pattern("plate", 1.5))
        s = WtsProcess(WtsParams(device=d.dev.device, calibration=str(tmp_path / "cal.json"), reopen_s=0.1))
        f = newest(s, 0.5)
        assert f is not None and f.pressure.sum() == pytest.approx(1.5, abs=0.05)
        assert "sent" in s.command("zero", frames=10)
        with pytest.raises(ValueError, match="known load"):
            s.command("calibrate", load_n=0.0)
        with pytest.raises(ValueError, match="unknown sensor command"):
            s.command("explode")
        time.sleep(0.5)
        assert "zero from 10 frames" in s.diagnostics()["last_command"]
        d.fault("disconnect", 0.4)
        time.sleep(0.2)
        with pytest.raises(BackendError, match="unplugged"):
            s.poll()
        time.sleep(1.0)
        assert newest(s, 0.3) is not None and s.diagnostics()["reconnects"] == 1
    finally:
        if s is not None:
            s.close()
        d.close()
    assert s.proc.poll() is not None  # the child is gone


def _wait_for(cond, timeout_s=1.0):
    t_end = time.monotonic() + timeout_s
    while time.monotonic() < t_end and not cond():
        time.sleep(0.01)
    return cond()


def test_single_frame_reply_status_then_frame(rig):
    """The 0x20 reply is a status and, with status 0, a frame; a non-zero status comes alone and
    is reported in Weiss's words, never taken for a frame."""
    d, s = rig()
    d.dev.set_pressure(pattern("plate", 3.0))
    newest(s, 0.2)
    s.command("single_frame")
    assert _wait_for(lambda: s.last_command == "single frame: ok"), s.last_command
    f = newest(s, 0.1)
    assert f is not None and f.pressure.sum() == pytest.approx(3.0, abs=0.05)
    refused0 = s.refused
    d.fault("refuse", 1, 3)
    s.command("single_frame")
    assert _wait_for(lambda: "refused" in s.last_command), s.last_command
    assert s.last_command == "single frame: refused by the sensor: not initialized (status 3)"
    assert s.refused == refused0 + 1 and s.bad_frames == 0
    d.fault("refuse", 1, 16)
    s.command("temperature")
    assert _wait_for(lambda: "access denied" in s.last_command), s.last_command
    assert s.diagnostics()["refused"] == refused0 + 2


def test_single_frame_bytes():
    """Byte-exact: the emulated reply to 0x20 and the host's split of it."""
    frame = wp.encode_frame_payload(7, 0, np.arange(84))
    ok = b"\x00\x00" + frame
    assert wp.split_single_frame(ok) == (0, frame)
    assert wp.split_single_frame(b"\x04\x00") == (4, b"")
    assert wp.split_single_frame(b"\x04\x00" + frame) == (4, b"")  # a frame after an error is not taken
    with pytest.raises(wp.WtsProtocolError):
        wp.split_single_frame(b"\x00")


@pytest.mark.parametrize("mount", [(False, True, False), (True, True, True)])
def test_orientation_check_finds_the_mapping_and_saves_it(rig, tmp_path, mount):
    """A sensor whose native order is not the host's default: pressing one named corner says the
    mapping does not match, an adjacent one leaves a single mapping, which is applied and saved
    with the calibration; the next start maps the corners right."""
    d, s = rig({"cellmap": wp.CellMap(6, 14, *mount)})
    newest(s, 0.2)

    def press(corner):
        d.dev.set_pressure(pattern("corner", 1.5, corner=corner))
        newest(s, 0.1)
        s.command("orient", corner=corner)
        assert _wait_for(lambda: s.orientation["result"].startswith(f"pressed {corner}"), 2.0), s.last_command
        d.dev.set_pressure(pattern("none", 0.0))
        return s.orientation

    o = press("+x +y")
    assert o["matches"] is False and "does NOT match" in o["result"]
    o = press("-x +y")
    assert len(o["candidates"]) == 1, o
    s.command("orient_apply")
    assert s.cellmap == wp.CellMap(6, 14, *mount)
    assert "checked on the device" in s.diagnostics()["mapping"]
    s.command("save")
    saved = json.loads((tmp_path / "cal.json").read_text())
    assert saved["cellmap"] == dict(zip(("x_fastest", "flip_rows", "flip_cols"), mount))
    s.close()
    s2 = WtsSensor(WtsParams(device=d.dev.device, calibration=str(tmp_path / "cal.json")))
    try:
        assert s2.cellmap == wp.CellMap(6, 14, *mount) and "calibration file" in s2.diagnostics()["mapping"]
        d.dev.set_pressure(pattern("corner", 1.5, corner="+x -y"))
        f = newest(s2, 0.3)
        assert np.unravel_index(np.argmax(f.pressure), f.pressure.shape) == (0, 13)
    finally:
        s2.close()


def test_orientation_check_without_a_press_and_bad_corners(rig):
    d, s = rig()
    newest(s, 0.2)
    s.command("orient", corner="-x -y")
    assert _wait_for(lambda: "no press seen" in s.orientation["result"], 2.0), s.last_command
    with pytest.raises(ValueError, match="press a named corner first"):
        s.command("orient_apply")
    with pytest.raises(ValueError, match="unknown corner"):
        s.command("orient", corner="top left")
    d.dev.set_pressure(pattern("corner", 1.5, corner="-x -y"))
    newest(s, 0.1)
    s.command("orient", corner="-x -y")
    assert _wait_for(lambda: s.orientation["matches"] is True, 2.0), s.orientation
    s.command("orient_apply")  # the default mapping matches: kept
    assert s.cellmap == wp.CellMap(6, 14)
