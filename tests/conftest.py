"""Suite-wide guard: no test module leaves its processes running for the next one.

A console, Chromium, an emulator or a Ray worker left behind by one module loads the 2-core
machine for every later module; the real-time tests (the emulated FRI link answers within
0.8 ms) then fail for a reason that is not theirs. After each module, processes the suite
started that are still alive are named in a warning and killed. "Started by the suite" is read
from the environment every child inherits (``TACTILE_TEST_SUITE``, even for an orphan), so a
second suite or a developer's console beside this one is left alone."""
from __future__ import annotations

import os
import signal
import time
import warnings

import pytest

from console.runtime import rt

SUITE_MARK = f"TACTILE_TEST_SUITE={os.getpid()}".encode()
os.environ["TACTILE_TEST_SUITE"] = str(os.getpid())  # inherited by everything the suite starts

# what the suite starts: browsers, consoles and emulators (python -m console ...), Ray
MARKERS = ("chromium", "chrome_crashpad", "headless_shell", "-m console", "console.cli", "backends.",
           "ray::", "raylet", "gcs_server", "ray/_private", "dashboard")


def _ours() -> dict[int, str]:
    """Live processes this suite started whose command line names something it starts."""
    me = os.getpid()
    out = {}
    for d in os.listdir("/proc"):
        if not d.isdigit() or int(d) == me:
            continue
        try:
            with open(f"/proc/{d}/cmdline", "rb") as f:
                cmd = f.read().replace(b"\0", b" ").decode("utf-8", "replace").strip()
            with open(f"/proc/{d}/environ", "rb") as f:
                if SUITE_MARK not in f.read().split(b"\0"):
                    continue
            with open(f"/proc/{d}/stat") as f:
                if f.read().rsplit(")", 1)[1].split()[0] == "Z":  # a zombie is already gone
                    continue
        except OSError:
            continue
        if cmd and any(m in cmd for m in MARKERS):
            out[int(d)] = cmd
    return out


@pytest.fixture(scope="session")
def _before_suite() -> set[int]:
    return set(_ours())


@pytest.fixture(scope="module", autouse=True)
def no_leftover_processes(request, _before_suite):
    yield
    t_end = time.monotonic() + 5.0
    left = {}
    while time.monotonic() < t_end:
        left = {p: c for p, c in _ours().items() if p not in _before_suite}
        if not left:
            return
        time.sleep(0.25)
    for pid in left:
        try:
            os.kill(pid, signal.SIGKILL)
        except OSError:
            pass
    names = "; ".join(f"{p}: {c[:120]}" for p, c in sorted(left.items()))
    warnings.warn(f"{request.module.__name__} left {len(left)} process(es) running, killed: {names}")


def _realtime_permitted() -> str:
    """Whether this machine lets a process run SCHED_FIFO (the 1 kHz FRI tests rely on it)."""
    if not hasattr(os, "sched_setscheduler"):
        return "no (not Linux)"
    try:
        pid = os.fork()
    except OSError as e:
        return f"unknown ({e})"
    if pid == 0:  # try it in a child, which then exits: this process keeps its scheduling
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(rt.LOOP_PRIORITY))
            os._exit(0)
        except OSError:
            os._exit(1)
    _, status = os.waitpid(pid, 0)
    return "yes" if os.waitstatus_to_exitcode(status) == 0 else "no (SCHED_FIFO refused)"


def pytest_terminal_summary(terminalreporter):
    load = ", ".join(f"{x:.1f}" for x in os.getloadavg())
    terminalreporter.write_line(f"machine: {os.cpu_count()} cores, load {load}, real-time scheduling permitted: "
                                f"{_realtime_permitted()}")
