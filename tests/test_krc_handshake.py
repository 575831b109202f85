"""The emulated KRC's side of the KRL handshake over real UDP bytes, with a host written here
(not the project's driver): no command mode until the host writes $FRI_FRM_INT[1] = 1 with a
known strategy, the KRL program's status in $FRI_TO_INT, friStop when the host writes 2, and a
renewed start needed after a drop (static/krl/tactile_fri.src; docs/bringup.md "On the KRC").
The plant is the rigid one: no MuJoCo."""
import socket
import struct
import pytest

from tests.test_fri_emulated import Emulator

pytestmark = [pytest.mark.slow, pytest.mark.flaky(reruns=2)]

# friComm.h and the handshake, written out (not imported from the module under test)
MSR_SIZE, CMD_SIZE, MSR_ID, CMD_ID = 916, 376, 0x2006, 0x1005
STATE_OFF, STATE_MON, STATE_CMD = 0, 1, 2
CTRL_JNT_IMP = 3
FLAGS_JOINT_IMPEDANCE = 0x0001 | 0x0004 | 0x0010 | 0x0020
WAITING, COMMAND, STOPPED, REFUSED = 1, 2, 3, 4


class Host:
    """Answers every measurement at once: reflSeq, the KRL ints it is told, jntPos = measured q."""

    def __init__(self, port: int):
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", port))
        self.sock.settimeout(1.0)
        self.seq = 0
        self.ints = (0, 0)

    def cycles(self, n: int) -> list[tuple[int, int, int, int, int]]:
        """n cycles; (state, control, power, $FRI_TO_INT[1], $FRI_TO_INT[2]) of each measurement."""
        out = []
        for _ in range(n):
            data, addr = self.sock.recvfrom(2048)
            assert len(data) == MSR_SIZE and struct.unpack_from("<HH", data, 4) == (MSR_SIZE, MSR_ID)
            send_seq = struct.unpack_from("<H", data, 0)[0]
            to_status, to_strategy = struct.unpack_from("<ii", data, 8 + 64)
            state = struct.unpack_from("<H", data, 8 + 132 + 4)[0]
            power, control = struct.unpack_from("<HH", data, 8 + 132 + 40)
            q = struct.unpack_from("<7f", data, 8 + 132 + 40 + 36)
            self.seq = (self.seq + 1) & 0xFFFF
            cmd = bytearray(CMD_SIZE)
            struct.pack_into("<HHHH", cmd, 0, self.seq, send_seq, CMD_SIZE, CMD_ID)
            struct.pack_into("<ii", cmd, 8 + 64, *self.ints)
            struct.pack_into("<I7f", cmd, 8 + 132, FLAGS_JOINT_IMPEDANCE, *q)
            self.sock.sendto(bytes(cmd), addr)
            out.append((state, control, power, to_status, to_strategy))
        return out

    def close(self):
        self.sock.close()


def test_no_command_mode_until_the_host_asks(tmp_path):
    emu = Emulator(tmp_path, "--plant", "rigid")
    host = Host(emu.port)  # the emulator sends to this port: our own host answers there
    try:
        seen = host.cycles(1500)  # 1.5 s of answers that ask for nothing
        assert {s[0] for s in seen} == {STATE_MON} and seen[-1][3] == WAITING and seen[-1][2] == 0x7F
        host.ints = (2, 30)  # stop: nothing either
        assert {s[0] for s in host.cycles(300)} == {STATE_MON}
        host.ints = (1, 99)  # a strategy the program does not know
        seen = host.cycles(300)
        assert {s[0] for s in seen} == {STATE_MON} and seen[-1][3] == REFUSED
        host.ints = (1, 30)
        seen = host.cycles(500)
        assert any(s[0] == STATE_CMD for s in seen)  # within half a second
        assert seen[-1][:2] == (STATE_CMD, CTRL_JNT_IMP) and seen[-1][3:] == (COMMAND, 30)
        host.ints = (2, 30)  # stop
        seen = host.cycles(50)
        assert seen[-1][0] == STATE_MON and seen[-1][3] == WAITING
        host.ints = (1, 30)
        assert host.cycles(500)[-1][0] == STATE_CMD
        emu.fault("stop")  # the program leaves command mode by itself: the host must renew its start
        seen = host.cycles(500)
        assert seen[-1][0] == STATE_MON and seen[-1][3] == STOPPED
        host.ints = (2, 30)
        host.cycles(20)
        host.ints = (1, 30)
        assert host.cycles(500)[-1][:4] == (STATE_CMD, CTRL_JNT_IMP, 0x7F, COMMAND)
        emu.fault("drive", 5, 0.3)  # a drive off: the KRC leaves command mode, power shows it
        seen = host.cycles(100)
        assert any(s[2] == 0x6F for s in seen) and seen[-1][0] == STATE_MON
    finally:
        host.close()
        emu.stop()
