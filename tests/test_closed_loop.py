"""Closed-loop edge servoing on the MuJoCo plant (docs/method.md §6, first row; edge-contact paper Fig. 3).

Real physics, sensor noise on (the default 0.01 N per cell), seeds 0-4.
"""
import json
import subprocess
import sys

import numpy as np
import pytest

from console.cli import backend_factory
from console.runs.runner import run_task

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def runs():
    return {seed: run_task("edge-servo", 14.0, backend_factory("sim"), seed=seed) for seed in range(5)}


@pytest.mark.parametrize("seed", range(5))
def test_edge_servo_settles(runs, seed):
    m = runs[seed].metrics()
    f = m["final"]
    assert set(f) == {"CoP_y", "f", "alpha_z"}
    assert abs(f["alpha_z"]["value"] - 0.2) < 0.02
    assert abs(f["f"]["value"] - 5.0) < 0.3
    assert abs(f["CoP_y"]["value"]) < 0.5
    assert f["alpha_z"]["setpoint"] == 0.2 and f["f"]["setpoint"] == 5.0 and f["CoP_y"]["setpoint"] == 0.0
    assert m["settle_time_s"] is not None and m["settle_time_s"] < 10.0
    assert m["contact_lost"] is False
    assert m["safety"]["state"] == "ok"
    assert m["max_force_n"] < 8.0  # over-damped force loop: no large overshoot


def test_edge_turns_by_the_commanded_angle(runs):
    """The arm turned about {s}z until the edge sits at 0.2 rad: the rod did not move, so the
    sensor frame turned by -0.2 rad about its normal."""
    loop = runs[0].loop
    import pinocchio as pin
    from console.model import robot as L

    R = loop.impedance.kin.R
    turn = pin.log3(L.HOME_SENSOR_ROT.T @ R)
    assert turn[2] == pytest.approx(-0.2, abs=0.03)
    assert abs(turn[0]) < 0.02 and abs(turn[1]) < 0.02  # still flat on the rod


def test_history_shows_transition_and_steady_state(runs):
    h = runs[0].loop.history
    t, s = h.t[: h.n], h.s_hat[: h.n]
    servo = h.phase[: h.n] == 1
    assert servo.any() and (~servo[:10]).all()  # starts with the guarded approach
    late = t > t[-1] - 2.0
    assert np.all(np.abs(s[late, 5] - 0.2) < 0.05)
    assert np.all(np.abs(s[late, 2] - 5.0) < 1.0)


def test_cli_run_writes_metrics(tmp_path):
    out = tmp_path / "m.json"
    r = subprocess.run([sys.executable, "-m", "console", "run", "--task", "edge-servo", "--duration", "3",
                        "--metrics", str(out), "--seed", "1"], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    m = json.loads(out.read_text())
    for key in ("task", "sim_time_s", "wall_time_s", "realtime_factor", "final", "settle_time_s",
                "max_force_n", "contact_lost"):
        assert key in m
    assert m["task"] == "edge-servo"
    assert m["sim_time_s"] == pytest.approx(3.0, abs=0.01)
    assert isinstance(m["contact_lost"], bool)
    assert "realtime" in r.stdout or "real time" in r.stdout


@pytest.mark.parametrize("args,word", [
    (["run", "--task", "nope"], "edge-servo"),
    (["run", "--duration", "-1"], "positive"),
    (["run", "--duration", "abc"], "number"),
    (["run", "--bogus"], "unrecognized"),
    (["frobnicate"], "invalid choice"),
])
def test_cli_bad_input_exits_nonzero_without_traceback(args, word):
    r = subprocess.run([sys.executable, "-m", "console", *args], capture_output=True, text=True, timeout=60)
    assert r.returncode != 0
    assert "Traceback" not in r.stderr
    assert word in r.stderr
