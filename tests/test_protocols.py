"""FRI and WTS encodings, byte-exact (docs/method.md §8)."""
import struct

import numpy as np
import pytest

from backends import fri_protocol as fp
from backends import wts_protocol as wp

# An independent statement of the FRI layouts as struct format strings.
HEAD = "HHHH"
KRL = "16f16iHH"
INTF = "fHHfff" + "ffffI"  # timestamp is a float (friComm.h: fri_float_t timestamp)
ROBOT = "HHHH7f"
DATA = "175f"
MSR_FMT = "<" + HEAD + KRL + INTF + ROBOT + DATA
CMD_FMT = "<" + HEAD + KRL + "I58f"


def test_fri_sizes_and_offsets():
    assert fp.MSR_SIZE == 916 == struct.calcsize(MSR_FMT)
    assert fp.CMD_SIZE == 376 == struct.calcsize(CMD_FMT)
    assert fp.MSR_DTYPE.fields["intf"][1] == 140
    assert fp.MSR_DTYPE.fields["robot"][1] == 180
    assert fp.MSR_DTYPE.fields["data"][1] == 216
    assert fp.CMD_DTYPE.fields["cmd"][1] == 140


def test_fri_measurement_bytes():
    m = fp.new_measurement()
    m["head"]["sendSeq"] = 0x1234
    m["head"]["reflSeq"] = 0xBEEF
    m["krl"]["intData"][0] = -2
    m["intf"]["timestamp"] = 77
    m["intf"]["state"] = fp.STATE_CMD
    m["intf"]["quality"] = fp.QUALITY_PERFECT
    m["intf"]["desiredMsrSampleTime"] = 0.001
    m["intf"]["stat"]["missCounter"] = 9
    m["robot"]["control"] = fp.MODE_JNT_IMP
    m["robot"]["error"] = 5
    m["data"]["msrJntPos"] = np.arange(7) * 0.5
    m["data"]["gravity"][6] = 3.25
    b = fp.encode(m)
    assert b[:8] == bytes.fromhex("3412efbe9403 0620".replace(" ", ""))
    vals = struct.unpack(MSR_FMT, b)
    i = 4 + 16
    assert vals[i] == -2
    i = 4 + 16 + 16 + 2
    assert vals[i:i + 4] == (77, 2, 3, pytest.approx(0.001))
    assert vals[i + 10] == 9
    i += 11
    assert vals[i + 1] == 3 and vals[i + 2] == 5
    i += 11
    assert vals[i:i + 7] == tuple(np.arange(7) * 0.5)
    assert vals[-1] == 3.25
    back = fp.decode_measurement(b)
    assert int(back["head"]["sendSeq"]) == 0x1234
    assert back["data"]["msrJntPos"][3] == pytest.approx(1.5)


def test_fri_command_bytes():
    c = fp.new_command()
    c["head"]["reflSeq"] = 7
    c["cmd"]["cmdFlags"] = fp.FLAGS_JOINT_IMPEDANCE
    c["cmd"]["addJntTrq"] = [1, 2, 3, 4, 5, 6, 7]
    c["cmd"]["cartDamping"][5] = 0.7
    b = fp.encode(c)
    assert len(b) == 376
    assert b[6:8] == b"\x05\x10"
    vals = struct.unpack(CMD_FMT, b)
    base = 4 + 16 + 16 + 2
    assert vals[base] == 0x35
    assert vals[base + 1 + 7 + 12:base + 1 + 7 + 12 + 7] == (1, 2, 3, 4, 5, 6, 7)
    assert vals[-1] == pytest.approx(0.7)
    assert fp.decode_command(b)["cmd"]["addJntTrq"][6] == 7


def test_fri_rejects_bad_datagrams():
    b = fp.encode(fp.new_measurement())
    with pytest.raises(fp.FriProtocolError, match="915 bytes"):
        fp.decode_measurement(b[:-1])
    with pytest.raises(fp.FriProtocolError, match="datagram id"):
        fp.decode_measurement(b[:6] + b"\x05\x10" + b[8:])
    with pytest.raises(fp.FriProtocolError):
        fp.decode_command(b)
    assert fp.seq_delta(1, 0xFFFF) == 2 and fp.seq_delta(5, 5) == 0


def test_fri_pose_round_trip():
    R = np.array([[0, 1, 0], [1, 0, 0], [0, 0, -1.0]])
    p = np.array([0.5, -0.1, 0.2])
    f = fp.pose_to_frame(p, R)
    assert f[3] == pytest.approx(0.5) and f[7] == pytest.approx(-0.1) and f[1] == 1
    p2, R2 = fp.frame_to_pose(f)
    assert np.allclose(p2, p) and np.allclose(R2, R)


# -- WTS -------------------------------------------------------------------------------------
def test_crc_table_and_rule():
    assert wp.CRC_TABLE[:4] == (0x0000, 0x1021, 0x2042, 0x3063)
    assert wp.CRC_TABLE[255] == 0x1EF0
    assert wp.crc16(b"\x00") == 0x1EF0 ^ 0x00FF  # T[(0xFFFF ^ 0) & 0xFF] ^ (0xFFFF >> 8)
    assert wp.crc16(b"") == 0xFFFF
    c = wp.crc16(b"\x00")
    assert wp.crc16(b"\x00\x01") == wp.CRC_TABLE[(c ^ 1) & 0xFF] ^ (c >> 8)


def test_frame_bytes_both_crc_conventions():
    a = wp.encode_frame(0x30, b"", wp.FrameFormat(crc_preamble=True))
    b = wp.encode_frame(0x30, b"", wp.FrameFormat(crc_preamble=False))
    assert a[:6] == b[:6] == bytes.fromhex("aaaaaa300000")
    assert a[6:] == struct.pack("<H", wp.crc16(bytes.fromhex("aaaaaa300000")))
    assert b[6:] == struct.pack("<H", wp.crc16(bytes.fromhex("300000")))
    assert a != b
    f = wp.encode_frame(0x21, bytes([0, 10, 0]))
    assert f[3:6] == b"\x21\x03\x00" and f[6:9] == b"\x00\x0a\x00"
    for fmt in (wp.FrameFormat(True), wp.FrameFormat(False)):
        p = wp.FrameParser(fmt)
        assert p.feed(wp.encode_frame(0x46, b"\x00\x00\xf5\x00", fmt)) == [(0x46, b"\x00\x00\xf5\x00")]
        other = wp.FrameFormat(not fmt.crc_preamble)
        assert p.feed(wp.encode_frame(0x46, b"\x00\x00", other)) == []
        assert p.crc_errors == 1


def test_parser_resyncs_after_corrupt_and_truncated_frames():
    p = wp.FrameParser()
    good = [wp.encode_frame(0x00, bytes([i]) * 11) for i in range(4)]
    bad = bytearray(good[1])
    bad[8] ^= 0xFF  # payload byte flipped: CRC mismatch
    cut = good[2][:9]  # truncated: the next frame's preamble arrives inside it
    stream = b"\x01\x02" + good[0] + bytes(bad) + cut + good[3]
    got = []
    for i in range(0, len(stream), 5):  # byte-wise arrival in small chunks
        got += p.feed(stream[i:i + 5])
    assert [x[1][0] for x in got] == [0, 3]
    assert p.crc_errors == 1 and p.truncated == 1 and p.frames == 2
    # an absurd size field is dropped without waiting for 60 kB
    assert p.feed(b"\xaa\xaa\xaa\x00\xff\xff" + good[0]) == [(0, bytes([0]) * 11)]
    assert p.bad_size == 1


@pytest.mark.parametrize("big", [False, True])
def test_frame_payload_cell_byte_order(big):
    v = np.array([0x0102, 0x0FFF, 0, 7], np.uint16)
    pl = wp.encode_frame_payload(0xA1B2C3D4, 3, v, big_endian=big)
    assert pl[:5] == bytes.fromhex("d4c3b2a103")
    assert pl[5:7] == (b"\x01\x02" if big else b"\x02\x01")
    ts, flags, back = wp.parse_frame_payload(pl, 4, big_endian=big)
    assert (ts, flags) == (0xA1B2C3D4, 3) and back.tolist() == v.tolist()
    _, _, wrong = wp.parse_frame_payload(pl, 4, big_endian=not big)
    assert wrong[0] == 0x0201
    with pytest.raises(wp.WtsProtocolError):
        wp.parse_frame_payload(pl[:-1], 4)


def test_replies():
    m = wp.MatrixInfo(6, 14, 3.4, 3.4, 4095)
    st, rest = wp.split_status(wp.encode_matrix_info(m))
    assert st == 0 and wp.parse_matrix_info(rest) == m
    assert wp.encode_matrix_info(m)[2:6] == b"\x06\x00\x0e\x00"
    assert wp.parse_temperature(struct.pack("<h", 312)) == pytest.approx(31.2)
    assert wp.parse_system_info(wp.SYSINFO.pack(1, 2, 0x0103, 42)) == {"type": 1, "hw_rev": 2, "firmware": "1.3", "serial": 42}
    with pytest.raises(ValueError):
        wp.cmd_set_threshold(5000)


def test_cell_map_asymmetric_pattern():
    """Native 6 x 14 (x fastest): cell k at x = k % 6, y = k // 6; the long side y goes to {s}x."""
    cm = wp.CellMap(6, 14)
    flat = np.arange(84)
    a = cm.to_array(flat)
    assert a.shape == (6, 14)
    # a single lit cell at native (x=1, y=0) -> row 1, column 0
    one = np.zeros(84)
    one[1] = 1.0
    assert np.argwhere(cm.to_array(one)).tolist() == [[1, 0]]
    # an L-shaped pattern: native row y=0 fully lit plus x=0 at y=1..3
    L = np.zeros((14, 6))
    L[0, :] = 1
    L[1:4, 0] = 2
    arr = cm.to_array(L.reshape(-1))
    assert arr[:, 0].tolist() == [1] * 6 and arr[0, 1:4].tolist() == [2, 2, 2]
    assert arr.sum() == L.sum() and arr[5, 13] == 0
    assert np.array_equal(cm.to_native(a), flat)
    # flips and y-fastest order, each an explicit, different mapping
    assert wp.CellMap(6, 14, flip_cols=True).to_array(flat)[1, 13] == 1
    assert wp.CellMap(6, 14, flip_rows=True).to_array(flat)[4, 0] == 1
    yf = wp.CellMap(6, 14, x_fastest=False).to_array(flat)
    assert yf[0, 1] == 1 and yf[1, 0] == 14
    # a native 14 x 6 report (long side along x) lands the same way round
    wide = wp.CellMap(14, 6).to_array(flat)
    assert wide.shape == (6, 14) and wide[0, 1] == 1 and wide[1, 0] == 14


def test_fri_scalar_structs_agree_with_the_dtypes():
    """The driver's one-call reads and writes (fp.MSR_SCALARS, fp.CMD_SEQ, fp.CMD_KRL) land on the
    same bytes as the structured dtypes."""
    rng = np.random.default_rng(1)
    raw = bytearray(rng.integers(0, 256, fp.MSR_SIZE, dtype=np.uint8).tobytes())
    m = np.frombuffer(raw, fp.MSR_DTYPE, count=1)[0]
    want = []
    for path in fp.MSR_SCALARS.paths:
        v = m
        for name in path.split("."):
            v = v[name]
        want.append(v.item())
    got = fp.MSR_SCALARS.unpack(raw)
    np.testing.assert_array_equal(np.array(got, float), np.array(want, float))
    c = fp.new_command()
    buf = c.reshape(1).view(np.uint8)
    fp.CMD_SEQ.pack_into(buf, 0xBEEF, 0x1234)
    fp.CMD_KRL.pack_into(buf, fp.CMD_KRL_OFFSET, 1, fp.MODE_CART_IMP)
    assert (int(c["head"]["sendSeq"]), int(c["head"]["reflSeq"])) == (0xBEEF, 0x1234)
    assert c["krl"]["intData"][:2].tolist() == [1, fp.MODE_CART_IMP]
    assert int(c["head"]["datagramId"]) == fp.CMD_ID  # untouched
    with pytest.raises(ValueError, match="not a scalar"):
        fp.Scalars(fp.MSR_DTYPE, ("data.msrJntPos",))
    good = fp.encode(fp.new_measurement())
    assert fp.check_measurement(fp.MSR_SIZE, fp.MSR_SCALARS.unpack(good)) == ""
    assert "bytes" in fp.check_measurement(fp.MSR_SIZE - 1, fp.MSR_SCALARS.unpack(good))
    wrong_id = good[:6] + b"\x05\x10" + good[8:]
    assert "0x1005" in fp.check_measurement(fp.MSR_SIZE, fp.MSR_SCALARS.unpack(wrong_id))
