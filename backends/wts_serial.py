"""The Weiss WTS-0614 over a serial port (pyserial), host side (docs/method.md §8, §9).

``WtsSensor(WtsParams(device=...))`` opens the port, asks the sensor for its matrix info,
type, system info, temperature, threshold and front-end gain, and starts periodic frames at
``rate_hz``. A reader thread cuts the byte stream into frames (``backends/wts_protocol.py``),
turns each tactile frame into newtons on the console's (6, 14) array and keeps the newest one;
``poll()`` returns it once. Frame-level faults never reach the controller:

- a corrupt (CRC) or truncated frame is dropped and counted (``diagnostics()``), the parser
  resynchronises on the next preamble;
- an unplugged port (read or write error, the device node gone) is reported (``poll`` raises
  ``BackendError`` with the reason, so the control loop holds and the console says why) and
  reopened every ``reopen_s`` until the sensor answers again; the frames then resume;
- a sensor that stops streaming while connected is asked to start again after 0.5 s.

Raw counts to newtons, per cell (``Calibration``): ``N = gain * max(raw - zero, 0)``, with
``zero`` in counts and ``gain`` in N per count; the default gain maps full scale (4095) to the
cell's saturation (2.9 N) and the default zero is 0. ``zero`` comes from the mean of unloaded
frames, ``gain`` from a known load: a flat plate of F newtons over the whole pad loads every
cell with F / 84, so ``gain = (F / 84) / mean(raw - zero)`` for each cell that responds (the
others keep the mean gain). The calibration is a JSON file, loaded at start if it exists.

Sensor commands from the console (``command``) never wait for the sensor: the reader thread
sends them and reports the reply in ``diagnostics()["last_command"]``.

The native-to-array mapping and the two framing choices (CRC start, cell byte order) are
``WtsParams`` fields: documented, configurable choices until checked on a device (docs/bringup.md).
"""
from __future__ import annotations

import dataclasses
import gc
import json
import os
import queue
import select
import signal
import struct
import subprocess
import sys
import threading
import time
from dataclasses import dataclass
from multiprocessing import shared_memory
from pathlib import Path

import numpy as np

from backends import wts_protocol as wp
from console.model.robot import CELL_SATURATION_N, N_COLS, N_ROWS
from console.runtime import rt
from console.runtime.backend import BackendError, TactileFrame

DEFAULT_GAIN = CELL_SATURATION_N / wp.FULL_SCALE  # N per count: full scale = saturation
ORIENT_MIN_COUNTS = 150  # a corner press must raise its cell this far above zero
DEFAULT_CALIBRATION = os.path.join(os.environ.get("XDG_CONFIG_HOME", os.path.expanduser("~/.config")),
                                   "tactile-console", "wts0614-calibration.json")


@dataclass
class WtsParams:
    device: str
    baud: int = 115200
    rate_hz: float = 100.0
    crc_preamble: bool = True  # CRC over preamble + id + size + payload (False: from the id byte)
    big_endian_cells: bool = False
    x_fastest: bool = True  # native cell order (CellMap)
    flip_rows: bool = False
    flip_cols: bool = False
    threshold: int | None = None  # counts (0x34); None leaves the sensor's own
    frontend_gain: int | None = None  # 0x36; None leaves the sensor's own
    calibration: str | None = DEFAULT_CALIBRATION
    reopen_s: float = 0.5
    reply_timeout_s: float = 0.5
    temperature_every_s: float = 2.0
    restart_after_s: float = 0.5  # connected but silent: start the periodic frames again


class Calibration:
    """Per-cell zero (counts) and gain (N per count) on the (6, 14) array."""

    def __init__(self, zero: np.ndarray | None = None, gain: np.ndarray | None = None, note: str = "default",
                 cellmap: dict | None = None):
        self.zero = np.zeros((N_ROWS, N_COLS)) if zero is None else np.asarray(zero, float).reshape(N_ROWS, N_COLS)
        self.gain = np.full((N_ROWS, N_COLS), DEFAULT_GAIN) if gain is None else np.asarray(gain, float).reshape(N_ROWS, N_COLS)
        self.note = note
        # the native-to-array mapping checked on this device (x_fastest, flip_rows, flip_cols), if any
        self.cellmap = cellmap

    def to_newton(self, raw: np.ndarray) -> np.ndarray:
        return np.maximum(raw - self.zero, 0.0) * self.gain

    def to_dict(self) -> dict:
        return {"sensor": "WTS-0614", "shape": [N_ROWS, N_COLS], "note": self.note, "cellmap": self.cellmap,
                "zero_counts": np.round(self.zero, 3).tolist(), "gain_n_per_count": self.gain.tolist(),
                "saved": time.strftime("%Y-%m-%d %H:%M:%S")}

    def save(self, path: str) -> None:
        Path(path).parent.mkdir(parents=True, exist_ok=True)
        tmp = f"{path}.tmp"
        with open(tmp, "w") as f:
            json.dump(self.to_dict(), f, indent=1)
        os.replace(tmp, path)

    @classmethod
    def load(cls, path: str) -> "Calibration":
        with open(path) as f:
            d = json.load(f)
        zero, gain = np.asarray(d["zero_counts"], float), np.asarray(d["gain_n_per_count"], float)
        if zero.shape != (N_ROWS, N_COLS) or gain.shape != (N_ROWS, N_COLS) or not (
                np.isfinite(zero).all() and np.isfinite(gain).all() and (gain > 0).all()):
            raise ValueError(f"{path}: not a (6, 14) calibration with finite zeros and positive gains")
        cm = d.get("cellmap")
        if cm is not None and (not isinstance(cm, dict) or set(cm) != {"x_fastest", "flip_rows", "flip_cols"}
                               or not all(isinstance(v, bool) for v in cm.values())):
            raise ValueError(f"{path}: cellmap must name x_fastest, flip_rows and flip_cols as true or false")
        return cls(zero, gain, f"loaded from {path} ({d.get('note', '')}, saved {d.get('saved', '?')})", cm)


class _Disconnected(Exception):
    pass


class WtsSensor:
    """The sensor half of a hardware backend: ``poll()``, ``command()``, ``diagnostics()``."""

    def __init__(self, params: WtsParams, on_frame=None):
        """``on_frame(frame)`` is called in the reader thread for every new frame."""
        import serial  # lazy: pyserial, only the hardware backends need it

        self._on_frame_cb = on_frame
        self._serial_mod = serial
        self.p = params
        self.fmt = wp.FrameFormat(params.crc_preamble, params.big_endian_cells)
        self.parser = wp.FrameParser(self.fmt)
        self.cellmap = wp.CellMap(6, 14, params.x_fastest, params.flip_rows, params.flip_cols)
        self.cal = Calibration()
        self.cal_error = ""
        if params.calibration and os.path.exists(params.calibration):
            try:
                self.cal = Calibration.load(params.calibration)
            except (OSError, ValueError, KeyError) as e:
                self.cal_error = f"calibration file not used: {e}"
        self.mapping_source = "the calibration file" if self.cal.cellmap else "command-line flags"
        self._reset_orientation()
        self.ser = None
        self.connected = False
        self.error = ""
        self.info: wp.MatrixInfo | None = None
        self.sensor_type = ""
        self.system: dict = {}
        self.temperature_c = float("nan")
        self.threshold: int | None = None
        self.frontend_gain: int | None = None
        self.frames = 0
        self.reconnects = 0
        self.bad_frames = 0  # frames of the wrong size for the matrix
        self._orient_collect: dict | None = None
        self.refused = 0  # command replies with a non-zero status
        self.last_command = ""
        self.last_raw = np.zeros((N_ROWS, N_COLS))
        self._newest: TactileFrame | None = None
        self._polled_seq = 0
        self._last_frame_wall = 0.0
        self._rate_n, self._rate_t, self.rate_hz = 0, time.monotonic(), 0.0
        self._requests: queue.Queue = queue.Queue()
        self._pending: dict[int, tuple[str, float]] = {}
        self._collect: dict | None = None
        self._stop = threading.Event()
        self._sync_wait: dict[int, bytes] = {}
        try:
            self._open()
        except (_Disconnected, OSError, self._serial_mod.SerialException) as e:
            self._close_port()
            raise BackendError(f"WTS: cannot open {params.device}: {e}") from None
        self._thread = threading.Thread(target=self._reader, name="wts-reader", daemon=True)
        self._thread.start()

    # -- the port --------------------------------------------------------------------------
    def _open(self) -> None:
        s = self._serial_mod
        self.ser = s.Serial(self.p.device, self.p.baud, timeout=0.005, write_timeout=0.2)
        self.parser = wp.FrameParser(self.fmt) if self.parser is None else self.parser
        self.parser.buf.clear()
        self._write(*wp.cmd_stop_periodic())
        time.sleep(0.02)
        self.ser.reset_input_buffer()
        st, rest = self._request_sync(*wp.cmd_matrix_info())
        if st:
            raise _Disconnected(f"matrix info refused: {wp.status_text(st)}")
        info = wp.parse_matrix_info(rest)
        choice = self.cal.cellmap or {"x_fastest": self.p.x_fastest, "flip_rows": self.p.flip_rows,
                                      "flip_cols": self.p.flip_cols}
        cm = wp.CellMap(info.res_x, info.res_y, **choice)
        if cm.shape != (N_ROWS, N_COLS):
            raise BackendError(f"WTS: the sensor reports a {info.res_x} x {info.res_y} matrix, "
                               f"not the WTS-0614's {N_ROWS} x {N_COLS}")
        self.info, self.cellmap = info, cm
        for cmd, fn in ((wp.cmd_sensor_type(), self._got_type), (wp.cmd_system_info(), self._got_sysinfo),
                        (wp.cmd_temperature(), self._got_temperature)):
            try:
                st, rest = self._request_sync(*cmd)
                if st == 0:
                    fn(rest)
            except (TimeoutError, wp.WtsProtocolError):
                pass  # optional information
        if self.p.threshold is not None:
            self._request_sync(*wp.cmd_set_threshold(self.p.threshold))
        if self.p.frontend_gain is not None:
            self._request_sync(*wp.cmd_set_gain(self.p.frontend_gain))
        for cmd, name in ((wp.cmd_get_threshold(), "threshold"), (wp.cmd_get_gain(), "frontend_gain")):
            try:
                st, rest = self._request_sync(*cmd)
                if st == 0 and rest:
                    setattr(self, name, struct.unpack_from("<H" if name == "threshold" else "<B", rest)[0])
            except (TimeoutError, wp.WtsProtocolError, struct.error):
                pass
        st, _ = self._request_sync(*wp.cmd_start_periodic(max(1, round(1000.0 / self.p.rate_hz))))
        if st:
            raise _Disconnected(f"start of periodic frames refused: {wp.status_text(st)}")
        self.connected, self.error = True, ""
        self._last_frame_wall = time.monotonic()
        self._t_temp = time.monotonic()

    def _close_port(self) -> None:
        if self.ser is not None:
            try:
                self.ser.close()
            except Exception:
                pass
        self.ser = None

    def _write(self, cmd_id: int, payload: bytes = b"") -> None:
        if self.ser is None:
            raise _Disconnected("port closed")
        self.ser.write(wp.encode_frame(cmd_id, payload, self.fmt))

    def _read_some(self) -> bytes:
        ser = self.ser
        if ser is None:
            raise _Disconnected("port closed")
        data = ser.read(max(1, ser.in_waiting))
        if not data and not os.path.exists(self.p.device):
            raise _Disconnected(f"{self.p.device} disappeared")
        return data

    def _request_sync(self, cmd_id: int, payload: bytes) -> tuple[int, bytes]:
        """Send a command and read until its reply (frames meanwhile are processed as usual)."""
        self._write(cmd_id, payload)
        t_end = time.monotonic() + self.p.reply_timeout_s
        while time.monotonic() < t_end:
            for fid, pl in self.parser.feed(self._read_some()):
                if fid == cmd_id:
                    return wp.split_status(pl)
                self._dispatch(fid, pl)
        raise TimeoutError(f"no reply to command 0x{cmd_id:02x} within {self.p.reply_timeout_s:.1f} s")

    # -- the reader thread ---------------------------------------------------------------------
    def _reader(self) -> None:
        serial = self._serial_mod
        while not self._stop.is_set():
            if not self.connected:
                self._stop.wait(self.p.reopen_s)
                if self._stop.is_set():
                    return
                try:
                    self._open()
                    self.reconnects += 1
                except (_Disconnected, OSError, TimeoutError, serial.SerialException, wp.WtsProtocolError) as e:
                    self._close_port()
                    self.error = f"unplugged ({e}); reopening every {self.p.reopen_s:g} s"
                except BackendError as e:
                    self._close_port()
                    self.error = str(e)
                continue
            try:
                self._service()
            except (_Disconnected, OSError, serial.SerialException) as e:
                self.connected = False
                self._close_port()
                self.error = f"unplugged ({e}); reopening every {self.p.reopen_s:g} s"

    def _service(self) -> None:
        data = self._read_some()
        if data:
            for fid, pl in self.parser.feed(data):
                self._dispatch(fid, pl)
        now = time.monotonic()
        while True:
            try:
                name, cmd_id, payload = self._requests.get_nowait()
            except queue.Empty:
                break
            self._write(cmd_id, payload)
            self._pending[cmd_id] = (name, now)
        for cid, (name, t) in list(self._pending.items()):
            if now - t > self.p.reply_timeout_s:
                del self._pending[cid]
                self.last_command = f"{name}: no reply within {self.p.reply_timeout_s:.1f} s"
        if now - self._t_temp > self.p.temperature_every_s:
            self._t_temp = now
            self._write(*wp.cmd_temperature())
            self._pending.setdefault(wp.ID_TEMPERATURE, ("temperature", now))
        if now - self._last_frame_wall > self.p.restart_after_s:
            self._last_frame_wall = now
            self._write(*wp.cmd_start_periodic(max(1, round(1000.0 / self.p.rate_hz))))

    def _dispatch(self, fid: int, payload: bytes) -> None:
        if fid == wp.ID_FRAME:
            self._on_frame(payload)
            return
        if fid == wp.ID_READ_FRAME:  # a command reply: status, then the frame if the status is 0
            name = self._pending.pop(fid, ("single frame", 0.0))[0]
            try:
                st, frame = wp.split_single_frame(payload)
            except wp.WtsProtocolError:
                self.bad_frames += 1
                return
            if st:
                self.refused += 1
                self.last_command = f"{name}: refused by the sensor: {wp.status_text(st)} (status {st})"
                return
            self._on_frame(frame)
            self.last_command = f"{name}: ok"
            return
        try:
            st, rest = wp.split_status(payload)
        except wp.WtsProtocolError:
            return
        name = self._pending.pop(fid, (f"0x{fid:02x}", 0.0))[0]
        ok = st == 0
        if not ok:
            self.refused += 1
        try:
            if fid == wp.ID_TEMPERATURE and ok:
                self._got_temperature(rest)
                return
            if fid == wp.ID_GET_THRESHOLD and ok:
                self.threshold = struct.unpack_from("<H", rest)[0]
            elif fid == wp.ID_GET_GAIN and ok:
                self.frontend_gain = rest[0]
            elif fid == wp.ID_MATRIX_INFO and ok:
                self.info = wp.parse_matrix_info(rest)
        except (struct.error, IndexError, wp.WtsProtocolError):
            pass
        if fid != wp.ID_START_PERIODIC or name != "0x21" or not ok:
            self.last_command = f"{name}: {wp.status_text(st)}" + ("" if ok else f" (status {st})")

    def _on_frame(self, payload: bytes) -> None:
        try:
            _, _, values = wp.parse_frame_payload(payload, self.info.cells, self.fmt.big_endian_cells)
        except wp.WtsProtocolError:
            self.bad_frames += 1
            return
        raw = self.cellmap.to_array(values).astype(float)
        self.last_raw = raw
        o = self._orient_collect
        if o is not None:
            o["sum"] += values - self.cellmap.to_native(self.cal.zero)
            o["n"] += 1
            if o["n"] >= o["want"]:
                self._orient_collect = None
                self._finish_orientation(o)
        c = self._collect
        if c is not None:
            c["sum"] += raw
            c["n"] += 1
            if c["n"] >= c["want"]:
                self._collect = None
                self._finish_calibration(c)
        now = time.monotonic()
        self.frames += 1
        self._last_frame_wall = now
        self._rate_n += 1
        if now - self._rate_t >= 1.0:
            self.rate_hz = self._rate_n / (now - self._rate_t)
            self._rate_n, self._rate_t = 0, now
        self._newest = TactileFrame(now, self.frames, self.cal.to_newton(raw))
        if self._on_frame_cb is not None:
            self._on_frame_cb(self._newest)

    def _reset_orientation(self) -> None:
        self._orient_candidates = wp.all_cellmaps(self.cellmap.res_x, self.cellmap.res_y)
        self.orientation = {"presses": [], "lit": None, "at": "", "matches": None, "candidates": [], "result": ""}

    def _got_type(self, rest: bytes) -> None:
        self.sensor_type = rest.split(b"\0", 1)[0].decode("ascii", "replace")

    def _got_sysinfo(self, rest: bytes) -> None:
        self.system = wp.parse_system_info(rest)

    def _got_temperature(self, rest: bytes) -> None:
        self.temperature_c = wp.parse_temperature(rest)

    # -- orientation: which native cell is which corner ---------------------------------------------------
    def _finish_orientation(self, o: dict) -> None:
        """The cell that lit under the press of ``o["corner"]``: does the mapping in use put it at
        that corner, and which of the eight mappings do so for every press since the reset."""
        mean = o["sum"] / o["n"]
        lit = int(np.argmax(mean))
        corner = o["corner"]
        if mean[lit] < ORIENT_MIN_COUNTS:
            self.orientation["result"] = (f"{corner}: no press seen (strongest cell {mean[lit]:.0f} counts above zero, "
                                          f"needs {ORIENT_MIN_COUNTS}); press the corner cell firmly and try again")
            self.last_command = f"orientation: {self.orientation['result']}"
            return
        res_x, res_y = self.cellmap.res_x, self.cellmap.res_y
        at = wp.corner_at(self.cellmap, lit) or "no corner"
        keep = [c for c in self._orient_candidates if wp.corner_at(c, lit) == corner]
        self._orient_candidates = keep
        nx, ny = (lit % res_x, lit // res_x) if self.cellmap.x_fastest else (lit // res_y, lit % res_y)
        ok = at == corner
        self.orientation.update(
            presses=self.orientation["presses"] + [corner], lit=lit, at=at, matches=ok,
            candidates=[wp.describe_cellmap(c) for c in keep],
            result=(f"pressed {corner}: native cell {lit} lit; the mapping in use puts it at "
                    + (f"{at}: matches" if ok else f"{at}: does NOT match")
                    + f"; mappings that match every press so far: {len(keep)}"
                    + ("" if len(keep) != 2 else " (press an adjacent corner to tell them apart)")))
        self.last_command = f"orientation: {self.orientation['result']}"

    def _apply_orientation(self) -> str:
        keep = self._orient_candidates
        cur = self.cellmap
        if len(keep) == 8 or not self.orientation["presses"]:
            raise ValueError("press a named corner first (Check the pressed corner)")
        if not keep:
            raise ValueError("no mapping matches all the presses: reset and press the corners again")
        if len(keep) > 1 and cur not in keep:
            raise ValueError(f"{len(keep)} mappings match the presses so far: press an adjacent corner too")
        chosen = cur if cur in keep else keep[0]
        # the per-cell zero and gain follow their cells into the new order
        self.cal.zero = chosen.to_array(cur.to_native(self.cal.zero))
        self.cal.gain = chosen.to_array(cur.to_native(self.cal.gain))
        self.cellmap = chosen
        self.cal.cellmap = {"x_fastest": chosen.x_fastest, "flip_rows": chosen.flip_rows, "flip_cols": chosen.flip_cols}
        self.mapping_source = "checked on the device (save the calibration to keep it)"
        return f"mapping in use: {wp.describe_cellmap(chosen)}; saved with the calibration on Save"

    # -- calibration ------------------------------------------------------------------------------
    def _finish_calibration(self, c: dict) -> None:
        mean = c["sum"] / c["n"]
        if c["kind"] == "zero":
            self.cal = Calibration(mean, self.cal.gain, f"zeroed on {c['n']} unloaded frames")
            self.last_command = f"per-cell zero from {c['n']} frames: mean {mean.mean():.1f} counts"
            return
        load = c["load_n"]
        resp = mean - self.cal.zero
        ok = resp > 20.0  # counts: a cell the plate really loads
        if ok.sum() < 0.5 * N_ROWS * N_COLS:
            self.last_command = (f"gain calibration refused: only {int(ok.sum())} of {N_ROWS * N_COLS} cells respond "
                                 f"to the {load:g} N load (place a flat plate over the whole pad)")
            return
        gain = np.where(ok, (load / (N_ROWS * N_COLS)) / np.where(ok, resp, 1.0), np.nan)
        gain = np.where(ok, gain, np.nanmean(gain))
        self.cal = Calibration(self.cal.zero, gain, f"gains from a {load:g} N plate over {c['n']} frames")
        self.last_command = (f"per-cell gain from {load:g} N: {int(ok.sum())} cells, gain spread "
                             f"{100 * gain.std() / gain.mean():.1f} %")

    # -- the sensor half of a backend ----------------------------------------------------------------
    def poll(self) -> TactileFrame | None:
        if not self.connected:
            raise BackendError(f"WTS {self.p.device} {self.error or 'not connected'}")
        f = self._newest
        if f is None or f.seq == self._polled_seq:
            return None
        self._polled_seq = f.seq
        return f

    def command(self, action: str, **args) -> str:
        """Operator commands: tare, zero, calibrate (load_n), save, load, reset_calibration,
        threshold (value), gain (value), single_frame, temperature. Never waits for the sensor."""
        if action in ("tare", "threshold", "gain", "single_frame", "temperature", "matrix_info", "orient") and not self.connected:
            raise ValueError(f"the sensor is not connected ({self.error})")
        frames = int(args.get("frames") or 50)
        if action == "tare":
            self._requests.put(("tare", *wp.cmd_tare(True)))
            return "tare sent to the sensor"
        if action == "threshold":
            self._requests.put(("threshold", *wp.cmd_set_threshold(int(_num(args.get("value"), "threshold")))))
            self._requests.put(("threshold", *wp.cmd_get_threshold()))
            return "threshold sent"
        if action == "gain":
            self._requests.put(("front-end gain", *wp.cmd_set_gain(int(_num(args.get("value"), "gain")))))
            self._requests.put(("front-end gain", *wp.cmd_get_gain()))
            return "front-end gain sent"
        if action == "single_frame":
            self._requests.put(("single frame", *wp.cmd_read_frame()))
            return "single frame requested"
        if action == "temperature":
            self._requests.put(("temperature", *wp.cmd_temperature()))
            return "temperature requested"
        if action == "matrix_info":
            self._requests.put(("matrix info", *wp.cmd_matrix_info()))
            return "matrix info requested"
        if action == "orient":
            corner = str(args.get("corner"))
            if corner not in wp.CORNERS:
                raise ValueError(f"unknown corner {corner!r}; valid: {', '.join(wp.CORNERS)}")
            n = self.cellmap.res_x * self.cellmap.res_y
            self._orient_collect = {"corner": corner, "want": int(args.get("frames") or 20), "n": 0, "sum": np.zeros(n)}
            self.last_command = f"orientation: keep pressing {corner} ({self._orient_collect['want']} frames)"
            return self.last_command
        if action == "orient_apply":
            self.last_command = f"orientation: {self._apply_orientation()}"
            return self.last_command
        if action == "orient_reset":
            self._reset_orientation()
            self.last_command = "orientation: presses forgotten"
            return self.last_command
        if action == "zero":
            self._collect = {"kind": "zero", "want": frames, "n": 0, "sum": np.zeros((N_ROWS, N_COLS))}
            self.last_command = f"zeroing: averaging {frames} unloaded frames"
            return self.last_command
        if action == "calibrate":
            load = _num(args.get("load_n"), "known load")
            if not 0.05 <= load <= 0.9 * CELL_SATURATION_N * N_ROWS * N_COLS:
                raise ValueError(f"known load must be within 0.05-{0.9 * CELL_SATURATION_N * N_ROWS * N_COLS:.0f} N, got {load:g}")
            self._collect = {"kind": "gain", "want": frames, "n": 0, "sum": np.zeros((N_ROWS, N_COLS)), "load_n": load}
            self.last_command = f"gain calibration: averaging {frames} frames under {load:g} N"
            return self.last_command
        if action == "save":
            path = args.get("path") or self.p.calibration
            if not path:
                raise ValueError("no calibration file given (--wts-calibration)")
            try:
                self.cal.save(path)
            except OSError as e:
                raise ValueError(f"cannot save the calibration to {path}: {e}") from None
            self.last_command = f"calibration saved to {path}"
            return self.last_command
        if action == "load":
            path = args.get("path") or self.p.calibration
            try:
                self.cal = Calibration.load(path)
            except (OSError, ValueError, KeyError) as e:
                raise ValueError(f"cannot load the calibration: {e}") from None
            if self.cal.cellmap:
                self.cellmap = wp.CellMap(self.cellmap.res_x, self.cellmap.res_y, **self.cal.cellmap)
                self.mapping_source = "the calibration file"
                self._reset_orientation()
            self.last_command = self.cal.note
            return self.last_command
        if action == "reset_calibration":
            self.cal = Calibration(cellmap=self.cal.cellmap)  # the checked mapping stays: it is the device's
            self.last_command = "calibration reset to the default (zero 0, full scale = 2.9 N)"
            return self.last_command
        raise ValueError(f"unknown sensor command {action!r}")

    def diagnostics(self) -> dict:
        i = self.info
        age = (time.monotonic() - self._last_frame_wall) * 1e3 if self.frames else None
        return {
            "device": self.p.device, "connected": self.connected,
            "state": "streaming" if self.connected else (self.error or "not connected"),
            "matrix": f"{i.res_x} x {i.res_y}, cells {i.cell_width_mm:.2f} x {i.cell_height_mm:.2f} mm, "
                      f"full scale {i.full_scale}" if i else "?",
            "type": self.sensor_type, "firmware": self.system.get("firmware", "?"),
            "serial": self.system.get("serial", "?"),
            "temperature_c": None if np.isnan(self.temperature_c) else round(self.temperature_c, 1),
            "threshold": self.threshold, "frontend_gain": self.frontend_gain,
            "frames": self.frames, "rate_hz": round(self.rate_hz, 1),
            "frame_age_ms": None if age is None else round(age, 1),
            "crc_errors": self.parser.crc_errors, "truncated": self.parser.truncated,
            "dropped": self.parser.dropped + self.bad_frames, "reconnects": self.reconnects,
            "refused": self.refused, "full_scale": i.full_scale if i else wp.FULL_SCALE, "gain_max": wp.GAIN_MAX,
            "calibration": self.cal.note + (f"; {self.cal_error}" if self.cal_error else ""),
            "calibration_file": self.p.calibration or "",
            "mapping": f"{wp.describe_cellmap(self.cellmap)} (from {self.mapping_source})",
            "orientation": self.orientation["result"], "corners": list(wp.CORNERS),
            "last_command": self.last_command,
        }

    def close(self) -> None:
        self._stop.set()
        t = getattr(self, "_thread", None)
        if t is not None and t.is_alive() and t is not threading.current_thread():
            t.join(1.0)
        try:
            if self.ser is not None and self.connected:
                self._write(*wp.cmd_stop_periodic())
        except Exception:
            pass
        self._close_port()
        self.connected = False


def _num(v, name: str) -> float:
    try:
        x = float(v)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a number, got {v!r}") from None
    if not np.isfinite(x):
        raise ValueError(f"{name} must be finite")
    return x


# -- the sensor in its own process --------------------------------------------------------------
_OFF_SEQ, _OFF_T, _OFF_CONN, _OFF_P, _OFF_ERR = 0, 8, 16, 64, 64 + 8 * N_ROWS * N_COLS
_ERR_LEN = 400
_SHM_SIZE = _OFF_ERR + _ERR_LEN + 8
COMMANDS = ("tare", "zero", "calibrate", "save", "load", "reset_calibration", "threshold", "gain",
            "single_frame", "temperature", "matrix_info", "orient", "orient_apply", "orient_reset")


def check_command(action: str, args: dict) -> None:
    """Refuse a bad sensor command at once (the sensor process runs it later)."""
    if action not in COMMANDS:
        raise ValueError(f"unknown sensor command {action!r}; valid: {', '.join(COMMANDS)}")
    if action == "orient" and args.get("corner") not in wp.CORNERS:
        raise ValueError(f"unknown corner {args.get('corner')!r}; valid: {', '.join(wp.CORNERS)}")
    if action == "calibrate":
        load = _num(args.get("load_n"), "known load")
        top = 0.9 * CELL_SATURATION_N * N_ROWS * N_COLS
        if not 0.05 <= load <= top:
            raise ValueError(f"known load must be within 0.05-{top:.0f} N, got {load:g}")
    if action == "threshold" and not 0 <= _num(args.get("value"), "threshold") <= wp.FULL_SCALE:
        raise ValueError(f"threshold must be within 0-{wp.FULL_SCALE} counts, got {args.get('value')!r}")
    if action == "gain" and not 0 <= _num(args.get("value"), "gain") <= wp.GAIN_MAX:
        raise ValueError(f"front-end gain must be within 0-{wp.GAIN_MAX}, got {args.get('value')!r}")


class WtsProcess:
    """``WtsSensor`` in a child process: the control loop's process keeps no serial thread.

    A reader thread beside a 1 kHz loop shares its interpreter lock: measured on the 2-core
    machine, the loop then missed FRI packets while the thread parsed or reopened the port, and
    the thread itself waited up to 300 ms. Here the child reads the port, and the newest frame
    crosses in shared memory under a sequence counter (odd while written); commands go through a
    pipe (checked here at once, replies in ``diagnostics()["last_command"]``), and the child sends
    its diagnostics ten times a second. The interface is ``WtsSensor``'s.
    """

    def __init__(self, params: WtsParams, start_timeout_s: float = 20.0):

        self.p = params
        self._shm = shared_memory.SharedMemory(create=True, size=_SHM_SIZE)
        self._shm.buf[:_SHM_SIZE] = bytes(_SHM_SIZE)
        self._hdr = np.ndarray((3,), np.uint64, self._shm.buf, 0)
        self._t = np.ndarray((1,), np.float64, self._shm.buf, _OFF_T)
        self._p = np.ndarray((N_ROWS, N_COLS), np.float64, self._shm.buf, _OFF_P)
        self._polled = 0
        self._polls = 0
        self._diag: dict = {}
        # a subprocess, not multiprocessing: the console's control process is daemonic
        root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
        env = dict(os.environ, PYTHONPATH=os.pathsep.join(filter(None, [root, os.environ.get("PYTHONPATH")])))
        self.proc = subprocess.Popen([sys.executable, "-m", "backends.wts_serial", self._shm.name,
                                      json.dumps(dataclasses.asdict(params))], stdin=subprocess.PIPE,
                                     stdout=subprocess.PIPE, env=env, cwd=root)
        self._conn = _Lines(self.proc.stdout.fileno(), self.proc.stdin.fileno())
        t_end = time.monotonic() + start_timeout_s
        msg = None
        try:
            while time.monotonic() < t_end:
                if self._conn.poll(0.1):
                    msg = self._conn.recv()
                    break
        except EOFError:  # the child ended without a word
            msg = {"error": f"WTS: the sensor process ended (exit code {self.proc.wait(5)}) before it reported"}
        if not msg or "error" in msg:
            self.close()
            raise BackendError((msg or {}).get("error") or f"WTS: the sensor process did not start within {start_timeout_s:.0f} s")
        self._diag = msg.get("diag", {})

    def poll(self) -> TactileFrame | None:
        self._polls += 1
        if self._polls % 100 == 0:  # keep the child's diagnostics pipe drained
            self.diagnostics()
        hdr = self._hdr
        for _ in range(100):
            s1 = int(hdr[0])
            if s1 & 1:
                continue
            connected = bool(hdr[2])
            if not connected:
                err = bytes(self._shm.buf[_OFF_ERR:_OFF_ERR + _ERR_LEN]).split(b"\0", 1)[0].decode("utf-8", "replace")
                raise BackendError(f"WTS {self.p.device} {err or 'not connected'}")
            n = int(hdr[1])
            if n == self._polled:
                return None
            p = self._p.copy()
            t = float(self._t[0])
            if int(hdr[0]) == s1:
                self._polled = n
                return TactileFrame(t, n, p)
        return None

    def command(self, action: str, **args) -> str:
        check_command(action, args)
        if self.proc.poll() is not None:
            raise ValueError("the sensor process is not running")
        self._conn.send({"cmd": action, "args": args})
        return f"sensor: {action} sent"

    def diagnostics(self) -> dict:
        try:
            while self._conn.poll():
                msg = self._conn.recv()
                if "diag" in msg:
                    self._diag = msg["diag"]
        except (EOFError, OSError):
            pass
        d = dict(self._diag)
        if self.proc.poll() is not None:
            d["state"], d["connected"] = "the sensor process stopped", False
        return d

    def close(self) -> None:

        try:
            if self.proc.poll() is None:
                self._conn.send({"cmd": "quit"})
                self.proc.wait(2.0)
        except (OSError, ValueError, subprocess.TimeoutExpired):
            pass
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait(1.0)
        for f in (self.proc.stdin, self.proc.stdout):
            try:
                f.close()
            except OSError:
                pass
        for a in ("_hdr", "_t", "_p"):
            setattr(self, a, None)
        try:
            self._shm.close()
            self._shm.unlink()
        except (FileNotFoundError, BufferError):
            pass


class _Lines:
    """JSON messages, one per line, over a pair of pipe file descriptors (never blocks on read)."""

    def __init__(self, rfd: int, wfd: int):
        self.rfd, self.wfd = rfd, wfd
        os.set_blocking(rfd, False)
        self._buf = b""
        self._msgs: list[dict] = []

    def send(self, msg: dict) -> None:
        data = (json.dumps(msg, default=str) + "\n").encode()
        while data:
            n = os.write(self.wfd, data)
            data = data[n:]

    def _fill(self) -> None:
        """Read what the pipe holds and split it into messages; a closed pipe still yields its last lines."""
        closed = False
        while True:
            try:
                chunk = os.read(self.rfd, 65536)
            except BlockingIOError:
                break
            if not chunk:
                closed = True
                break
            self._buf += chunk
        while b"\n" in self._buf:
            line, self._buf = self._buf.split(b"\n", 1)
            if line.strip():
                self._msgs.append(json.loads(line))
        if closed and not self._msgs:
            raise EOFError("pipe closed")

    def poll(self, timeout: float = 0.0) -> bool:

        if not self._msgs:
            self._fill()
            if not self._msgs and timeout > 0 and select.select([self.rfd], [], [], timeout)[0]:
                self._fill()
        return bool(self._msgs)

    def recv(self) -> dict:
        if not self.poll():
            raise EOFError("no message")
        return self._msgs.pop(0)


def _sensor_process(params: WtsParams, shm_name: str, conn) -> None:
    """The child: WtsSensor with its reader thread; frames into shared memory, commands from the pipe."""

    signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:  # real-time, below the control loop (10): a frame's parse waits for a 1 kHz answer,
        # never the other way round (at equal priority, every 10th FRI answer missed its 0.8 ms
        # while this process, the loop and the emulated KRC shared two cores), and is never
        # starved by ordinary processes
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(rt.SENSOR_PRIORITY))
    except (OSError, AttributeError):
        pass
    try:  # the parent owns and unlinks the block (a spawned child shares its resource tracker)
        shm = shared_memory.SharedMemory(name=shm_name, track=False)  # type: ignore[call-arg]
    except TypeError:
        shm = shared_memory.SharedMemory(name=shm_name)
    hdr = np.ndarray((3,), np.uint64, shm.buf, 0)
    tbuf = np.ndarray((1,), np.float64, shm.buf, _OFF_T)
    pbuf = np.ndarray((N_ROWS, N_COLS), np.float64, shm.buf, _OFF_P)
    lock = threading.Lock()

    def publish(frame: TactileFrame | None, connected: bool, error: str = "") -> None:
        with lock:
            s = int(hdr[0])
            hdr[0] = s + 1
            if frame is not None:
                pbuf[:] = frame.pressure
                tbuf[0] = frame.t
                hdr[1] = frame.seq
            hdr[2] = 1 if connected else 0
            e = error.encode("utf-8", "replace")[:_ERR_LEN - 1]
            shm.buf[_OFF_ERR:_OFF_ERR + _ERR_LEN] = e + bytes(_ERR_LEN - len(e))
            hdr[0] = s + 2

    try:
        sensor = WtsSensor(params, on_frame=lambda f: publish(f, True))
    except BackendError as e:
        conn.send({"error": str(e)})
        return
    publish(None, True)
    conn.send({"ready": True, "diag": sensor.diagnostics()})
    was = True

    gc.collect()
    gc.freeze()
    gc.disable()  # no collector pauses longer than a frame; the young generation every 0.1 s
    try:
        while True:
            gc.collect(0)
            if conn.poll(0.1):
                msg = conn.recv()
                if msg.get("cmd") == "quit":
                    break
                try:
                    sensor.command(msg["cmd"], **msg.get("args", {}))
                except ValueError as e:
                    sensor.last_command = f"{msg['cmd']}: refused: {e}"
            if sensor.connected != was or not sensor.connected:
                was = sensor.connected
                publish(None, sensor.connected, sensor.error)
            conn.send({"diag": sensor.diagnostics()})
    except (EOFError, OSError, KeyboardInterrupt):
        pass
    finally:
        sensor.close()
        del hdr, tbuf, pbuf
        shm.close()


if __name__ == "__main__":  # the sensor process (WtsProcess): shm name, parameters as JSON
    import sys

    _out = os.dup(1)
    os.dup2(2, 1)  # stray prints go to stderr; the protocol owns the original stdout
    _sensor_process(WtsParams(**json.loads(sys.argv[2])), sys.argv[1], _Lines(0, _out))
