"""Fault injection shared by the emulators (docs/bringup.md, "Faults").

A fault is ``KIND[@T][:ARG[:ARG2]]``: KIND happens at emulator time T seconds (now if left
out) with its arguments, e.g. ``loss@5:3`` (drop 3 packets 5 s after the start),
``quality@8:0.5:0`` (quality UNACCEPTABLE for 0.5 s at t = 8 s), ``drive:5:1`` (drive 5 off for 1 s), ``disconnect:1`` (now, 1 s).
The same faults arrive at run time as JSON lines on the emulator's standard input,
``{"fault": "loss", "arg": 3}``, which is how the tests drive them.
"""
from __future__ import annotations

import json
import os
import select
import sys
from dataclasses import dataclass, field

FRI_FAULTS = {
    "loss": "drop the next N measurement packets on the way to the host (default 1)",
    "late": "the KRC stalls for MS milliseconds before its next packet (default 8)",
    "truncate": "send the next N measurement datagrams cut short (default 1)",
    "corrupt": "send the next N measurement datagrams with a wrong datagram id (default 1)",
    "disconnect": "the link goes down for S seconds (default 1): packets do not reach the host",
    "quality": "force the link quality to at most LEVEL (default 0 = UNACCEPTABLE, 1 BAD, 2 OK) for S seconds "
               "(default 0.5): quality:S:LEVEL",
    "error": "a drive error word CODE (default 0x0001: drive 1, which then switches off) for S seconds "
             "(default 0.5): error:S:CODE",
    "warning": "a drive warning word CODE (default 0x0001) for S seconds (default 0.5): warning:S:CODE",
    "drive": "drive J (1-7, default 1) off for S seconds (default 0.5): drive:J:S",
    "stop": "the KRL program leaves command mode (friStop): a state change",
}
WTS_FAULTS = {
    "loss": "skip the next N tactile frames (default 1)",
    "late": "delay the next frame by MS milliseconds (default 80)",
    "corrupt": "send the next N frames with a wrong CRC (default 1)",
    "truncate": "send the next N frames cut short (default 1)",
    "disconnect": "unplug the sensor for S seconds (default 1): the pseudo-terminal disappears",
    "refuse": "answer the next N commands (default 1) with status CODE (default 3, not initialized) and "
              "nothing else: refuse:N:CODE",
}


@dataclass(order=True)
class Fault:
    at_s: float
    kind: str = field(compare=False)
    args: tuple[float, ...] = field(default=(), compare=False)

    def arg(self, i: int, default: float) -> float:
        return float(self.args[i]) if len(self.args) > i else default


def parse_fault(text: str, kinds: dict[str, str]) -> Fault:
    """``KIND[@T][:ARG...]`` -> Fault; raises ValueError with the valid kinds."""
    head, *args = text.split(":")
    kind, _, at = head.partition("@")
    if kind not in kinds:
        raise ValueError(f"unknown fault {kind!r}; valid: {', '.join(kinds)}")
    try:
        at_s = float(at) if at else -1.0
        vals = tuple(float(a) for a in args)
    except ValueError:
        raise ValueError(f"bad fault {text!r}: expected KIND[@T][:ARG...] with numbers") from None
    return Fault(at_s, kind, vals)


class FaultSchedule:
    """Faults due at emulator times, plus the ones read from stdin as they come."""

    def __init__(self, faults: list[Fault], kinds: dict[str, str], stdin: bool = False):
        self.kinds = kinds
        self.pending = sorted(faults)
        self.stdin = stdin and not sys.stdin.closed
        self._buf = b""

    def due(self, t: float) -> list[Fault]:
        out = []
        while self.pending and self.pending[0].at_s <= t:
            out.append(self.pending.pop(0))
        return out

    def read_stdin(self) -> list[Fault]:
        """Faults (and commands) written to stdin since the last call; never blocks."""
        if not self.stdin:
            return []
        out = []
        try:
            fd = sys.stdin.fileno()
            while select.select([fd], [], [], 0)[0]:

                chunk = os.read(fd, 4096)
                if not chunk:
                    self.stdin = False
                    break
                self._buf += chunk
        except (OSError, ValueError):
            self.stdin = False
        while b"\n" in self._buf:
            line, self._buf = self._buf.split(b"\n", 1)
            line = line.strip()
            if not line:
                continue
            try:
                out.append(parse_line(line.decode(), self.kinds))
            except ValueError as e:
                print(f"emulator: {e}", file=sys.stderr, flush=True)
        return out


def parse_line(line: str, kinds: dict[str, str]):
    """A stdin line: JSON ``{"fault": KIND, "arg": x, "arg2": y}`` or ``{"cmd": ...}`` (returned as
    a dict), or the text form ``KIND[:ARG...]`` / a plain command word (``plate 2.0``)."""
    if line.startswith("{"):
        d = json.loads(line)
        if "fault" in d:
            args = tuple(float(d[k]) for k in ("arg", "arg2") if k in d)
            if d["fault"] not in kinds:
                raise ValueError(f"unknown fault {d['fault']!r}; valid: {', '.join(kinds)}")
            return Fault(-1.0, d["fault"], args)
        return d
    word = line.split()[0].split(":")[0].split("@")[0]
    if word in kinds:
        return parse_fault(line.replace(" ", ":"), kinds)
    parts = line.split()
    return {"cmd": parts[0], "args": parts[1:]}
