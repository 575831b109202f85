"""Weiss WTS tactile sensor serial protocol: framing, CRC-16, commands, cell mapping (docs/method.md §8).

Pure functions and a byte-stream parser, no serial port and no console: the driver
(``backends/wts_serial.py``) and the emulated sensor (``backends/emulators/wts_emulator.py``)
both use them.

A frame on the wire (115200 baud over USB serial):

    AA AA AA | id u8 | size u16 LE | payload (size bytes) | CRC-16 u16 LE

CRC-16: start 0xFFFF, the CRC-16/CCITT table (polynomial 0x1021, MSB-first entries 0x0000,
0x1021, 0x2042, ...) applied per byte as ``crc = T[(crc ^ b) & 0xFF] ^ (crc >> 8)``. Public
drivers disagree on where it starts: over preamble + id + size + payload, or from the id
byte: ``FrameFormat.crc_preamble`` chooses (default: preamble included).

Replies to commands echo the command id and start with a u16 status (0 = ok; the codes are
Weiss's, ``STATUS_NAMES``). A periodic tactile frame (id 0x00) carries no status: u32 timestamp,
u8 flags, then one u16 per cell (12-bit full scale 4095) in the sensor's native order. The
single-frame reply (0x20) is a command reply: the u16 status, then, if it is 0, the same frame
(``split_single_frame``); a non-zero status ("not initialized", "already running" while periodic
frames stream) comes without one. The byte order of the cells is ``FrameFormat.big_endian_cells``
(default little-endian).

Native order to the (6, 14) array of the console (docs/method.md §3: row i along {s}y, column
j along {s}x): ``CellMap``, a documented and configurable choice until checked on a device.
"""
from __future__ import annotations

import struct
from dataclasses import dataclass

import numpy as np

PREAMBLE = b"\xaa\xaa\xaa"
HEADER_LEN = 6  # preamble 3, id 1, size 2
MAX_PAYLOAD = 2048  # a 6 x 14 frame is 173 bytes; anything far larger is garbage

# command ids
ID_FRAME = 0x00  # periodic frame (no status)
ID_LOOP = 0x06
ID_READ_FRAME = 0x20  # single frame; its reply is a status, then (status 0) a frame
ID_START_PERIODIC = 0x21
ID_STOP_PERIODIC = 0x22
ID_TARE = 0x23
ID_MATRIX_INFO = 0x30
ID_SET_THRESHOLD = 0x34
ID_GET_THRESHOLD = 0x35
ID_SET_GAIN = 0x36
ID_GET_GAIN = 0x37
ID_SENSOR_TYPE = 0x38
ID_TEMPERATURE = 0x46
ID_SYSTEM_INFO = 0x50

# Weiss's status codes (the E_* list common to the company's devices), symbol and words
STATUS_SYMBOLS = {0: "E_SUCCESS", 1: "E_NOT_AVAILABLE", 2: "E_NO_SENSOR", 3: "E_NOT_INITIALIZED",
                  4: "E_ALREADY_RUNNING", 5: "E_FEATURE_NOT_SUPPORTED", 6: "E_INCONSISTENT_DATA", 7: "E_TIMEOUT",
                  8: "E_READ_ERROR", 9: "E_WRITE_ERROR", 10: "E_INSUFFICIENT_RESOURCES", 11: "E_CHECKSUM_ERROR",
                  12: "E_NO_PARAM_EXPECTED", 13: "E_NOT_ENOUGH_PARAMS", 14: "E_CMD_UNKNOWN",
                  15: "E_CMD_FORMAT_ERROR", 16: "E_ACCESS_DENIED", 17: "E_ALREADY_OPEN", 18: "E_CMD_FAILED",
                  19: "E_CMD_ABORTED", 20: "E_INVALID_HANDLE", 21: "E_NOT_FOUND", 22: "E_NOT_OPEN",
                  23: "E_IO_ERROR", 24: "E_INVALID_PARAMETER", 25: "E_INDEX_OUT_OF_BOUNDS", 26: "E_CMD_PENDING",
                  27: "E_OVERRUN", 28: "E_RANGE_ERROR", 29: "E_AXIS_BLOCKED", 30: "E_FILE_EXISTS"}
STATUS_NAMES = {0: "ok", 1: "not available", 2: "no sensor", 3: "not initialized", 4: "already running",
                5: "feature not supported", 6: "inconsistent data", 7: "timeout", 8: "read error", 9: "write error",
                10: "insufficient resources", 11: "checksum error", 12: "no parameter expected",
                13: "not enough parameters", 14: "unknown command", 15: "format error", 16: "access denied",
                17: "already open", 18: "command failed", 19: "command aborted", 20: "invalid handle",
                21: "not found", 22: "not open", 23: "I/O error", 24: "invalid parameter",
                25: "index out of bounds", 26: "command pending", 27: "overrun", 28: "range error",
                29: "axis blocked", 30: "file exists"}
STATUS_OK = 0
STATUS_NOT_INITIALIZED = 3
STATUS_ALREADY_RUNNING = 4
STATUS_CHECKSUM = 11
STATUS_NOT_ENOUGH_PARAMS = 13
STATUS_UNKNOWN_COMMAND = 14

# the one home of the device's scales: 12-bit cell readings, an 8-bit front-end gain
FULL_SCALE = 4095
GAIN_MAX = 255


def _crc_table() -> tuple[int, ...]:
    t = []
    for i in range(256):
        c = i << 8
        for _ in range(8):
            c = ((c << 1) ^ 0x1021) if c & 0x8000 else (c << 1)
        t.append(c & 0xFFFF)
    return tuple(t)


CRC_TABLE = _crc_table()
assert CRC_TABLE[:3] == (0x0000, 0x1021, 0x2042)


def crc16(data: bytes, crc: int = 0xFFFF) -> int:
    """The sensor's CRC-16 of ``data`` (table update ``T[(crc ^ b) & 0xFF] ^ (crc >> 8)``)."""
    t = CRC_TABLE
    for b in data:
        crc = t[(crc ^ b) & 0xFF] ^ (crc >> 8)
    return crc


@dataclass(frozen=True)
class FrameFormat:
    """The two choices public drivers disagree on (configurable until checked on a device)."""

    crc_preamble: bool = True  # CRC over preamble + id + size + payload; False: from the id byte
    big_endian_cells: bool = False  # cell values u16 big-endian; False: little-endian


def encode_frame(cmd_id: int, payload: bytes = b"", fmt: FrameFormat = FrameFormat()) -> bytes:
    """One frame with its CRC."""
    head = PREAMBLE + struct.pack("<BH", cmd_id, len(payload))
    body = head + payload
    crc = crc16(body if fmt.crc_preamble else body[3:])
    return body + struct.pack("<H", crc)


class FrameParser:
    """Cuts a byte stream into frames; a corrupt or truncated frame is dropped and counted.

    ``feed(data)`` returns the complete, CRC-checked frames as (id, payload) pairs. After a bad
    frame the parser resynchronises on the next preamble after the bad frame's first byte, so a
    frame cut short does not take the next good frame with it.
    """

    def __init__(self, fmt: FrameFormat = FrameFormat()):
        self.fmt = fmt
        self.buf = bytearray()
        self.frames = 0
        self.crc_errors = 0
        self.truncated = 0  # bad frames with the next frame's preamble inside: cut short
        self.bad_size = 0
        self.skipped_bytes = 0  # bytes outside any frame (noise, resynchronisation)

    @property
    def dropped(self) -> int:
        return self.crc_errors + self.truncated + self.bad_size

    def feed(self, data: bytes) -> list[tuple[int, bytes]]:
        buf = self.buf
        buf += data
        out: list[tuple[int, bytes]] = []
        while True:
            k = buf.find(PREAMBLE)
            if k < 0:
                keep = 2 if buf.endswith(b"\xaa\xaa") else (1 if buf.endswith(b"\xaa") else 0)
                self.skipped_bytes += len(buf) - keep
                del buf[:len(buf) - keep]
                return out
            if k:
                self.skipped_bytes += k
                del buf[:k]
            if len(buf) < HEADER_LEN:
                return out
            cmd_id = buf[3]
            size = buf[4] | (buf[5] << 8)
            if size > MAX_PAYLOAD:
                self.bad_size += 1
                del buf[:1]
                continue
            end = HEADER_LEN + size + 2
            if len(buf) < end:
                return out
            body = bytes(buf[:HEADER_LEN + size])
            got = buf[end - 2] | (buf[end - 1] << 8)
            want = crc16(body if self.fmt.crc_preamble else body[3:])
            if got != want:
                if buf.find(PREAMBLE, 1, end) > 0:
                    self.truncated += 1
                else:
                    self.crc_errors += 1
                del buf[:1]
                continue
            out.append((cmd_id, body[HEADER_LEN:]))
            self.frames += 1
            del buf[:end]

    def pending_since_bytes(self) -> int:
        return len(self.buf)


# -- commands (host -> sensor) -------------------------------------------------------------
def cmd_read_frame(flags: int = 0) -> tuple[int, bytes]:
    return ID_READ_FRAME, struct.pack("<B", flags)


def cmd_start_periodic(delay_ms: int = 10, flags: int = 0) -> tuple[int, bytes]:
    """Periodic frames every ``delay_ms`` (0 = as fast as the sensor can)."""
    return ID_START_PERIODIC, struct.pack("<BH", flags, delay_ms)


def cmd_stop_periodic() -> tuple[int, bytes]:
    return ID_STOP_PERIODIC, b""


def cmd_tare(on: bool = True) -> tuple[int, bytes]:
    return ID_TARE, struct.pack("<B", 1 if on else 0)


def cmd_matrix_info() -> tuple[int, bytes]:
    return ID_MATRIX_INFO, b""


def cmd_set_threshold(value: int) -> tuple[int, bytes]:
    if not 0 <= int(value) <= FULL_SCALE:
        raise ValueError(f"threshold must be within 0-{FULL_SCALE} counts, got {value!r}")
    return ID_SET_THRESHOLD, struct.pack("<H", int(value))


def cmd_get_threshold() -> tuple[int, bytes]:
    return ID_GET_THRESHOLD, b""


def cmd_set_gain(value: int) -> tuple[int, bytes]:
    if not 0 <= int(value) <= GAIN_MAX:
        raise ValueError(f"front-end gain must be within 0-{GAIN_MAX}, got {value!r}")
    return ID_SET_GAIN, struct.pack("<B", int(value))


def cmd_get_gain() -> tuple[int, bytes]:
    return ID_GET_GAIN, b""


def cmd_sensor_type() -> tuple[int, bytes]:
    return ID_SENSOR_TYPE, b""


def cmd_temperature() -> tuple[int, bytes]:
    return ID_TEMPERATURE, b""


def cmd_system_info() -> tuple[int, bytes]:
    return ID_SYSTEM_INFO, b""


def cmd_loop(data: bytes) -> tuple[int, bytes]:
    return ID_LOOP, bytes(data)


# -- replies (sensor -> host) ----------------------------------------------------------------
class WtsProtocolError(ValueError):
    """A reply that does not have the layout its id promises."""


def split_status(payload: bytes) -> tuple[int, bytes]:
    """(status, the rest) of a command reply."""
    if len(payload) < 2:
        raise WtsProtocolError(f"reply of {len(payload)} bytes has no status")
    return payload[0] | (payload[1] << 8), payload[2:]


def status_text(status: int) -> str:
    return STATUS_NAMES.get(status, f"unknown status {status}")


def split_single_frame(payload: bytes) -> tuple[int, bytes]:
    """(status, the frame payload) of a single-frame reply (0x20); the frame is b"" unless the
    status is 0."""
    status, rest = split_status(payload)
    return status, rest if status == STATUS_OK else b""


@dataclass(frozen=True)
class MatrixInfo:
    res_x: int
    res_y: int
    cell_width_mm: float
    cell_height_mm: float
    full_scale: int

    @property
    def cells(self) -> int:
        return self.res_x * self.res_y


def encode_matrix_info(m: MatrixInfo, status: int = 0) -> bytes:
    return struct.pack("<HHHHHH", status, m.res_x, m.res_y, round(m.cell_width_mm * 100),
                       round(m.cell_height_mm * 100), m.full_scale)


def parse_matrix_info(rest: bytes) -> MatrixInfo:
    """Matrix info after the status: res_x, res_y, cell width and height (10 um), full scale."""
    if len(rest) < 10:
        raise WtsProtocolError(f"matrix info of {len(rest)} bytes, expected 10")
    rx, ry, w, h, fs = struct.unpack_from("<HHHHH", rest)
    if rx <= 0 or ry <= 0 or rx * ry > 4096:
        raise WtsProtocolError(f"matrix info {rx} x {ry} cells is not plausible")
    return MatrixInfo(rx, ry, w / 100.0, h / 100.0, fs)


FRAME_HEAD = struct.Struct("<IB")  # timestamp, flags


def encode_frame_payload(timestamp: int, flags: int, values: np.ndarray, big_endian: bool = False) -> bytes:
    """The payload of a tactile frame: u32 timestamp, u8 flags, u16 per cell in native order."""
    v = np.asarray(values).reshape(-1).astype(">u2" if big_endian else "<u2")
    return FRAME_HEAD.pack(timestamp & 0xFFFFFFFF, flags) + v.tobytes()


def parse_frame_payload(payload: bytes, n_cells: int, big_endian: bool = False) -> tuple[int, int, np.ndarray]:
    """(timestamp, flags, values) of a tactile frame; values are the cells in native order."""
    want = FRAME_HEAD.size + 2 * n_cells
    if len(payload) != want:
        raise WtsProtocolError(f"tactile frame of {len(payload)} bytes, expected {want} for {n_cells} cells")
    ts, flags = FRAME_HEAD.unpack_from(payload)
    v = np.frombuffer(payload, ">u2" if big_endian else "<u2", n_cells, FRAME_HEAD.size)
    return ts, flags, v


def parse_temperature(rest: bytes) -> float:
    """Degrees Celsius from a temperature reply (i16 in 0.1 degC)."""
    if len(rest) < 2:
        raise WtsProtocolError("temperature reply too short")
    return struct.unpack_from("<h", rest)[0] / 10.0


# System info layout after the status (not in the public facts, checked against no device yet):
# type u8, hardware revision u8, firmware version u16 (major << 8 | minor), serial number u32.
SYSINFO = struct.Struct("<BBHI")


def parse_system_info(rest: bytes) -> dict:
    if len(rest) < SYSINFO.size:
        return {"raw": rest.hex()}
    typ, hw, fw, serial = SYSINFO.unpack_from(rest)
    return {"type": typ, "hw_rev": hw, "firmware": f"{fw >> 8}.{fw & 0xFF}", "serial": serial}


# -- native matrix -> the console's (6, 14) array ------------------------------------------------
@dataclass(frozen=True)
class CellMap:
    """How the sensor's native cell order maps to the console's (rows, cols) = (6, 14) array.

    The native matrix is ``res_x`` x ``res_y`` (from matrix info); a frame lists its cells with
    x fastest (``x_fastest``, cell k at x = k % res_x, y = k // res_x) or y fastest. The long
    native side goes to the array's columns ({s}x, 14 cells), the short side to its rows ({s}y,
    6 cells); ``flip_rows`` / ``flip_cols`` reverse an axis once the mounting is known.

    Default (a choice until checked on a device): x fastest, the long side to {s}x, no flips. For
    the WTS-0614 reporting res_x = 6, res_y = 14, that is ``array[i, j] = cell[k = 6 j + i]``.
    """

    res_x: int = 6
    res_y: int = 14
    x_fastest: bool = True
    flip_rows: bool = False
    flip_cols: bool = False

    def native(self, flat: np.ndarray) -> np.ndarray:
        """The cells as a (res_y, res_x) array indexed [y, x]."""
        f = np.asarray(flat).reshape(-1)
        if f.size != self.res_x * self.res_y:
            raise ValueError(f"{f.size} cells, the matrix has {self.res_x} x {self.res_y}")
        return f.reshape(self.res_y, self.res_x) if self.x_fastest else f.reshape(self.res_x, self.res_y).T

    def index(self) -> np.ndarray:
        """``idx`` with array = flat[idx]: an (rows, cols) array of flat cell indices."""
        k = self.native(np.arange(self.res_x * self.res_y))  # [y, x]
        if self.res_y >= self.res_x:
            a = k.T  # [x, y]: x (short) along rows, y (long) along columns
        else:
            a = k  # [y, x]: y (short) along rows, x (long) along columns
        if self.flip_rows:
            a = a[::-1]
        if self.flip_cols:
            a = a[:, ::-1]
        return np.ascontiguousarray(a)

    @property
    def shape(self) -> tuple[int, int]:
        return (min(self.res_x, self.res_y), max(self.res_x, self.res_y))

    def to_array(self, flat: np.ndarray) -> np.ndarray:
        return np.asarray(flat).reshape(-1)[self.index()]

    def to_native(self, array: np.ndarray) -> np.ndarray:
        """The inverse: an (rows, cols) array to the flat native order (the emulator uses it)."""
        idx = self.index()
        out = np.empty(idx.size, np.asarray(array).dtype)
        out[idx.reshape(-1)] = np.asarray(array).reshape(-1)
        return out


# -- checking the mapping on the device: press one named corner -------------------------------------
# The pad's corners in {s} (docs/method.md §3: columns j along {s}x, rows i along {s}y, both
# increasing): the (row, column) of each corner cell in the console's array.
CORNERS = {"-x -y": (0, 0), "+x -y": (0, -1), "-x +y": (-1, 0), "+x +y": (-1, -1)}


def all_cellmaps(res_x: int, res_y: int) -> list[CellMap]:
    """The eight mappings a sensor's native order can need: cell order x or y fastest, either
    axis reversed."""
    return [CellMap(res_x, res_y, xf, fr, fc) for xf in (True, False) for fr in (False, True) for fc in (False, True)]


def corner_at(cm: CellMap, flat: int) -> str:
    """The corner name where ``cm`` puts native cell ``flat``, or '' if it lands elsewhere."""
    idx = cm.index()
    i, j = (int(v[0]) for v in np.nonzero(idx == flat))
    rows, cols = idx.shape
    for name, (ci, cj) in CORNERS.items():
        if (i, j) == (ci % rows, cj % cols):
            return name
    return ""


def describe_cellmap(cm: CellMap) -> str:
    return (f"{'x' if cm.x_fastest else 'y'} fastest" + (", rows flipped" if cm.flip_rows else "")
            + (", columns flipped" if cm.flip_cols else ""))
