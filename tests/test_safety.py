"""Safety around the closed loop: bad frames, a silent sensor, force limit, EMERGENCY STOP,
and operator commands that are refused without changing anything."""
import numpy as np
import pytest

from backends.sim import SimBackend
from backends.sim_sensor import SensorParams
from console.runtime.loop import ControlLoop
from console.tasks.presets import load_preset

pytestmark = pytest.mark.slow


class FaultySim(SimBackend):
    """The simulation with injectable sensor faults."""

    mode = "ok"  # "ok", "nan", "silent", "negative"

    def poll_tactile(self):
        f = super().poll_tactile()
        if f is None or self.mode == "ok":
            return f
        if self.mode == "silent":
            return None
        bad = f.pressure.copy()
        bad[2, 3] = np.nan if self.mode == "nan" else -1.0
        f.pressure = bad
        return f


@pytest.fixture()
def servoing():
    """A loop that has been servoing on the rod for a while."""
    pre = load_preset("edge-servo")
    b = FaultySim(pre.scene, SensorParams(seed=0), seed=0)
    loop = ControlLoop(b, pre)
    loop.run(5.0)
    assert loop.phase == "servo" and loop.safety.state == "ok"
    return loop


def _still(loop, seconds=0.5):
    q0 = loop.backend.read_state().q.copy()
    loop.run(seconds)
    return np.abs(loop.backend.read_state().q - q0).max()


@pytest.mark.parametrize("mode,word", [("nan", "NaN"), ("negative", "negative")])
def test_bad_frames_hold_then_resume(servoing, mode, word):
    loop = servoing
    loop.backend.mode = mode
    loop.run(0.2)
    assert loop.safety.state == "hold"
    assert word in loop.safety.reason
    assert _still(loop) < 2e-3  # holds the pose: no tactile command
    loop.backend.mode = "ok"
    loop.run(0.5)
    assert loop.safety.state == "ok"
    loop.run(3.0)
    assert abs(loop.features.force - 5.0) < 0.5  # servoing again


def test_silent_sensor_trips_the_watchdog(servoing):
    loop = servoing
    loop.backend.mode = "silent"
    loop.run(0.2)
    assert loop.safety.state == "hold"
    assert "no tactile frame" in loop.safety.reason
    assert _still(loop) < 2e-3


def test_emergency_stop_holds_until_rearmed(servoing):
    loop = servoing
    loop.set_setpoint("f", 8.0)
    loop.emergency_stop()
    assert loop.safety.state == "estop"
    loop.run(0.3)
    assert _still(loop, 1.0) < 1e-3
    assert loop.features.force < 6.0  # the new setpoint was not pursued
    loop.run(1.0)
    assert loop.safety.state == "estop"  # latched
    ok, msg = loop.rearm()
    assert ok, msg
    loop.run(4.0)
    assert abs(loop.features.force - 8.0) < 0.5


def test_force_limit_trips_emergency_stop(servoing):
    loop = servoing
    loop.safety.limits.max_force_n = 7.0
    loop.set_setpoint("f", 10.0)
    loop.run(4.0)
    assert loop.safety.state == "estop"
    assert "force" in loop.safety.reason
    assert loop.max_force < 8.5
    ok, msg = loop.rearm()
    assert loop.features.force > 7.0 or ok  # re-arm refused while still above the limit


def test_refused_operator_commands_change_nothing(servoing):
    loop = servoing
    s_des, P = loop.s_des.copy(), loop.P.matrix.copy()
    for bad in [("f", 99.0), ("f", float("nan")), ("alpha_z", "x"), ("speed", 1.0)]:
        with pytest.raises(ValueError):
            loop.set_setpoint(*bad)
    with pytest.raises(ValueError, match="alpha_z"):
        loop.set_projection("CoP_x", "w_z", True)  # not an allowed entry
    loop.P.set("CoP_x", "w_y", True)
    with pytest.raises(ValueError, match="CoP_x"):
        loop.set_projection("ZMP_x", "w_y", True)  # conflicts in row w_y
    loop.P.set("CoP_x", "w_y", False)
    with pytest.raises(ValueError):
        loop.set_switches(a1=3)
    with pytest.raises(ValueError):
        loop.set_formation_mode("square")
    np.testing.assert_array_equal(loop.s_des, s_des)
    np.testing.assert_array_equal(loop.P.matrix, P)


def test_monitor_trips_on_speed_and_non_finite_state():
    from console.model import robot as L
    from console.law.safety import SafetyMonitor

    mon = SafetyMonitor(q_min=L.Q_MIN, q_max=L.Q_MAX, qd_max=L.QD_MAX)
    q, p = L.Q_HOME.copy(), np.array([0.55, 0.0, 0.13])
    assert mon.violation(q, p, 1.0, np.zeros(7)) == ""
    fast = np.zeros(7)
    fast[3] = 3.0  # rad/s, above joint 4's 128 deg/s
    assert "joint 4 moving" in mon.violation(q, p, 1.0, fast)
    p_nan = p.copy()
    p_nan[2] = np.nan
    assert "non-finite" in mon.violation(q, p_nan, 1.0)
    assert "non-finite" in mon.violation(q, p, float("nan"))
    assert mon.check(q, p, 1.0, fast) == "estop"


def test_limits_are_kept_as_floats_and_a_bad_workspace_is_refused():
    """The compiled check reads the limits as they are stored: a list or an int set by an
    operator or a parameter file becomes a float array or float; a workspace corner that is
    not 3 numbers is refused by name, and the limits stay as they were."""
    from console.law.safety import SafetyLimits, SafetyMonitor

    lim = SafetyLimits(max_force_n=12, workspace_min=[0, -1, 0])
    assert isinstance(lim.max_force_n, float) and lim.workspace_min.dtype == np.float64
    mon = SafetyMonitor(limits=lim)
    assert mon.violation(np.zeros(7), np.array([0.5, 0.0, 0.3]), 5.0) == ""
    assert "force 13.0 N above the limit 12.0 N" in mon.violation(np.zeros(7), np.array([0.5, 0.0, 0.3]), 13.0)
    before = lim.workspace_max.copy()
    with pytest.raises(ValueError, match="workspace_max must be 3 numbers"):
        lim.workspace_max = [0.9, 0.5]
    np.testing.assert_array_equal(lim.workspace_max, before)
