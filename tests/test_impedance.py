"""Eq. 1 against the plant: damping ratios, the null-space projector, the gravity flag, a w_z step."""
import mujoco
import numpy as np
import pinocchio as pin
import pytest

from backends.sim import SimBackend
from console.model import robot
from console.law.impedance import CartesianImpedance, ImpedanceParams

POSTURES = {
    "home": robot.Q_HOME,
    "reach": np.array([0.4, -0.5, 0.3, 1.2, -0.4, -0.9, 0.6]),
    "twisted": np.array([-0.7, -1.1, -0.5, 1.8, 0.8, -0.3, -1.2]),
}


def controller(params=None):
    return CartesianImpedance(robot.controller_model(), robot.SENSOR_FRAME, robot.TAU_MAX, robot.Q_MIN,
                              robot.Q_MAX, robot.Q_HOME, params)


def plant_mass_matrix(q):
    """The MuJoCo plant's joint-space inertia (links, pad and armature) at q."""
    b = SimBackend("rod_on_table")
    b.data.qpos[b._qsl] = q
    mujoco.mj_forward(b.model, b.data)
    M = np.zeros((b.model.nv, b.model.nv))
    mujoco.mj_fullM(b.model, b.data, M)
    return M[np.ix_(b._dadr, b._dadr)]


def modal_damping_ratios(Lam, K, D):
    """zeta of each mode of Lambda xdd + D xd + K x = 0 (eigenvalues of the first-order system)."""
    n = len(K)
    Li = np.linalg.inv(Lam)
    A = np.block([[np.zeros((n, n)), np.eye(n)], [-Li @ np.diag(K), -Li @ D]])
    lam = np.linalg.eigvals(A)
    return -lam.real / np.abs(lam)


@pytest.mark.parametrize("name", POSTURES)
def test_every_cartesian_axis_has_the_configured_damping_ratio_on_the_plant(name):
    q = POSTURES[name]
    imp = controller()
    imp.compute(q, np.zeros(7), np.zeros(3), np.eye(3))  # refreshes D with the controller's model
    J = imp.kin.J
    Lam_plant = np.linalg.inv(J @ np.linalg.inv(plant_mass_matrix(q)) @ J.T)
    # per axis: the response along axis i of the plant's closed loop
    zetas = modal_damping_ratios(Lam_plant, imp.K, imp.D)
    np.testing.assert_allclose(zetas, imp.params.zeta, atol=0.1)
    np.testing.assert_allclose(imp.Lambda, Lam_plant, rtol=1e-6, atol=1e-9)  # the model is the plant's


def test_without_rotor_inertia_the_wrist_would_be_underdamped():
    """The defect this model fixes: a controller without the armature damps w_z at about 0.1."""
    q = robot.Q_HOME
    imp = CartesianImpedance(pin.buildModelFromUrdf(robot.URDF_PATH), robot.SENSOR_FRAME, robot.TAU_MAX,
                             robot.Q_MIN, robot.Q_MAX, robot.Q_HOME)
    imp.compute(q, np.zeros(7), np.zeros(3), np.eye(3))
    J = imp.kin.J
    Lam_plant = np.linalg.inv(J @ np.linalg.inv(plant_mass_matrix(q)) @ J.T)
    assert modal_damping_ratios(Lam_plant, imp.K, imp.D).min() < 0.3


def test_null_space_torque_accelerates_no_cartesian_coordinate():
    rng = np.random.default_rng(11)
    imp = controller()
    data = imp.model.createData()
    for _ in range(20):
        q = rng.uniform(robot.Q_MIN * 0.9, robot.Q_MAX * 0.9)
        imp._tick = 0
        imp.compute(q, np.zeros(7), np.zeros(3), np.eye(3))
        M = pin.crba(imp.model, data, q)
        M = np.triu(M) + np.triu(M, 1).T
        JMinv = imp.kin.J @ np.linalg.inv(M)
        assert np.abs(JMinv @ imp.Nt).max() < 1e-9
        tau0 = rng.normal(size=7) * 10
        assert np.abs(JMinv @ (imp.Nt @ tau0)).max() < 1e-9


def test_gravity_flag_leaves_gravity_out():
    q, qd = POSTURES["reach"], np.zeros(7)
    with_g, without = controller(), controller(ImpedanceParams(gravity=False))
    kin = with_g.kinematics(q, qd)
    p, R = kin.p.copy(), kin.R.copy()
    tau_g = with_g.compute(q, qd, p, R).copy()
    tau_0 = without.compute(q, qd, p, R).copy()
    g = pin.computeGeneralizedGravity(with_g.model, with_g.data, q)
    np.testing.assert_allclose(tau_g - tau_0, g, atol=1e-9)
    np.testing.assert_allclose(tau_0, without.Nt @ (20.0 * (robot.Q_HOME - q)), atol=1e-9)


@pytest.mark.slow
def test_wz_step_in_free_space_overshoots_less_than_5_percent():
    """0.05 rad about {s}z with the pad in the air (home is 2 cm above the rod)."""
    b = SimBackend("rod_on_table")
    imp = controller()
    st = b.read_state()
    kin = imp.kinematics(st.q, st.qd)
    p0, R0 = kin.p.copy(), kin.R.copy()
    R_des = R0 @ pin.exp3(np.array([0.0, 0.0, 0.05]))
    angle = []
    for _ in range(1500):
        st = b.read_state()
        imp.kinematics(st.q, st.qd)
        b.command_torque(imp.torque(st.q, st.qd, p0, R_des))
        b.step()
        angle.append(pin.log3(R0.T @ imp.kin.R)[2])
    angle = np.array(angle)
    assert angle[-100:].mean() == pytest.approx(0.05, abs=0.003)
    overshoot = (angle.max() - 0.05) / 0.05
    assert overshoot < 0.05, f"overshoot {100 * overshoot:.1f} %"
