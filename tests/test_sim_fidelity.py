"""Physical fidelity of the simulation: the plant's inertial parameters other than the
controller's (``SimBackend(mismatch=...)``), and the tactile image's moments in closed loop.

Real MuJoCo physics; the closed-loop runs are marked slow.
"""
import mujoco
import numpy as np
import pinocchio as pin
import pytest

from console.model import robot as L
from backends.sim import MISMATCH_BODIES, MISMATCH_PRESETS, PlantMismatch, SimBackend
from backends.sim_sensor import SensorParams
from console.runtime.loop import ControlLoop
from console.tasks.presets import load_preset
from console.cli import backend_factory
from console.runs.runner import run_task


def _inertials(b):
    m = b.model
    ids = [m.body(n).id for n in MISMATCH_BODIES]
    return m.body_mass[ids].copy(), m.body_ipos[ids].copy(), m.body_inertia[ids].copy()


def test_mismatch_changes_the_links_deterministically():
    base = _inertials(SimBackend())
    a, b = SimBackend(mismatch="cad"), SimBackend(mismatch="cad")
    ma, ca, ia = _inertials(a)
    for x, y in zip(_inertials(a), _inertials(b)):
        np.testing.assert_array_equal(x, y)  # the same preset gives the same plant
    k = ma / base[0]
    assert np.all(np.abs(k - 1.0) <= 0.10 + 1e-12) and np.abs(k - 1.0).max() > 0.05
    np.testing.assert_allclose(np.linalg.norm(ca - base[1], axis=1), 0.015)
    ki = ia / base[2]
    np.testing.assert_allclose(ki, ki[:, :1] * np.ones(3))  # principal moments scaled alike
    assert np.all(np.abs(ki / k[:, None] - 1.0) <= 0.25 + 1e-12)
    heavy = _inertials(SimBackend(mismatch="cad+10"))[0]
    np.testing.assert_allclose(heavy, ma * 1.1)
    # the pad, the base and the scene keep theirs; the subtree masses follow (mj_setConst)
    m0, m1 = SimBackend().model, a.model
    for name in ("wts_pad", "lwr_base", "table"):
        assert m1.body(name).mass[0] == m0.body(name).mass[0]
    assert m1.body("lwr_link_1").subtreemass[0] == pytest.approx(ma.sum() + 0.2)
    custom = SimBackend(mismatch=PlantMismatch(mass_scale=1.2, seed=3))
    np.testing.assert_allclose(_inertials(custom)[0], base[0] * 1.2)


def test_mismatch_names_are_checked():
    with pytest.raises(ValueError, match="cad"):
        SimBackend(mismatch="nope")
    with pytest.raises(ValueError):
        PlantMismatch(mass_scale=-1.0)
    assert set(MISMATCH_PRESETS) >= {"cad", "cad+10", "cad-10"}


@pytest.mark.parametrize("mismatch", [None, "cad", "cad+10"])
def test_controller_gravity_is_the_plants_only_without_mismatch(mismatch):
    """The controller's model (URDF, Pinocchio) against the plant's gravity torques."""
    model = pin.buildModelFromUrdf(L.URDF_PATH)
    data = model.createData()
    b = SimBackend(mismatch=mismatch)
    m, d = b.model, b.data
    worst = 0.0
    for q in (L.Q_HOME, L.Q_HOME + 0.3):
        d.qpos[:7] = q
        d.qvel[:] = 0.0
        mujoco.mj_forward(m, d)
        worst = max(worst, np.abs(pin.computeGeneralizedGravity(model, data, q) - d.qfrc_bias[:7]).max())
    if mismatch is None:
        assert worst < 1e-6
    else:
        assert worst > 0.5  # N m: the impedance spring has to carry it


def _check_settled(r):
    m = r.metrics()
    f = m["final"]
    assert abs(f["alpha_z"]["value"] - 0.2) < 0.02
    assert abs(f["f"]["value"] - 5.0) < 0.3
    assert abs(f["CoP_y"]["value"]) < 0.5
    assert m["settle_time_s"] is not None and m["settle_time_s"] < 10.0
    assert m["contact_lost"] is False
    assert m["safety"]["state"] == "ok"
    assert m["max_force_n"] < 8.0
    turn = pin.log3(L.HOME_SENSOR_ROT.T @ r.loop.impedance.kin.R)
    assert turn[2] == pytest.approx(-0.2, abs=0.03)
    assert abs(turn[0]) < 0.02 and abs(turn[1]) < 0.02


@pytest.mark.slow
@pytest.mark.parametrize("seed", range(5))
def test_edge_servo_settles_with_the_cad_mismatch(seed):
    _check_settled(run_task("edge-servo", 14.0, backend_factory("sim", mismatch="cad"), seed=seed))


@pytest.mark.slow
@pytest.mark.parametrize("mismatch", ["cad+10", "cad-10"])
def test_edge_servo_settles_with_a_heavier_or_lighter_arm(mismatch):
    _check_settled(run_task("edge-servo", 14.0, backend_factory("sim", mismatch=mismatch), seed=0))


@pytest.mark.slow
@pytest.mark.parametrize("axis", [1, 0])
def test_image_cop_follows_the_contact_cop_under_a_tilt(axis):
    """Edge-servo settled, then the held rotation of the setpoint tilted by 1, 2, 4 mrad about
    {s}y (along the rod) or {s}x: over the last second the frames' CoP is the contact forces'
    CoP (within 10 % or 0.1 mm) and their sum the contact force (within 5 %). Uniform
    sensitivity and no hysteresis: those are the device's own errors, measured elsewhere."""
    preset = load_preset("edge-servo")
    for tilt in (1e-3, 2e-3, 4e-3):
        b = SimBackend(preset.scene, SensorParams(seed=0, border_sensitivity=1.0, hysteresis=0.0), seed=0)
        loop = ControlLoop(b, preset, history_s=12.0)
        loop.run(8.0)
        w = np.zeros(3)
        w[axis] = tilt
        loop.servo.ref.R[:] = loop.servo.ref.R @ pin.exp3(w)
        loop.run(1.0)
        truth, image, force, total = [], [], [], []
        for _ in range(100):
            loop.run(b._frame_period)  # one frame; with one frame of latency compare to the frame before
            frame = loop.last_frame
            image.append([frame.sum(axis=0) @ L.CELL_X_M * 1e3, frame.sum(axis=1) @ L.CELL_Y_M * 1e3] / frame.sum())
            total.append(frame.sum())
            t = b.truth()
            truth.append([t["contact_cop_x_mm"], t["contact_cop_y_mm"]])
            force.append(t["contact_force_n"])
        truth, image = np.mean(truth, axis=0), np.mean(image, axis=0)
        assert np.linalg.norm(truth) > 0.2 * tilt / 1e-3  # the tilt loads one end of the rod
        assert np.all(np.abs(image - truth) <= np.maximum(0.1, 0.1 * np.abs(truth))), (tilt, image, truth)
        assert abs(np.mean(total) - np.mean(force)) <= 0.05 * np.mean(force)
