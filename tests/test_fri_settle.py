"""A headless ``tactile-console run --backend hardware`` against both emulators (docs/method.md §8).

Its own module: the rig of tests/test_fri_emulated.py (an emulated KRC at 1 kHz and a loop in
the test process) is gone by then, and this process stays at normal priority, so the run and
the emulator start from normal scheduling and take SCHED_FIFO themselves, as they do when an
engineer starts them from a shell."""
import json
import os
import subprocess
import sys

import pytest

from tests.test_fri_emulated import ROOT, Emulator

pytestmark = [pytest.mark.slow, pytest.mark.flaky(reruns=2)]


def realtime_permitted() -> bool:
    try:
        old = os.sched_getscheduler(0), os.sched_getparam(0)
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(10))
    except (OSError, AttributeError):
        return False
    os.sched_setscheduler(0, *old)
    return True


def test_edge_servo_run_settles_like_the_simulation(tmp_path):
    """tactile-console run --backend hardware against both emulators: settles, every packet answered."""
    if not realtime_permitted():  # measured: without it 1-5 % of answers miss 0.8 ms and the KRC drops to MON
        pytest.skip("SCHED_FIFO is not permitted here: a 1 kHz FRI host cannot keep its deadline")
    emu = Emulator(tmp_path)
    try:
        m_path = tmp_path / "m.json"
        r = subprocess.run([sys.executable, "-m", "console", "run", "--backend", "hardware", "--fri-host", "127.0.0.1",
                            "--fri-port", str(emu.port), "--wts-device", emu.link, "--wts-calibration",
                            str(tmp_path / "none.json"), "--task", "edge-servo", "--duration", "20", "--metrics",
                            str(m_path)], cwd=ROOT, capture_output=True, text=True, timeout=120)
        assert r.returncode == 0, r.stderr
    finally:
        krc = emu.stop()
    m = json.loads(m_path.read_text())
    f = m["final"]
    assert abs(f["f"]["value"] - 5.0) <= 1.5 and abs(f["alpha_z"]["value"] - 0.2) <= 0.05
    assert m["safety"]["state"] == "ok" and m["settled"]
    d = m["backend_diagnostics"]["fri"]
    assert d["received"] == d["answered"] and d["faults"] == 0
    assert krc["bumpy_switches"] == 0 and krc["flag_changes_refused"] == 0
    assert krc["missed_in_cmd"] <= 0.01 * krc["cycles_in_cmd"]  # answers later than 0.8 ms (a loaded machine)
