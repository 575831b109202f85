"""Real-time scheduling of the emulated devices (docs/bringup.md, "Rehearsal").

A real KRC and a real sensor are other computers: their clocks never wait for the host's CPU.
On one machine the emulators run in their own processes at SCHED_FIFO ``DEVICE_PRIORITY``, above
the host's loop (console/runtime/rt.py ``LOOP_PRIORITY``): they send on time whatever the host
does, and a late send is their own (counted apart, ``late_cycles``), never the host's miss.
They sleep between cycles (never spin), so that the kernel's real-time throttling is not
reached on two cores. ``TACTILE_EMULATOR_RT=0`` declines it.
"""
from __future__ import annotations

import os

from console.runtime import rt

DEVICE_PRIORITY = rt.LOOP_PRIORITY + 5


def enter_device_realtime() -> str:
    """SCHED_FIFO at ``DEVICE_PRIORITY`` when allowed, else a raised nice level; what was granted."""
    if os.environ.get("TACTILE_EMULATOR_RT", "1") == "0":
        return "declined"
    return rt.enter_realtime(DEVICE_PRIORITY)
