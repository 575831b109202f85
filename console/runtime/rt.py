"""Real-time scheduling for the process that runs the 1 kHz loop (docs/performance.md).

``enter_realtime()`` asks for SCHED_FIFO at ``LOOP_PRIORITY`` so that a busy console, browser or
recorder on the same cores cannot delay a tick; without the permission it raises the nice level
instead (as it does when ``TACTILE_CONTROL_RT=0`` declines SCHED_FIFO). The kernel's real-time throttling
(``sched_rt_runtime_us``) keeps the machine usable whatever the loop does.
"""
from __future__ import annotations

import os

LOOP_PRIORITY = 10  # the control process, the headless run on a device clock, the emulated KRC
SENSOR_PRIORITY = 5  # the WTS sensor process: below the loop, above everything else


def enter_realtime(priority: int = LOOP_PRIORITY) -> str:
    """Best effort; returns what was granted: "fifo", "nice" or "none"."""
    try:
        if os.environ.get("TACTILE_CONTROL_RT", "1") == "0":
            raise OSError("declined")
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
        return "fifo"
    except (OSError, AttributeError):
        try:
            os.nice(-5)
            return "nice"
        except (OSError, AttributeError):
            return "none"


def saved_scheduling():
    """The process's scheduling now, for ``restore``."""
    try:
        return os.sched_getscheduler(0), os.sched_getparam(0)
    except (OSError, AttributeError):
        return None


def restore(saved) -> None:
    """Back to the scheduling ``saved_scheduling`` returned (a nice level stays raised)."""
    if saved is not None:
        try:
            os.sched_setscheduler(0, *saved)
        except OSError:
            pass
