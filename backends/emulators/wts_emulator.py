"""An emulated Weiss WTS-0614 on a pseudo-terminal (docs/method.md §8; docs/bringup.md).

``EmulatedWts`` speaks the sensor's serial protocol (``backends/wts_protocol.py``) on the master
side of a pty; the host opens the slave side like the USB serial port of a real sensor. A
stable symlink (``link``) points at the current slave, so that an emulated unplug and replug
(a new pty) keeps the path the host was given, as udev does for a real sensor.

The device model: loads in newtons per cell (``set_pressure``) become 12-bit counts,
``raw = load / newton_per_count * cell_gain + cell_offset`` per cell (a per-cell gain spread
and zero offset make calibration visible), minus the tare offsets (command 0x23), scaled by the
front-end gain (0x36, 128 = 1), under the threshold (0x34) read 0, clipped to 0-4095, sent in
the native order of ``CellMap`` (the inverse of the host's mapping).

``tactile-console emulate wts`` (``main``) serves a scripted press on its own (sensor-only
rehearsal); ``tactile-console emulate fri --wts`` feeds the same class from the MuJoCo plant's
simulated pad. Commands on stdin (one per line): ``plate F`` (a flat plate of F newtons over the
whole pad, for gain calibration), ``press F``, ``edge F ANGLE``, ``corner +x+y F`` (a fingertip
on that corner of {s}, for the orientation check), ``none``, ``script``, and the faults of
``backends/emulators/faults.py`` (``corrupt:3``, ``disconnect:1``, ...). ``--mount`` gives the
emulated sensor a native order other than the host's default, so the orientation check has
something to find.
"""
from __future__ import annotations

import argparse
import os
import struct
import sys
import time
import tty

import numpy as np

from backends import wts_protocol as wp
from backends.emulators.faults import WTS_FAULTS, Fault, FaultSchedule, parse_fault
from backends.emulators.priority import enter_device_realtime
from console.model.robot import CELL_CENTERS_M, CELL_SATURATION_N, N_COLS, N_ROWS

NEWTON_PER_COUNT = CELL_SATURATION_N / wp.FULL_SCALE
GAIN_UNITY = 128


class EmulatedWts:
    def __init__(self, link: str | None = None, fmt: wp.FrameFormat = wp.FrameFormat(),
                 cellmap: wp.CellMap = wp.CellMap(6, 14), cell_gain_spread: float = 0.0,
                 cell_offset_counts: float = 0.0, seed: int = 0, cell_size_mm: float = 3.4):
        self.fmt = fmt
        self.cellmap = cellmap
        self.link = link
        rng = np.random.default_rng(seed)
        shape = (N_ROWS, N_COLS)
        self.cell_gain = 1.0 + cell_gain_spread * rng.uniform(-1.0, 1.0, shape)
        self.cell_offset = cell_offset_counts * rng.uniform(0.0, 1.0, shape)
        self.info = wp.MatrixInfo(cellmap.res_x, cellmap.res_y, cell_size_mm, cell_size_mm, wp.FULL_SCALE)
        self.load = np.zeros(shape)
        self.tare = np.zeros(shape)
        self.threshold = 0
        self.gain = GAIN_UNITY
        self.temperature_c = 31.5
        self.periodic = False
        self.delay_s = 0.01
        self.next_frame_t = 0.0
        self.t0 = time.monotonic()
        self.parser = wp.FrameParser(fmt)
        self.master = self.slave = -1
        self.path = ""
        self.frames_sent = 0
        self.overflows = 0
        self.commands = 0
        self.faults: list[Fault] = []
        self._skip = self._corrupt = self._truncate = self._refuse = 0
        self._refuse_status = wp.STATUS_NOT_INITIALIZED
        self._late_s = 0.0
        self._unplugged_until = 0.0
        self.open()

    # -- the pseudo-terminal ---------------------------------------------------------------
    def open(self) -> None:
        self.master, self.slave = os.openpty()
        tty.setraw(self.slave)  # no echo, no line discipline: binary frames pass unchanged
        os.set_blocking(self.master, False)
        self.path = os.ttyname(self.slave)
        self.parser = wp.FrameParser(self.fmt)
        self.periodic = False  # a replugged sensor starts idle, like after power-up
        if self.link:
            tmp = f"{self.link}.tmp{os.getpid()}"
            try:
                os.unlink(tmp)
            except FileNotFoundError:
                pass
            os.symlink(self.path, tmp)
            os.replace(tmp, self.link)

    def close(self) -> None:
        for fd in (self.master, self.slave):
            if fd >= 0:
                try:
                    os.close(fd)
                except OSError:
                    pass
        self.master = self.slave = -1
        if self.link:
            try:
                os.unlink(self.link)
            except FileNotFoundError:
                pass

    @property
    def device(self) -> str:
        """The path the host opens: the stable link if there is one, else the pty slave."""
        return self.link or self.path

    @property
    def plugged(self) -> bool:
        return self.master >= 0

    # -- faults ----------------------------------------------------------------------------
    def inject(self, f: Fault, now: float) -> None:
        k = f.kind
        if k == "loss":
            self._skip += int(f.arg(0, 1))
        elif k == "corrupt":
            self._corrupt += int(f.arg(0, 1))
        elif k == "truncate":
            self._truncate += int(f.arg(0, 1))
        elif k == "late":
            self._late_s = f.arg(0, 80.0) * 1e-3
        elif k == "refuse":
            self._refuse += int(f.arg(0, 1))
            self._refuse_status = int(f.arg(1, wp.STATUS_NOT_INITIALIZED))
        elif k == "disconnect":
            self.close()
            self._unplugged_until = now + f.arg(0, 1.0)
        print(f"emulate wts: fault {k} {list(f.args)} at {now - self.t0:.3f} s", file=sys.stderr, flush=True)

    # -- the device --------------------------------------------------------------------------
    def set_pressure(self, newtons: np.ndarray) -> None:
        self.load = np.asarray(newtons, float).reshape(N_ROWS, N_COLS)

    def raw_counts(self) -> np.ndarray:
        raw = self.load / NEWTON_PER_COUNT * self.cell_gain + self.cell_offset - self.tare
        raw = raw * (self.gain / GAIN_UNITY)
        raw = np.clip(np.rint(raw), 0, wp.FULL_SCALE)
        raw[raw < self.threshold] = 0
        return raw.astype(np.uint16)

    def _send(self, cmd_id: int, payload: bytes) -> None:
        data = wp.encode_frame(cmd_id, payload, self.fmt)
        self._write(data)

    def _write(self, data: bytes) -> None:
        if self.master < 0:
            return
        try:
            os.write(self.master, data)
        except BlockingIOError:
            self.overflows += 1  # nobody reads the port: the sensor's buffer overflows
        except OSError:
            self.overflows += 1

    def _reply(self, cmd_id: int, status: int = 0, data: bytes = b"") -> None:
        self._send(cmd_id, struct.pack("<H", status) + data)

    def _frame_payload(self, now: float) -> bytes:
        ts = int((now - self.t0) * 1e3)
        native = self.cellmap.to_native(self.raw_counts())
        return wp.encode_frame_payload(ts, 0, native, self.fmt.big_endian_cells)

    def handle(self, cmd_id: int, payload: bytes, now: float) -> None:
        self.commands += 1
        if self._refuse:  # a fault: the next replies carry a non-zero status and nothing else
            self._refuse -= 1
            return self._reply(cmd_id, self._refuse_status)
        if cmd_id == wp.ID_READ_FRAME:  # a command reply: status 0, then the frame
            self._send(wp.ID_READ_FRAME, struct.pack("<H", wp.STATUS_OK) + self._frame_payload(now))
        elif cmd_id == wp.ID_START_PERIODIC:
            if len(payload) < 3:
                return self._reply(cmd_id, wp.STATUS_NOT_ENOUGH_PARAMS)
            _, delay = struct.unpack_from("<BH", payload)
            self.delay_s = max(delay, 1) * 1e-3
            self.periodic = True
            self.next_frame_t = now + self.delay_s
            self._reply(cmd_id)
        elif cmd_id == wp.ID_STOP_PERIODIC:
            self.periodic = False
            self._reply(cmd_id)
        elif cmd_id == wp.ID_TARE:
            on = payload[0] if payload else 1
            self.tare = (self.load / NEWTON_PER_COUNT * self.cell_gain + self.cell_offset) if on else np.zeros_like(self.tare)
            self._reply(cmd_id)
        elif cmd_id == wp.ID_MATRIX_INFO:
            self._send(cmd_id, wp.encode_matrix_info(self.info))
        elif cmd_id == wp.ID_SET_THRESHOLD:
            if len(payload) < 2:
                return self._reply(cmd_id, wp.STATUS_NOT_ENOUGH_PARAMS)
            self.threshold = struct.unpack_from("<H", payload)[0]
            self._reply(cmd_id)
        elif cmd_id == wp.ID_GET_THRESHOLD:
            self._reply(cmd_id, 0, struct.pack("<H", self.threshold))
        elif cmd_id == wp.ID_SET_GAIN:
            if len(payload) < 1:
                return self._reply(cmd_id, wp.STATUS_NOT_ENOUGH_PARAMS)
            self.gain = payload[0]
            self._reply(cmd_id)
        elif cmd_id == wp.ID_GET_GAIN:
            self._reply(cmd_id, 0, struct.pack("<B", self.gain))
        elif cmd_id == wp.ID_SENSOR_TYPE:
            self._reply(cmd_id, 0, b"WTS0614-34A (emulated)")
        elif cmd_id == wp.ID_TEMPERATURE:
            self._reply(cmd_id, 0, struct.pack("<h", round(self.temperature_c * 10)))
        elif cmd_id == wp.ID_SYSTEM_INFO:
            self._reply(cmd_id, 0, wp.SYSINFO.pack(1, 2, 0x0105, 614001))
        elif cmd_id == wp.ID_LOOP:
            self._reply(cmd_id, 0, payload)
        else:
            self._reply(cmd_id, wp.STATUS_UNKNOWN_COMMAND)

    def service(self, now: float | None = None) -> None:
        """Read and answer commands; send a periodic frame when one is due. Never blocks."""
        now = time.monotonic() if now is None else now
        if self.master < 0:
            if self._unplugged_until and now >= self._unplugged_until:
                self._unplugged_until = 0.0
                self.open()
                print(f"emulate wts: replugged on {self.path}", file=sys.stderr, flush=True)
            return
        try:
            data = os.read(self.master, 4096)
        except BlockingIOError:
            data = b""
        except OSError:
            data = b""
        if data:
            for cmd_id, payload in self.parser.feed(data):
                self.handle(cmd_id, payload, now)
        if self.periodic and now >= self.next_frame_t + self._late_s:
            self._late_s = 0.0
            self.next_frame_t = max(self.next_frame_t + self.delay_s, now - self.delay_s)
            self.temperature_c = 31.5 + 0.3 * np.sin((now - self.t0) / 60.0)
            if self._skip:
                self._skip -= 1
                return
            frame = wp.encode_frame(wp.ID_FRAME, self._frame_payload(now), self.fmt)
            if self._corrupt:
                self._corrupt -= 1
                frame = frame[:-2] + bytes([frame[-2] ^ 0x5A, frame[-1]])
            elif self._truncate:
                self._truncate -= 1
                frame = frame[:len(frame) // 2]
            self._write(frame)
            self.frames_sent += 1


# -- the standalone sensor: a scripted press -----------------------------------------------------
CORNER_CELLS = {"-x -y": (0, 0), "+x -y": (0, N_COLS - 1), "-x +y": (N_ROWS - 1, 0), "+x +y": (N_ROWS - 1, N_COLS - 1)}


def pattern(kind: str, force: float, t: float = 0.0, angle: float = 0.0, corner: str = "+x +y") -> np.ndarray:
    """Loads in newtons on the (6, 14) grid: 'plate' (uniform), 'press' (a round blob moving
    along {s}x), 'edge' (a line contact at ``angle``), 'corner' (a fingertip on the named corner
    cell of {s}, for the orientation check), 'none'."""
    if kind == "none" or force <= 0:
        return np.zeros((N_ROWS, N_COLS))
    if kind == "corner":
        i, j = CORNER_CELLS[corner]
        out = np.zeros((N_ROWS, N_COLS))
        out[i, j] = 0.7 * force
        out[i, j - 1 if j else 1] = out[i - 1 if i else 1, j] = 0.15 * force
        return out
    if kind == "plate":
        return np.full((N_ROWS, N_COLS), force / (N_ROWS * N_COLS))
    x, y = CELL_CENTERS_M[..., 0], CELL_CENTERS_M[..., 1]
    if kind == "press":
        cx = 0.015 * np.sin(2 * np.pi * t / 6.0)
        w = np.exp(-((x - cx) ** 2 + y ** 2) / (2 * 0.004 ** 2))
    else:  # edge
        d = -np.sin(angle) * x + np.cos(angle) * y
        w = np.exp(-d ** 2 / (2 * 0.0025 ** 2)) * (np.abs(x) < 0.022)
    return force * w / w.sum()


def scripted_load(t: float) -> np.ndarray:
    """The default script, a 8 s cycle: unloaded 1 s, a press moving along {s}x for 3 s, unloaded
    1 s, an edge of 3 N turning from -0.3 to 0.3 rad for 3 s."""
    c = t % 8.0
    if c < 1.0 or 4.0 <= c < 5.0:
        return pattern("none", 0.0)
    if c < 4.0:
        return pattern("press", 2.0 * min(1.0, (c - 1.0) / 0.5), t)
    return pattern("edge", 3.0, angle=-0.3 + 0.2 * (c - 5.0))


# native orders of an emulated sensor: (x_fastest, flip_rows, flip_cols) of its CellMap
MOUNTS = {"default": (True, False, False), "turned": (True, True, True), "y-fastest": (False, False, False),
          "y-fastest-flipped": (False, True, False)}


def _corner_name(text: str) -> str:
    """'+x+y', '+x +y' or 'x+y+' style to a CORNER_CELLS key."""
    t = text.replace(" ", "").lower()
    sx = "+" if "+x" in t or "x+" in t else "-"
    sy = "+" if "+y" in t or "y+" in t else "-"
    name = f"{sx}x {sy}y"
    if ("x" not in t) or ("y" not in t):
        raise KeyError(text)
    return name


def add_device_args(p: argparse.ArgumentParser) -> None:
    """The device's configurable choices (the host has the same flags: they must agree)."""
    p.add_argument("--wts-crc-from-id", action="store_true", help="CRC from the id byte (default: over the preamble too)")
    p.add_argument("--wts-big-endian", action="store_true", help="cells big-endian (default little-endian)")


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="tactile-console emulate wts",
                                description="An emulated WTS-0614 on a pseudo-terminal (prints the device path).")
    p.add_argument("--link", default=None, help="stable symlink to the pty (default /tmp/tactile-wts-<pid>)")
    p.add_argument("--cell-gain-spread", type=float, default=0.1, help="per-cell gain spread, fraction (default 0.1)")
    p.add_argument("--cell-offset", type=float, default=40.0, help="per-cell zero offsets up to N counts (default 40)")
    p.add_argument("--idle", action="store_true", help="no scripted press: unloaded until a stdin command")
    p.add_argument("--mount", default="default", choices=tuple(MOUNTS),
                   help="the emulated sensor's native cell order (default: the host's default mapping)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--fault", action="append", default=[], metavar="KIND[@T][:ARG]",
                   help="inject a fault (repeatable): " + "; ".join(f"{k}: {v}" for k, v in WTS_FAULTS.items()))
    add_device_args(p)
    a = p.parse_args(argv)
    try:
        faults = [parse_fault(f, WTS_FAULTS) for f in a.fault]
    except ValueError as e:
        p.error(str(e))
    enter_device_realtime()  # a sensor is its own device: its frames never wait for the host
    return serve_standalone(a, faults)


def serve_standalone(a, faults: list[Fault]) -> int:
    link = a.link or f"/tmp/tactile-wts-{os.getpid()}"
    fmt = wp.FrameFormat(crc_preamble=not a.wts_crc_from_id, big_endian_cells=a.wts_big_endian)
    mount = MOUNTS[a.mount]
    dev = EmulatedWts(link, fmt, cellmap=wp.CellMap(6, 14, *mount), cell_gain_spread=a.cell_gain_spread,
                      cell_offset_counts=a.cell_offset, seed=a.seed)
    sched = FaultSchedule(faults, WTS_FAULTS, stdin=True)
    print(f"emulate wts: sensor on {dev.device} (pty {dev.path})", flush=True)
    mode, force, angle, corner = ("none" if a.idle else "script"), 0.0, 0.0, "+x +y"
    t0 = time.monotonic()
    try:
        while True:
            now = time.monotonic()
            t = now - t0
            for f in sched.due(t) + sched.read_stdin():
                if isinstance(f, Fault):
                    dev.inject(f, now)
                    continue
                cmd, args = f.get("cmd"), f.get("args", [])
                try:
                    if cmd == "corner":
                        name = _corner_name(args[0] if args else "")
                        mode, corner = cmd, name
                        force = float(args[1]) if len(args) > 1 else 1.5
                        print(f"emulate wts: a fingertip of {force:g} N on corner {name}", file=sys.stderr, flush=True)
                    elif cmd in ("plate", "press", "edge", "none", "script"):
                        mode = cmd
                        force = float(args[0]) if args else (0.0 if cmd == "none" else 2.0)
                        angle = float(args[1]) if len(args) > 1 else 0.0
                        print(f"emulate wts: load {mode} {force:g} N", file=sys.stderr, flush=True)
                    else:
                        print(f"emulate wts: unknown command {cmd!r} (plate F, press F, edge F ANGLE, none, script, "
                              f"or a fault: {', '.join(WTS_FAULTS)})", file=sys.stderr, flush=True)
                except (ValueError, IndexError, KeyError):
                    print(f"emulate wts: bad arguments {args!r} (a corner is one of {', '.join(CORNER_CELLS)})",
                          file=sys.stderr, flush=True)
            dev.set_pressure(scripted_load(t) if mode == "script" else pattern(mode, force, t, angle, corner))
            dev.service(now)
            time.sleep(0.0005)
    except KeyboardInterrupt:
        return 0
    finally:
        dev.close()


if __name__ == "__main__":
    sys.exit(main())
