"""The Bring-up panel's text for a state record (panels/bringup.py), without a browser: why the
driver holds, the robot's drives, the KRL program's handshake and the sensor's refused commands
are all shown (docs/bringup.md "On the KRC")."""
import json

import numpy as np

from console.runtime.shm import SAFETY_CODES, STATE_DTYPE
from panels.bringup import bringup_text


def _rec(diag: dict, safety: str = "hold", reason: str = "", latched: bool = False):
    rec = np.zeros((), STATE_DTYPE)
    rec["diag"] = json.dumps(diag).encode()
    rec["safety"] = SAFETY_CODES.index(safety)
    rec["reason"] = reason.encode()
    rec["latched"] = latched
    rec["backend"] = b"hardware"
    return rec


FRI = {"link": "connected", "peer": "127.0.0.1:1", "listen": "0.0.0.0:49938", "state": "MON", "quality": "PERFECT",
       "control": "joint impedance", "mode": "joint", "fault": "", "faults": 0, "waiting": True,
       "hold": "waiting: drive 5 off (power 0x6f)", "power": "0x6f", "drives_off": [5], "krc_error": "0x0000",
       "krc_warning": "0x0000", "robot": "drive 5 off (power 0x6f)", "krl_request": "stop", "krl_strategy_asked": 30,
       "krl_status": "monitor mode, waiting for the host's start", "krl_strategy": 30}


def test_waiting_hold_names_the_drive_and_the_krl_program():
    t = bringup_text(_rec({"fri": FRI}, reason="backend: waiting: drive 5 off (power 0x6f)"))
    assert "| holding because | **waiting: drive 5 off (power 0x6f)** |" in t
    assert "**drive 5 off (power 0x6f)**: power 0x6f (drive 5 off)" in t
    assert "| KRL program | monitor mode, waiting for the host's start; strategy 30 (host asks: stop, strategy 30) |" in t


def test_latched_fault_and_a_healthy_robot():
    f = dict(FRI, hold="", fault="KRC error 0x0010", faults=1, robot="KRC error 0x0010", krc_error="0x0010")
    t = bringup_text(_rec({"fri": f}, reason="backend: KRC error 0x0010", latched=True))
    assert "Re-arm" in t and "| fault | **KRC error 0x0010** (1 so far) |" in t
    assert "| holding because | the fault above |" in t and "error 0x0010" in t
    ok = dict(FRI, hold="", waiting=False, state="CMD", robot="ok", power="0x7f", drives_off=[],
              krl_status="command mode (friStart done)", krl_request="start")
    t = bringup_text(_rec({"fri": ok}, safety="ok"))
    assert "| holding because | not holding |" in t and "ok: power 0x7f (all 7 drives on)" in t
