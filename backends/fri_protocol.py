"""KUKA FRI (LWR 4+, KRC 2lr) datagrams as numpy structured dtypes (docs/method.md §8).

Pure encoding and decoding, no sockets and no console: the host driver (``backends/lwr_fri.py``)
and the emulated KRC (``backends/emulators/fri_emulator.py``) both use it.

Everything is little-endian; floats are float32. Two datagrams, both starting with the same
8-byte header (send sequence counter, reflected sequence counter, datagram size in bytes,
datagram id) and the 132-byte KRL block (16 float, 16 int32, a u16 of bool flags, u16 filler):

- measurement, robot -> host, one per cycle, ``MSR_SIZE`` = 916 bytes:
  header 8 | KRL 132 | interface state 40 (timestamp float32 seconds, state u16, quality u16, measurement
  and command sample times, safety limits, then statistics 20: answer rate, latency, jitter,
  miss rate, miss counter u32) | robot state 36 (power, control mode, error, warning as u16;
  7 motor temperatures) | robot data 700 = 175 float32 (measured joint positions 7, measured
  Cartesian pose 3 x 4 row-major [R | p], commanded joint positions 7 and their FRI offsets 7,
  commanded Cartesian pose 12 and its FRI offset 12, measured joint torques 7, estimated
  external joint torques 7, estimated external TCP wrench 6, Jacobian 6 x 7, mass matrix 7 x 7,
  gravity 7).
- command, host -> robot, the answer to one measurement, ``CMD_SIZE`` = 376 bytes:
  header 8 | KRL 132 | command block 236 (cmdFlags u32, then float32 jntPos 7, cartPos 12,
  addJntTrq 7, addTcpFT 6, jntStiffness 7, jntDamping 7, cartStiffness 6, cartDamping 6).

The host answers each measurement within its cycle with ``reflSeq`` = the measurement's
``sendSeq``. ``cmdFlags`` says which command fields the robot reads; it must stay constant
while the robot is in command mode.

Every number here is the one KUKA's public ``friComm.h`` (FRI 1.0, datagram ids 0x2006 / 0x1005)
declares: field types and order, the state, quality and control-mode enums, the cmdFlags bits.
``tests/test_protocols.py`` writes the header's values out and checks them against this module.
The KRL handshake (``KRL_*``) is the convention of public FRI clients and of the KRL program the
project ships (``static/krl/tactile_fri.src``, docs/bringup.md "On the KRC").
"""
from __future__ import annotations

import socket
import struct

import numpy as np

MSR_ID = 0x2006  # datagram id of a measurement (robot -> host), FRI_DATAGRAM_ID_MSR
CMD_ID = 0x1005  # datagram id of a command (host -> robot), FRI_DATAGRAM_ID_CMD
DEFAULT_PORT = 49938  # the host's FRI port in the KRC's default FRI configuration (the one home of the number)

# interface states (FRI_STATE) and link quality (FRI_QUALITY)
STATE_OFF, STATE_MON, STATE_CMD = 0, 1, 2
STATE_NAMES = {STATE_OFF: "OFF", STATE_MON: "MON", STATE_CMD: "CMD"}
QUALITY_UNACCEPTABLE, QUALITY_BAD, QUALITY_OK, QUALITY_PERFECT = 0, 1, 2, 3
QUALITY_NAMES = {QUALITY_UNACCEPTABLE: "UNACCEPTABLE", QUALITY_BAD: "BAD", QUALITY_OK: "OK",
                 QUALITY_PERFECT: "PERFECT"}
# friComm.h: UNACCEPTABLE "commanding is not allowed", BAD / OK / PERFECT "commanding is allowed":
# the KRC drops to MON at UNACCEPTABLE, and the host holds there too (``FriParams.min_quality``).

# robot control modes (tFriRobotState.control, FRI_CTRL)
MODE_OTHER, MODE_POSITION, MODE_CART_IMP, MODE_JNT_IMP = 0, 1, 2, 3
MODE_NAMES = {MODE_OTHER: "other", MODE_POSITION: "position", MODE_CART_IMP: "Cartesian impedance",
              MODE_JNT_IMP: "joint impedance"}

# tFriRobotState.power: one bit per drive (bit j-1 for joint j); all seven on is 0x7F. error and
# warning are the drives' error and warning words (an error switches the drives off).
POWER_ALL_ON = 0x7F


def drives_off(power: int) -> list[int]:
    """The joints (1-7) whose drive bit is clear in ``power``."""
    return [j + 1 for j in range(7) if not power >> j & 1]


def robot_state_problem(power: int, error: int, warning: int) -> str:
    """'' if the drives are all on without error or warning (the check public FRI clients make
    before and during command mode), else the reason in the words the console shows."""
    if error:
        return f"KRC error 0x{error:04x}"
    if power != POWER_ALL_ON:
        off = drives_off(power)
        return (f"drive {off[0]} off" if len(off) == 1 else f"drives {', '.join(map(str, off))} off") + \
            f" (power 0x{power:02x})"
    if warning:
        return f"KRC warning 0x{warning:04x}"
    return ""

# cmdFlags bits
FLAG_JNTPOS = 0x0001
FLAG_JNTTRQ = 0x0004
FLAG_JNTSTIFF = 0x0010
FLAG_JNTDAMP = 0x0020
FLAG_CARTPOS = 0x0100
FLAG_TCPFT = 0x0400
FLAG_CARTSTIFF = 0x1000
FLAG_CARTDAMP = 0x2000
FLAGS_JOINT_IMPEDANCE = FLAG_JNTPOS | FLAG_JNTTRQ | FLAG_JNTSTIFF | FLAG_JNTDAMP
FLAGS_CART_IMPEDANCE = FLAG_CARTPOS | FLAG_TCPFT | FLAG_CARTSTIFF | FLAG_CARTDAMP

# The KRL handshake (static/krl/tactile_fri.src, docs/bringup.md "On the KRC"), the convention of
# public FRI clients. KRL arrays count from 1, the datagram's intData from 0: $FRI_FRM_INT[1] is
# intData[0] of the host's commands, $FRI_TO_INT[1] intData[0] of the KRC's measurements.
KRL_FRM_CMD = 1  # $FRI_FRM_INT[1], host -> KRC: what the KRL program is to do
KRL_FRM_STRATEGY = 2  # $FRI_FRM_INT[2], host -> KRC: the control strategy to run in command mode
KRL_CMD_NONE, KRL_CMD_START, KRL_CMD_STOP, KRL_CMD_END = 0, 1, 2, 3  # 1: friStart, 2: friStop, 3: friClose and end
KRL_TO_STATUS = 1  # $FRI_TO_INT[1], KRC -> host: where the KRL program is
KRL_TO_STRATEGY = 2  # $FRI_TO_INT[2], KRC -> host: the strategy it set ($STIFFNESS.STRATEGY)
KRL_STATUS_NONE, KRL_STATUS_WAITING, KRL_STATUS_COMMAND, KRL_STATUS_STOPPED, KRL_STATUS_REFUSED = 0, 1, 2, 3, 4
KRL_STATUS_NAMES = {KRL_STATUS_NONE: "not reporting (no tactile_fri program?)",
                    KRL_STATUS_WAITING: "monitor mode, waiting for the host's start",
                    KRL_STATUS_COMMAND: "command mode (friStart done)",
                    KRL_STATUS_STOPPED: "stopped, waiting for the host to withdraw its start",
                    KRL_STATUS_REFUSED: "refused the strategy the host asked for"}
# $STIFFNESS.STRATEGY values and the control mode (FRI_CTRL) the KRC then reports
STRATEGY_JNT_POS, STRATEGY_CART_IMP, STRATEGY_JNT_IMP = 10, 20, 30
STRATEGY_MODE = {STRATEGY_JNT_POS: MODE_POSITION, STRATEGY_CART_IMP: MODE_CART_IMP, STRATEGY_JNT_IMP: MODE_JNT_IMP}
KRL_FRM_CMD_INDEX, KRL_FRM_STRATEGY_INDEX = KRL_FRM_CMD - 1, KRL_FRM_STRATEGY - 1  # in intData
KRL_TO_STATUS_INDEX, KRL_TO_STRATEGY_INDEX = KRL_TO_STATUS - 1, KRL_TO_STRATEGY - 1

N_JOINTS = 7
LE = "<"

HEADER_DTYPE = np.dtype([("sendSeq", "<u2"), ("reflSeq", "<u2"), ("packetSize", "<u2"), ("datagramId", "<u2")])
KRL_DTYPE = np.dtype([("realData", "<f4", 16), ("intData", "<i4", 16), ("boolData", "<u2"), ("fill", "<u2")])
STATS_DTYPE = np.dtype([("answerRate", "<f4"), ("latency", "<f4"), ("jitter", "<f4"), ("missRate", "<f4"),
                        ("missCounter", "<u4")])
INTF_DTYPE = np.dtype([("timestamp", "<f4"), ("state", "<u2"), ("quality", "<u2"),
                       ("desiredMsrSampleTime", "<f4"), ("desiredCmdSampleTime", "<f4"),
                       ("safetyLimits", "<f4"), ("stat", STATS_DTYPE)])
ROBOT_DTYPE = np.dtype([("power", "<u2"), ("control", "<u2"), ("error", "<u2"), ("warning", "<u2"),
                        ("temperature", "<f4", N_JOINTS)])
DATA_DTYPE = np.dtype([("msrJntPos", "<f4", 7), ("msrCartPos", "<f4", 12), ("cmdJntPos", "<f4", 7),
                       ("cmdJntPosFriOffset", "<f4", 7), ("cmdCartPos", "<f4", 12),
                       ("cmdCartPosFriOffset", "<f4", 12), ("msrJntTrq", "<f4", 7),
                       ("estExtJntTrq", "<f4", 7), ("estExtTcpFT", "<f4", 6), ("jacobian", "<f4", 42),
                       ("massMatrix", "<f4", 49), ("gravity", "<f4", 7)])
COMMAND_DTYPE = np.dtype([("cmdFlags", "<u4"), ("jntPos", "<f4", 7), ("cartPos", "<f4", 12),
                          ("addJntTrq", "<f4", 7), ("addTcpFT", "<f4", 6), ("jntStiffness", "<f4", 7),
                          ("jntDamping", "<f4", 7), ("cartStiffness", "<f4", 6), ("cartDamping", "<f4", 6)])

MSR_DTYPE = np.dtype([("head", HEADER_DTYPE), ("krl", KRL_DTYPE), ("intf", INTF_DTYPE),
                      ("robot", ROBOT_DTYPE), ("data", DATA_DTYPE)])
CMD_DTYPE = np.dtype([("head", HEADER_DTYPE), ("krl", KRL_DTYPE), ("cmd", COMMAND_DTYPE)])

MSR_SIZE = MSR_DTYPE.itemsize  # 916
CMD_SIZE = CMD_DTYPE.itemsize  # 376
assert (HEADER_DTYPE.itemsize, KRL_DTYPE.itemsize, INTF_DTYPE.itemsize, STATS_DTYPE.itemsize,
        ROBOT_DTYPE.itemsize, DATA_DTYPE.itemsize, COMMAND_DTYPE.itemsize) == (8, 132, 40, 20, 36, 700, 236)
assert (MSR_SIZE, CMD_SIZE) == (916, 376)


class FriProtocolError(ValueError):
    """A datagram that is not a well-formed FRI datagram of the expected kind."""


def new_measurement() -> np.ndarray:
    """A zeroed measurement record (0-d array of ``MSR_DTYPE``) with its header filled in."""
    m = np.zeros((), MSR_DTYPE)
    m["head"]["packetSize"] = MSR_SIZE
    m["head"]["datagramId"] = MSR_ID
    return m


def new_command() -> np.ndarray:
    """A zeroed command record (0-d array of ``CMD_DTYPE``) with its header filled in."""
    c = np.zeros((), CMD_DTYPE)
    c["head"]["packetSize"] = CMD_SIZE
    c["head"]["datagramId"] = CMD_ID
    return c


def encode(record: np.ndarray) -> bytes:
    """The bytes of a measurement or command record."""
    return record.tobytes()


def _decode(buf, dtype: np.dtype, size: int, dgram_id: int, what: str) -> np.ndarray:
    n = len(buf)
    if n != size:
        raise FriProtocolError(f"{what} of {n} bytes, expected {size}")
    rec = np.frombuffer(buf, dtype, count=1)[0]
    h = rec["head"]
    if int(h["datagramId"]) != dgram_id:
        raise FriProtocolError(f"{what} with datagram id 0x{int(h['datagramId']):04x}, expected 0x{dgram_id:04x}")
    if int(h["packetSize"]) != size:
        raise FriProtocolError(f"{what} declares {int(h['packetSize'])} bytes, expected {size}")
    return np.array(rec, dtype)  # a 0-d record that owns its bytes


def decode_measurement(buf) -> np.ndarray:
    """A measurement record from the bytes of one datagram; raises ``FriProtocolError``."""
    return _decode(buf, MSR_DTYPE, MSR_SIZE, MSR_ID, "measurement")


def decode_command(buf) -> np.ndarray:
    """A command record from the bytes of one datagram; raises ``FriProtocolError``."""
    return _decode(buf, CMD_DTYPE, CMD_SIZE, CMD_ID, "command")


def field_offset(dtype: np.dtype, path: str) -> tuple[int, np.dtype]:
    """Byte offset and dtype of a nested field ("intf.state") of a record dtype."""
    off = 0
    for name in path.split("."):
        dtype, o = dtype.fields[name][:2]
        off += o
    return off, dtype


class Scalars:
    """Scalar fields of a record read or written in one ``struct`` call (the driver's per-cycle
    path; a structured field lookup and its conversion cost about a microsecond each). The
    structured dtype above stays the reference: ``tests/test_protocols.py`` checks both agree."""

    def __init__(self, dtype: np.dtype, paths: tuple[str, ...]):
        fmt, pos = "<", 0
        for path in paths:  # in the order of their offsets; the gaps become pad bytes
            off, dt = field_offset(dtype, path)
            if off < pos or dt.shape:
                raise ValueError(f"{path}: not a scalar after the previous field")
            fmt += (f"{off - pos}x" if off > pos else "") + dt.char
            pos = off + dt.itemsize
        self.struct = struct.Struct(fmt)
        self.paths = paths

    def unpack(self, buf) -> tuple:
        return self.struct.unpack_from(buf)

    def pack_into(self, buf, *values) -> None:
        self.struct.pack_into(buf, 0, *values)


# what the driver reads of every measurement, in offset order
MSR_SCALARS = Scalars(MSR_DTYPE, ("head.sendSeq", "head.packetSize", "head.datagramId", "intf.state",
                                  "intf.quality", "intf.desiredMsrSampleTime", "robot.power", "robot.control",
                                  "robot.error", "robot.warning"))
# the KRL program's status and strategy in a measurement ($FRI_TO_INT[1], [2])
MSR_KRL_OFFSET = field_offset(MSR_DTYPE, "krl.intData")[0]
MSR_KRL = struct.Struct("<ii")
assert KRL_TO_STATUS_INDEX == 0 and KRL_TO_STRATEGY_INDEX == 1  # MSR_KRL reads these two, in this order
# what the driver writes into every command besides the vectors: sequence counters, then
# $FRI_FRM_INT[1] and [2] (the command to the KRL program and the strategy)
CMD_SEQ = Scalars(CMD_DTYPE, ("head.sendSeq", "head.reflSeq"))
CMD_KRL_OFFSET = field_offset(CMD_DTYPE, "krl.intData")[0]
CMD_KRL = struct.Struct("<ii")
assert KRL_FRM_CMD_INDEX == 0 and KRL_FRM_STRATEGY_INDEX == 1  # CMD_KRL writes these two, in this order


def check_measurement(n: int, scalars: tuple) -> str:
    """'' if a datagram of ``n`` bytes whose ``MSR_SCALARS`` are ``scalars`` is a measurement,
    else why not (the driver's check of every datagram, without a structured lookup)."""
    if n != MSR_SIZE:
        return f"datagram of {n} bytes (a measurement has {MSR_SIZE})"
    _, size, dgram_id = scalars[:3]
    if dgram_id != MSR_ID or size != MSR_SIZE:
        return f"datagram id 0x{dgram_id:04x} size {size} is not a measurement"
    return ""


def pose_to_frame(p: np.ndarray, R: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
    """A pose as FRI's 12 floats: the 3 x 4 matrix [R | p] row by row."""
    out = np.empty(12, np.float32) if out is None else out
    m = out.reshape(3, 4)
    m[:, :3] = R
    m[:, 3] = p
    return out


def frame_to_pose(f: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(p, R) from FRI's 12 floats (3 x 4 row-major [R | p])."""
    m = np.asarray(f, float).reshape(3, 4)
    return m[:, 3].copy(), m[:, :3].copy()


def seq_delta(new: int, old: int) -> int:
    """Packets between two u16 sequence counters (1 = consecutive), across the wrap."""
    return (int(new) - int(old)) & 0xFFFF


# -- arrival times of datagrams ---------------------------------------------------------------
SO_TIMESTAMPNS = getattr(socket, "SO_TIMESTAMPNS", 35)
_TIMESPEC = struct.Struct("@qq")
ANCILLARY_SIZE = 64  # recvmsg's ancillary buffer: room for one struct timespec


def enable_arrival_stamps(sock: socket.socket) -> bool:
    """Ask the kernel to stamp each datagram's arrival (``SO_TIMESTAMPNS``); False if it cannot."""
    try:
        sock.setsockopt(socket.SOL_SOCKET, SO_TIMESTAMPNS, 1)
        return True
    except OSError:
        return False


def arrival_time(ancillary) -> float | None:
    """The kernel's arrival stamp (``time.time()`` seconds) in recvmsg's ancillary data, if any:
    when the datagram reached the socket, however late its reader ran."""
    for level, kind, data in ancillary:
        if level == socket.SOL_SOCKET and kind == SO_TIMESTAMPNS and len(data) >= _TIMESPEC.size:
            sec, ns = _TIMESPEC.unpack_from(data)
            return sec + ns * 1e-9
    return None
