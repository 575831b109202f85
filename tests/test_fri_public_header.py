"""The FRI constants and layouts against KUKA's public ``friComm.h`` (FRI 1.0), and the WTS status
codes against Weiss's public list, each number written out here as the header declares it: never
imported from the module under test (docs/method.md §8)."""
import struct

import numpy as np
import pytest

from backends import fri_protocol as fp
from backends import wts_protocol as wp

# friComm.h, struct by struct: (field, C type, count). fri_uint16_t = H, fri_uint32_t = I,
# fri_int32_t = i, fri_float_t = f; little endian, 4-byte padding (none needed).
HEADER = [("sendSeqCount", "H", 1), ("reflSeqCount", "H", 1), ("packetSize", "H", 1), ("datagramId", "H", 1)]
KRL_DATA = [("realData", "f", 16), ("intData", "i", 16), ("boolData", "H", 1), ("fill", "H", 1)]
INTF_STATISTICS = [("answerRate", "f", 1), ("latency", "f", 1), ("jitter", "f", 1), ("missRate", "f", 1),
                   ("missCounter", "I", 1)]
INTF_STATE = [("timestamp", "f", 1), ("state", "H", 1), ("quality", "H", 1), ("desiredMsrSampleTime", "f", 1),
              ("desiredCmdSampleTime", "f", 1), ("safetyLimits", "f", 1)] + INTF_STATISTICS
ROBOT_STATE = [("power", "H", 1), ("control", "H", 1), ("error", "H", 1), ("warning", "H", 1),
               ("temperature", "f", 7)]
ROBOT_DATA = [("msrJntPos", "f", 7), ("msrCartPos", "f", 12), ("cmdJntPos", "f", 7), ("cmdJntPosFriOffset", "f", 7),
              ("cmdCartPos", "f", 12), ("cmdCartPosFriOffset", "f", 12), ("msrJntTrq", "f", 7),
              ("estExtJntTrq", "f", 7), ("estExtTcpFT", "f", 6), ("jacobian", "f", 42), ("massMatrix", "f", 49),
              ("gravity", "f", 7)]
ROBOT_COMMAND = [("cmdFlags", "I", 1), ("jntPos", "f", 7), ("cartPos", "f", 12), ("addJntTrq", "f", 7),
                 ("addTcpFT", "f", 6), ("jntStiffness", "f", 7), ("jntDamping", "f", 7), ("cartStiffness", "f", 6),
                 ("cartDamping", "f", 6)]
SIZES = {"FRI_HEADER_SIZE": 8, "FRI_KRL_DATA_SIZE": 132, "FRI_INTF_STATISTICS_SIZE": 20, "FRI_INTF_STATE_SIZE": 40,
         "FRI_ROBOT_STATE_SIZE": 36, "FRI_ROBOT_DATA_SIZE": 700, "FRI_ROBOT_COMMAND_SIZE": 236,
         "FRI_MSR_DATA_SIZE": 916, "FRI_CMD_DATA_SIZE": 376}
# our field names where they differ from the header's (the header's sendSeqCount is our sendSeq)
OUR_NAME = {"sendSeqCount": "sendSeq", "reflSeqCount": "reflSeq"}
KIND = {"H": ("u", 2), "I": ("u", 4), "i": ("i", 4), "f": ("f", 4)}


def _flat(dtype: np.dtype, prefix: str = "") -> list[tuple[str, str, int, int]]:
    """(path, kind+size, count, offset) of every leaf field of a structured dtype."""
    out = []
    for name in dtype.names:
        sub, off = dtype.fields[name][:2]
        if sub.names:
            out += [(p, k, n, off + o) for p, k, n, o in _flat(sub, f"{prefix}{name}.")]
        else:
            base = sub.base
            assert base.byteorder in ("<", "|", "=") and (base.byteorder != "=" or np.little_endian)
            out.append((f"{prefix}{name}", f"{base.kind}{base.itemsize}", int(np.prod(sub.shape or (1,))), off))
    return out


def _header_flat(parts: list[tuple[str, list]]) -> list[tuple[str, str, int, int]]:
    out, off = [], 0
    for prefix, fields in parts:
        for name, c, n in fields:
            kind, size = KIND[c]
            path = f"{prefix}.{OUR_NAME.get(name, name)}" if prefix else OUR_NAME.get(name, name)
            out.append((path, f"{kind}{size}", n, off))
            off += size * n
    return out


def test_every_field_has_the_type_offset_and_count_of_the_header():
    stats = [(n, c, k) for n, c, k in INTF_STATISTICS]
    intf = [(n, c, k) for n, c, k in INTF_STATE if (n, c, k) not in stats]
    msr = _header_flat([("head", HEADER), ("krl", KRL_DATA), ("intf", intf), ("intf.stat", stats),
                        ("robot", ROBOT_STATE), ("data", ROBOT_DATA)])
    cmd = _header_flat([("head", HEADER), ("krl", KRL_DATA), ("cmd", ROBOT_COMMAND)])
    assert _flat(fp.MSR_DTYPE) == msr
    assert _flat(fp.CMD_DTYPE) == cmd
    assert msr[-1][3] + 4 * msr[-1][2] == SIZES["FRI_MSR_DATA_SIZE"] == fp.MSR_SIZE
    assert cmd[-1][3] + 4 * cmd[-1][2] == SIZES["FRI_CMD_DATA_SIZE"] == fp.CMD_SIZE
    for name, fields in (("FRI_HEADER_SIZE", HEADER), ("FRI_KRL_DATA_SIZE", KRL_DATA),
                         ("FRI_INTF_STATISTICS_SIZE", INTF_STATISTICS), ("FRI_INTF_STATE_SIZE", INTF_STATE),
                         ("FRI_ROBOT_STATE_SIZE", ROBOT_STATE), ("FRI_ROBOT_DATA_SIZE", ROBOT_DATA),
                         ("FRI_ROBOT_COMMAND_SIZE", ROBOT_COMMAND)):
        assert struct.calcsize("<" + "".join(f"{n}{c}" for _, c, n in fields)) == SIZES[name], name


def test_datagram_ids_enums_flags_and_power_mask():
    assert (fp.MSR_ID, fp.CMD_ID) == (0x2006, 0x1005)  # FRI_DATAGRAM_ID_MSR, FRI_DATAGRAM_ID_CMD
    # FRI_STATE
    assert (fp.STATE_OFF, fp.STATE_MON, fp.STATE_CMD) == (0, 1, 2)
    # FRI_QUALITY: UNACCEPTABLE 0, BAD 1, OK 2, PERFECT 3
    assert (fp.QUALITY_UNACCEPTABLE, fp.QUALITY_BAD, fp.QUALITY_OK, fp.QUALITY_PERFECT) == (0, 1, 2, 3)
    assert fp.QUALITY_NAMES == {0: "UNACCEPTABLE", 1: "BAD", 2: "OK", 3: "PERFECT"}
    # FRI_CTRL: OTHER 0, POSITION 1, CART_IMP 2, JNT_IMP 3
    assert (fp.MODE_OTHER, fp.MODE_POSITION, fp.MODE_CART_IMP, fp.MODE_JNT_IMP) == (0, 1, 2, 3)
    # FRI_CMD_* bits
    assert (fp.FLAG_JNTPOS, fp.FLAG_JNTTRQ, fp.FLAG_JNTSTIFF, fp.FLAG_JNTDAMP) == (0x0001, 0x0004, 0x0010, 0x0020)
    assert (fp.FLAG_CARTPOS, fp.FLAG_TCPFT, fp.FLAG_CARTSTIFF, fp.FLAG_CARTDAMP) == (0x0100, 0x0400, 0x1000, 0x2000)
    # robot.power: one bit per drive, all seven on
    assert fp.POWER_ALL_ON == 0x7F
    assert fp.drives_off(0x7F) == [] and fp.drives_off(0x6F) == [5] and fp.drives_off(0x00) == [1, 2, 3, 4, 5, 6, 7]
    # the public clients' KRL convention: $FRI_FRM_INT[1] 1 start / 2 stop, [2] the strategy 10 / 20 / 30
    assert (fp.KRL_FRM_CMD, fp.KRL_FRM_STRATEGY, fp.KRL_CMD_START, fp.KRL_CMD_STOP) == (1, 2, 1, 2)
    assert (fp.STRATEGY_JNT_POS, fp.STRATEGY_CART_IMP, fp.STRATEGY_JNT_IMP) == (10, 20, 30)
    assert fp.STRATEGY_MODE == {10: 1, 20: 2, 30: 3}
    assert fp.DEFAULT_PORT == 49938


def test_robot_state_reasons():
    assert fp.robot_state_problem(0x7F, 0, 0) == ""
    assert fp.robot_state_problem(0x6F, 0, 0) == "drive 5 off (power 0x6f)"
    assert fp.robot_state_problem(0x3C, 0, 0) == "drives 1, 2, 7 off (power 0x3c)"
    assert fp.robot_state_problem(0x6F, 0x0010, 0) == "KRC error 0x0010"  # the error first: it is why
    assert fp.robot_state_problem(0x7F, 0, 0x0004) == "KRC warning 0x0004"


WEISS_STATUS = {0: "E_SUCCESS", 1: "E_NOT_AVAILABLE", 2: "E_NO_SENSOR", 3: "E_NOT_INITIALIZED",
                4: "E_ALREADY_RUNNING", 5: "E_FEATURE_NOT_SUPPORTED", 6: "E_INCONSISTENT_DATA", 7: "E_TIMEOUT",
                8: "E_READ_ERROR", 9: "E_WRITE_ERROR", 10: "E_INSUFFICIENT_RESOURCES", 11: "E_CHECKSUM_ERROR",
                12: "E_NO_PARAM_EXPECTED", 13: "E_NOT_ENOUGH_PARAMS", 14: "E_CMD_UNKNOWN", 15: "E_CMD_FORMAT_ERROR",
                16: "E_ACCESS_DENIED", 17: "E_ALREADY_OPEN"}
WEISS_TEXT = {0: "ok", 1: "not available", 2: "no sensor", 3: "not initialized", 4: "already running",
              5: "feature not supported", 6: "inconsistent data", 7: "timeout", 8: "read error", 9: "write error",
              10: "insufficient resources", 11: "checksum error", 12: "no parameter expected",
              13: "not enough parameters", 14: "unknown command", 15: "format error", 16: "access denied",
              17: "already open"}


@pytest.mark.parametrize("code", sorted(WEISS_TEXT))
def test_wts_status_codes_have_the_weiss_names(code):
    assert wp.status_text(code) == WEISS_TEXT[code]
    assert wp.STATUS_SYMBOLS[code] == WEISS_STATUS[code]


def test_wts_scale_and_named_codes():
    assert wp.FULL_SCALE == 4095 and wp.GAIN_MAX == 255
    assert (wp.STATUS_OK, wp.STATUS_CHECKSUM, wp.STATUS_UNKNOWN_COMMAND, wp.STATUS_NOT_ENOUGH_PARAMS) == (0, 11, 14, 13)
    assert "99" in wp.status_text(99)
