"""ControlLoop on the simulation, fast: the guarded approach reaching contact, refused
commands changing nothing, EMERGENCY STOP freezing the pose and re-arm, pause holding the
pose, and a failing backend putting the loop on hold until it answers again.

Each test builds its own loop on the MuJoCo plant (``console.cli.make_backend``, as the
command line does) and runs a few simulated seconds in lockstep (about 1 s of wall time each
on an idle 2-core machine).
"""
from __future__ import annotations

import numpy as np
import pytest

from console.runtime import commands
from console.runtime.backend import Backend, BackendError
from console.cli import make_backend
from console.model.jacobian import SHAT_NAMES
from console.runtime.loop import ControlLoop
from console.tasks.presets import load_preset

F = SHAT_NAMES.index("f")


@pytest.fixture()
def loop():
    pre = load_preset("edge-servo")
    return ControlLoop(make_backend("sim", pre.scene, 0), pre)


def sensor_p(loop) -> np.ndarray:
    """The measured sensor position {s} in {g} (m), from the current joint state."""
    st = loop.backend.read_state()
    return loop.impedance.kinematics(st.q, st.qd).p.copy()


def run_until_servo(loop, limit_s: float = 3.0) -> float:
    """Run until the loop servos; returns the simulated time it took."""
    t0 = loop.backend.read_state().t
    while loop.phase != "servo":
        assert loop.backend.read_state().t - t0 < limit_s, \
            f"no contact within {limit_s} s (force {loop.features and loop.features.force})"
        assert loop.safety.state == "ok", loop.safety.reason
        loop.run(0.05)
    return loop.backend.read_state().t - t0


def test_guarded_approach_reaches_contact(loop):
    assert loop.phase == "approach" and loop.safety.state == "ok"
    p0 = sensor_p(loop)
    down = loop.impedance.kinematics(loop.backend.read_state().q, loop.backend.read_state().qd).R[:, 2].copy()
    loop.run(0.5)
    assert loop.phase == "approach"  # the rod is further than 5 mm away
    moved = sensor_p(loop) - p0
    # the guarded move goes along {s}z at the preset's 10 mm/s (the impedance spring lags a little)
    assert 2e-3 < moved @ down < 6e-3, moved
    assert np.linalg.norm(moved - (moved @ down) * down) < 0.5e-3, "the approach left the {s}z line"
    t = 0.5 + run_until_servo(loop, 3.0)
    assert 1.0 < t < 3.0, t
    assert loop.features.force > loop.preset.contact_force_n
    assert loop.servo_start_t is not None and loop.safety.state == "ok"
    loop.run(1.0)  # bumpless: pressing on, no spring back off the rod
    assert loop.phase == "servo" and loop.features.in_contact and not loop.contact_lost
    assert loop.features.force > 2.0


def test_refused_commands_change_nothing(loop):
    run_until_servo(loop)
    s_des, P = loop.s_des.copy(), loop.P.matrix.copy()
    a, mode = (loop.a1, loop.a2), loop.formation_mode
    refused = [
        ({"op": "setpoint", "name": "f", "value": 99.0}, "outside"),
        ({"op": "setpoint", "name": "f", "value": "abc"}, "number"),
        ({"op": "setpoint", "name": "speed", "value": 1.0}, "unknown setpoint"),
        ({"op": "projection", "feature": "ZMP_y", "axis": "y", "on": True}, r"P\[CoP_y,y\] is already active"),
        ({"op": "projection", "feature": "CoP_x", "axis": "w_z", "on": True}, "alpha_z"),
        ({"op": "switches", "a1": 3}, "a1"),
        ({"op": "formation", "mode": "square"}, "formation"),
        ({"op": "gains", "axis": "q", "kp": 1.0}, "unknown axis"),
        ({"op": "frobnicate"}, "unknown command"),
    ]
    for cmd, msg in refused:
        with pytest.raises(ValueError, match=msg):
            commands.apply(loop, cmd)
    np.testing.assert_array_equal(loop.s_des, s_des)
    np.testing.assert_array_equal(loop.P.matrix, P)
    assert (loop.a1, loop.a2) == a and loop.formation_mode == mode
    loop.run(0.5)  # and the loop servos on as before
    assert loop.phase == "servo" and loop.safety.state == "ok"
    # an accepted command does change the loop (the refusals above were not no-ops by accident)
    assert commands.apply(loop, {"op": "setpoint", "name": "f", "value": 6.0}) == "f setpoint = 6 N"
    assert loop.s_des[F] == 6.0


def test_emergency_stop_freezes_the_pose_until_rearmed(loop):
    run_until_servo(loop)
    loop.run(0.5)
    commands.apply(loop, {"op": "setpoint", "name": "f", "value": 10.0})  # something to pursue
    commands.apply(loop, {"op": "estop"})
    assert loop.safety.state == "estop" and "EMERGENCY STOP" in loop.safety.reason
    # the pose setpoint is the measured pose of the moment: the impedance commands no wrench
    np.testing.assert_allclose(loop.x_des.p, sensor_p(loop), atol=1e-9)
    loop.run(0.2)  # the impedance settles on the frozen setpoint
    p0, f0 = sensor_p(loop), loop.features.force
    loop.run(1.0)
    moved = np.abs(sensor_p(loop) - p0).max()
    assert moved < 0.3e-3, f"sensor moved {moved * 1e3:.3f} mm during EMERGENCY STOP"
    assert loop.safety.state == "estop"  # latched
    assert abs(loop.features.force - f0) < 0.5  # the 10 N setpoint was not pursued
    msg = commands.apply(loop, {"op": "rearm"})
    assert msg == "re-armed" and loop.safety.state == "ok" and loop.phase == "servo"
    loop.run(1.5)
    assert loop.features.force > f0 + 1.0, "re-armed loop did not servo towards the new setpoint"


def test_rearm_is_refused_while_the_cause_persists(loop):
    run_until_servo(loop)
    lim = loop.safety.limits
    z_min = lim.workspace_min[2]
    lim.workspace_min[2] = sensor_p(loop)[2] + 0.01  # the pad is now below the workspace floor
    loop.run(0.1)
    assert loop.safety.state == "estop" and "left the workspace" in loop.safety.reason
    loop.run(0.5)  # held there: the cause persists
    with pytest.raises(ValueError, match="cannot re-arm: sensor at .* left the workspace"):
        commands.apply(loop, {"op": "rearm"})
    assert loop.safety.state == "estop"
    lim.workspace_min[2] = z_min  # cause gone: re-arm works
    assert commands.apply(loop, {"op": "rearm"}) == "re-armed" and loop.safety.state == "ok"


def test_pause_holds_the_pose(loop):
    loop.run(0.3)
    assert loop.phase == "approach"
    loop.set_paused(True)
    assert loop.holding
    np.testing.assert_allclose(loop.x_des.p, sensor_p(loop), atol=1e-9)  # frozen where the arm is
    loop.run(0.2)
    p0 = sensor_p(loop)
    loop.run(1.0)  # unpaused, the approach would move 10 mm in this second
    moved = np.abs(sensor_p(loop) - p0).max()
    assert moved < 0.3e-3, f"sensor moved {moved * 1e3:.3f} mm while paused"
    assert loop.phase == "approach" and loop.safety.state == "ok"
    loop.set_paused(False)
    assert not loop.holding
    loop.run(0.5)  # the guarded approach goes on from where the arm is
    assert np.linalg.norm(sensor_p(loop) - p0) > 2e-3
    run_until_servo(loop, 3.0)


class FlakyBackend(Backend):
    """The simulation behind a link that can fail: ``fail = {"read_state": n, "step": n}``
    makes the next n calls of that method raise ``BackendError``."""

    def __init__(self, inner: Backend):
        self.inner = inner
        self.name, self.is_simulation = inner.name, inner.is_simulation
        self.dt, self.tactile_rate_hz = inner.dt, inner.tactile_rate_hz
        self.fail = {"read_state": 0, "step": 0}
        self.raised = 0

    def _maybe_fail(self, what: str) -> None:
        if self.fail[what] > 0:
            self.fail[what] -= 1
            self.raised += 1
            raise BackendError(f"{what}: link lost")

    def reset(self, seed=None):
        self.inner.reset(seed)

    def read_state(self):
        self._maybe_fail("read_state")
        return self.inner.read_state()

    def poll_tactile(self):
        return self.inner.poll_tactile()

    def command_torque(self, tau):
        self.inner.command_torque(tau)

    def step(self):
        self._maybe_fail("step")
        self.inner.step()

    def truth(self):
        return self.inner.truth()

    def close(self):
        self.inner.close()


@pytest.mark.parametrize("method", ["read_state", "step"])
def test_backend_error_holds_then_releases(method):
    pre = load_preset("edge-servo")
    b = FlakyBackend(make_backend("sim", pre.scene, 0))
    loop = ControlLoop(b, pre)
    run_until_servo(loop)
    loop.run(0.3)
    b.fail[method] = 20
    for _ in range(10):
        loop.tick()  # never raises
    assert loop.safety.state == "hold"
    assert loop.safety.reason == f"backend: {method}: link lost"
    assert loop.backend_error == f"{method}: link lost" and loop.holding
    p_hold = loop.x_des.p.copy()
    while b.fail[method]:  # the rest of the failures (each failing tick retries once)
        loop.tick()
        assert loop.safety.state == "hold"
    assert b.raised == 20
    loop.tick()  # the backend answers again: the hold clears on this very tick
    assert loop.safety.state == "ok" and loop.safety.reason == "" and loop.backend_error == ""
    assert np.abs(loop.x_des.p - p_hold).max() < 1e-3  # held where the arm was
    loop.run(1.0)  # and servos on
    assert loop.phase == "servo" and loop.safety.state == "ok"
    assert abs(loop.features.force - 5.0) < 2.0


def test_backend_error_does_not_clear_an_emergency_stop():
    pre = load_preset("edge-servo")
    b = FlakyBackend(make_backend("sim", pre.scene, 0))
    loop = ControlLoop(b, pre)
    loop.run(0.2)
    loop.emergency_stop()
    b.fail["step"] = 5
    for _ in range(20):
        loop.tick()
    assert b.raised == 5
    assert loop.safety.state == "estop" and "EMERGENCY STOP" in loop.safety.reason
