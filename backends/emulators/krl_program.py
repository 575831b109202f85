"""The KRL program on the emulated KRC: ``static/krl/tactile_fri.src`` as a state machine, one
step per FRI cycle (docs/bringup.md "On the KRC").

What the program does, in the order of the .src file:

1. ``friOpen(1)``: the interface runs at 1 ms in monitor mode (MON); $FRI_TO_INT[1] = 1 (waiting).
2. wait until the host writes $FRI_FRM_INT[1] = 1 (start) or 3 (end);
3. on start: set the control strategy the host asks in $FRI_FRM_INT[2] (10 joint position, 20
   Cartesian impedance, 30 joint impedance; anything else is refused, the program keeps waiting
   and says so in $FRI_TO_INT[1] = 4), report it in $FRI_TO_INT[2], wait for a link quality of
   at least OK, ``friStart()``: command mode (CMD); $FRI_TO_INT[1] = 2;
4. stay there until the host writes anything but 1, asks another strategy, or the KRC leaves
   CMD by itself (quality UNACCEPTABLE, a drive off or in error); then ``friStop()``;
5. a new strategy with the start still set: back to 3 at once. Otherwise $FRI_TO_INT[1] = 3
   (stopped) until the host withdraws its start ($FRI_FRM_INT[1] <> 1), then 1 (waiting) and
   back to 2: a host that still asks for a start after a drop never gets command mode again
   without renewing its request;
6. on end (3): ``friStop()``, ``friClose()``; the program ends and the KRC sends no more.

The emulator (``fri_emulator.py``) owns the interface state and the arm; this class only says
what the program asks of it: ``step`` returns "start", "stop", "close" or "".
"""
from __future__ import annotations

from dataclasses import dataclass

from backends import fri_protocol as fp

SWITCH_CYCLES = 50  # cycles of a link quality of at least OK before friStart() takes effect


@dataclass
class KrlProgram:
    status: int = fp.KRL_STATUS_WAITING  # $FRI_TO_INT[1]
    strategy: int = fp.STRATEGY_JNT_POS  # $STIFFNESS.STRATEGY, reported in $FRI_TO_INT[2]
    phase: str = "waiting"  # waiting | starting | command | stopped | ended
    good_cycles: int = 0

    def step(self, cmd: int, strategy: int, quality: int, in_cmd: bool, robot_ok: bool) -> str:
        """One cycle: the host's $FRI_FRM_INT[1] and [2], the link quality, whether the interface
        is in CMD and the drives are all on without error; returns what the program calls."""
        if self.phase == "ended":
            return ""
        if cmd == fp.KRL_CMD_END and self.phase != "ended":
            self.phase, self.status = "ended", fp.KRL_STATUS_NONE
            return "close"
        if self.phase == "waiting":
            if cmd != fp.KRL_CMD_START:
                self.status = fp.KRL_STATUS_WAITING
                return ""
            if strategy not in fp.STRATEGY_MODE:
                self.status = fp.KRL_STATUS_REFUSED
                return ""
            self.strategy, self.phase, self.good_cycles = strategy, "starting", 0
            self.status = fp.KRL_STATUS_WAITING  # and on to the start in this same cycle
        if self.phase == "starting":
            if cmd != fp.KRL_CMD_START:
                self.phase, self.status = "waiting", fp.KRL_STATUS_WAITING
                return ""
            if strategy != self.strategy:  # asked for another one before the start: set that instead
                self.phase = "waiting"
                return ""
            self.good_cycles = self.good_cycles + 1 if quality >= fp.QUALITY_OK and robot_ok else 0
            if self.good_cycles >= SWITCH_CYCLES:
                self.phase, self.status = "command", fp.KRL_STATUS_COMMAND
                return "start"
            return ""
        if self.phase == "command":
            if cmd == fp.KRL_CMD_START and strategy != self.strategy and in_cmd and strategy in fp.STRATEGY_MODE:
                self.strategy, self.phase, self.good_cycles = strategy, "starting", 0  # switch: stop, set, start
                self.status = fp.KRL_STATUS_WAITING
                return "stop"
            if cmd != fp.KRL_CMD_START or not in_cmd:
                self.phase, self.status = "stopped", fp.KRL_STATUS_STOPPED
                if cmd != fp.KRL_CMD_START:
                    self.phase, self.status = "waiting", fp.KRL_STATUS_WAITING
                return "stop"
            return ""
        if self.phase == "stopped" and cmd != fp.KRL_CMD_START:
            self.phase, self.status = "waiting", fp.KRL_STATUS_WAITING
        return ""
