"""The servo law's frames, signs and limits (docs/method.md §5, eq. 2, 6, 7, 8)."""
import numpy as np
import pinocchio as pin
import pytest

from console.model.jacobian import Projection
from console.law.servo import ServoGains, TactileServo

NAN = np.nan


def rot(axis, angle):
    return pin.exp3(np.asarray(axis, float) / np.linalg.norm(axis) * angle)


R0 = rot([0.3, -1.0, 0.5], 2.1)  # an arbitrary orientation of {s} in {g}
P0 = np.array([0.5, 0.1, 0.2])


def make(kp=None, ki=None, **kw):
    g = ServoGains(kp=np.full(6, 0.5) if kp is None else kp, ki=np.zeros(6) if ki is None else ki, **kw)
    sv = TactileServo(g, dt=0.01)
    sv.reset(P0, R0)
    return sv


def s_hat(cop_y=0.0, f=5.0, alpha=0.0, cop_x=0.0, zmp_x=0.0, zmp_y=0.0):
    return np.array([cop_x, cop_y, f, zmp_x, zmp_y, alpha])


def test_cop_error_moves_sensor_towards_contact_in_s_frame():
    sv = make(max_step_mm=10)
    P = Projection.from_entries([("CoP_y", "y")])
    x = sv.update(s_hat(cop_y=2.0), np.array([NAN, 0.0, NAN, NAN, NAN, NAN]), P, P0, R0)
    d = R0.T @ (x.p - P0)  # displacement in {s}
    # contact at +2 mm in {s}y: move {s} by +kp * 2 mm along its own y
    np.testing.assert_allclose(d, [0.0, 0.5 * 2.0e-3, 0.0], atol=1e-12)
    np.testing.assert_allclose(x.R, R0, atol=1e-12)


def test_force_error_moves_along_sensor_normal():
    sv = make(max_step_mm=10)
    P = Projection.from_entries([("f", "z")])
    x = sv.update(s_hat(f=2.0), np.array([NAN, NAN, 5.0, NAN, NAN, NAN]), P, P0, R0)
    np.testing.assert_allclose(R0.T @ (x.p - P0), [0, 0, 0.5 * 3.0e-3], atol=1e-12)
    x = sv.update(s_hat(f=8.0), np.array([NAN, NAN, 5.0, NAN, NAN, NAN]), P, P0, R0)
    np.testing.assert_allclose(R0.T @ (x.p - P0), [0, 0, -0.5 * 3.0e-3], atol=1e-12)


def test_alpha_error_turns_about_sensor_normal():
    sv = make(max_step_rad=0.1)
    P = Projection.from_entries([("alpha_z", "w_z")])
    x = sv.update(s_hat(alpha=0.0), np.array([NAN, NAN, NAN, NAN, NAN, 0.01]), P, P0, R0)
    w = pin.log3(R0.T @ x.R)  # rotation in {s}
    # the edge must turn by +0.01 in {s}: turn {s} by -kp * 0.01 about its z
    np.testing.assert_allclose(w, [0, 0, -0.5 * 0.01], atol=1e-12)
    np.testing.assert_allclose(x.p, P0, atol=1e-12)


def test_inactive_rows_hold_the_latched_pose():
    sv = make()
    P = Projection.from_entries([("f", "z")])
    s_des = np.array([NAN, NAN, 5.0, NAN, NAN, NAN])
    moved = P0 + R0 @ np.array([1e-3, -2e-3, 0.0])  # pushed sideways by friction
    x = sv.update(s_hat(f=5.0), s_des, P, moved, R0)
    np.testing.assert_allclose(x.p, P0, atol=1e-12)  # setpoint stays where it was latched


def test_step_and_offset_limits():
    sv = make(kp=np.full(6, 5.0), max_step_mm=0.5, max_step_rad=0.01, max_offset_mm=15)
    P = Projection.from_entries([("CoP_y", "y"), ("alpha_z", "w_z")])
    x = sv.update(s_hat(cop_y=10.0, alpha=1.0), np.array([NAN, 0.0, NAN, NAN, NAN, 0.0]), P, P0, R0)
    assert np.linalg.norm(x.p - P0) == pytest.approx(0.5e-3)
    assert np.linalg.norm(pin.log3(R0.T @ x.R)) == pytest.approx(0.01)


def test_integral_removes_steady_error_and_is_bounded():
    sv = make(kp=np.zeros(6), ki=np.full(6, 2.0), max_step_mm=100, max_offset_mm=15)
    P = Projection.from_entries([("f", "z")])
    s_des = np.array([NAN, NAN, 5.0, NAN, NAN, NAN])
    for _ in range(10):
        x = sv.update(s_hat(f=4.0), s_des, P, P0, R0)
    # ki * integral = 2 mm/(N s) * 1 N * 0.1 s = 0.2 mm
    assert (R0.T @ (x.p - P0))[2] == pytest.approx(0.2e-3)
    for _ in range(10000):
        x = sv.update(s_hat(f=0.0), s_des, P, P0, R0)
    assert (R0.T @ (x.p - P0))[2] == pytest.approx(15e-3)  # anti-windup at the offset limit


def test_missing_setpoint_for_active_feature_raises():
    sv = make()
    P = Projection.from_entries([("f", "z")])
    with pytest.raises(ValueError, match="f"):
        sv.update(s_hat(), np.full(6, NAN), P, P0, R0)


def test_gain_validation():
    with pytest.raises(ValueError, match="kp"):
        ServoGains(kp=np.full(6, -1.0))
    with pytest.raises(ValueError, match="max_step_mm"):
        ServoGains(max_step_mm=0.0)
    with pytest.raises(ValueError, match="ki"):
        ServoGains(ki=np.full(6, np.nan))


@pytest.mark.parametrize("des, meas, want", [(1.50, -1.55, -0.0916), (-1.50, 1.55, 0.0916), (0.2, 0.1, 0.1),
                                              (1.5707, -1.5707, -0.0002), (-1.2, 1.3, 0.6416)])
def test_edge_angle_error_wraps_modulo_pi(des, meas, want):
    from console.model.jacobian import feature_difference, wrap_angle_error

    assert float(wrap_angle_error(des - meas)) == pytest.approx(want, abs=1e-3)
    servo = TactileServo()
    P = Projection.from_entries([("alpha_z", "w_z")])
    s_des, s_hat = np.full(6, np.nan), np.zeros(6)
    s_des[5], s_hat[5] = des, meas
    assert servo.feature_error(s_hat, s_des, P)[5] == pytest.approx(want, abs=1e-3)
    assert feature_difference(s_des, s_hat)[5] == pytest.approx(want, abs=1e-3)


def test_settle_bands_and_plots_see_the_wrapped_angle():
    from panels.plots import plotted_features

    s = np.zeros((4, 6))
    s[:, 5] = [1.55, -1.56, 1.57, -1.55]
    d = np.full((4, 6), np.nan)
    d[:, 5] = 1.5
    out = plotted_features(s, d)
    np.testing.assert_allclose(out[:, 5], [1.55, np.pi - 1.56, 1.57, np.pi - 1.55], atol=1e-9)
