"""URDF (Pinocchio, controller) and MJCF (MuJoCo, plant) describe the same LWR 4+ + pad."""
import mujoco
import numpy as np
import pinocchio as pin
import pytest

from console.model import robot as L
from backends import sim_model as S


@pytest.fixture(scope="module")
def pin_model():
    model = pin.buildModelFromUrdf(L.URDF_PATH)
    return model, model.createData()


@pytest.fixture(scope="module")
def mj_model():
    m = mujoco.MjModel.from_xml_path(S.scene_path("rod_on_table"))
    return m, mujoco.MjData(m)


def random_configs(n=20, seed=0):
    rng = np.random.default_rng(seed)
    return rng.uniform(L.Q_MIN * 0.95, L.Q_MAX * 0.95, size=(n, 7))


def rot_err(R1, R2):
    return np.linalg.norm(pin.log3(R1.T @ R2))


def test_names_and_sizes(pin_model, mj_model):
    model, _ = pin_model
    m, _ = mj_model
    assert model.nq == 7 and m.nq == 7 and m.nv == 7 and m.nu == 7
    assert tuple(model.names[1:]) == L.JOINT_NAMES
    for i, name in enumerate(L.JOINT_NAMES):
        assert m.joint(name).qposadr[0] == i
        assert m.actuator(L.ACTUATOR_NAMES[i]).trnid[0] == m.joint(name).id
    for name in ("lwr_base", *[f"lwr_link_{i}" for i in range(1, 8)], "flange", "wts_pad"):
        assert model.existFrame(name), name
        assert mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, name) >= 0, name
    assert model.existFrame(L.SENSOR_FRAME)
    assert mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, L.SENSOR_FRAME) >= 0
    assert m.opt.timestep == pytest.approx(0.001)


def test_limits_agree(pin_model, mj_model):
    model, _ = pin_model
    m, _ = mj_model
    np.testing.assert_allclose(model.lowerPositionLimit, L.Q_MIN, atol=1e-12)
    np.testing.assert_allclose(model.upperPositionLimit, L.Q_MAX, atol=1e-12)
    np.testing.assert_allclose(model.velocityLimit, L.QD_MAX, atol=1e-12)
    np.testing.assert_allclose(model.effortLimit, L.TAU_MAX, atol=1e-12)
    for i, name in enumerate(L.JOINT_NAMES):
        j = m.joint(name)
        assert m.jnt_limited[j.id]
        np.testing.assert_allclose(m.jnt_range[j.id], [L.Q_MIN[i], L.Q_MAX[i]], atol=1e-12)
        a = m.actuator(L.ACTUATOR_NAMES[i])
        np.testing.assert_allclose(m.actuator_ctrlrange[a.id], [-L.TAU_MAX[i], L.TAU_MAX[i]], atol=1e-12)
        assert m.actuator_ctrllimited[a.id]


def test_masses_agree(pin_model, mj_model):
    model, _ = pin_model
    m, _ = mj_model
    pin_masses = np.array([model.inertias[i].mass for i in range(1, 8)])
    mj_masses = np.array([m.body_subtreemass[m.body(f"lwr_link_{i}").id] - m.body_subtreemass[m.body(f"lwr_link_{i+1}").id]
                          if i < 7 else m.body_subtreemass[m.body("lwr_link_7").id] for i in range(1, 8)])
    np.testing.assert_allclose(pin_masses, mj_masses, atol=1e-12)
    np.testing.assert_allclose(pin_masses, [2.3, 2.3, 2.3, 2.3, 1.6, 1.49, 0.109 + 0.2], atol=1e-12)


def test_fk_jacobian_gravity_agree(pin_model, mj_model):
    model, data = pin_model
    m, d = mj_model
    fs = model.getFrameId(L.SENSOR_FRAME)
    ff = model.getFrameId(L.FLANGE_FRAME)
    sid = m.site(L.SENSOR_FRAME).id
    bid = m.body(L.FLANGE_FRAME).id
    jp, jr = np.zeros((3, 7)), np.zeros((3, 7))
    for q in random_configs():
        d.qpos[:] = q
        d.qvel[:] = 0.0
        mujoco.mj_forward(m, d)
        pin.framesForwardKinematics(model, data, q)
        # FK
        assert np.linalg.norm(data.oMf[fs].translation - d.site_xpos[sid]) < 1e-6
        assert rot_err(data.oMf[fs].rotation, d.site_xmat[sid].reshape(3, 3)) < 1e-6
        assert np.linalg.norm(data.oMf[ff].translation - d.xpos[bid]) < 1e-6
        assert rot_err(data.oMf[ff].rotation, d.xmat[bid].reshape(3, 3)) < 1e-6
        # Jacobian of {s}, world-aligned
        J = pin.computeFrameJacobian(model, data, q, fs, pin.LOCAL_WORLD_ALIGNED)
        mujoco.mj_jacSite(m, d, jp, jr, sid)
        assert np.max(np.abs(J - np.vstack([jp, jr]))) < 1e-6
        Jf = pin.computeFrameJacobian(model, data, q, ff, pin.LOCAL_WORLD_ALIGNED)
        mujoco.mj_jacBody(m, d, jp, jr, bid)
        assert np.max(np.abs(Jf - np.vstack([jp, jr]))) < 1e-6
        # gravity (qfrc_bias at zero velocity holds gravity only; contacts do not enter it)
        g = pin.computeGeneralizedGravity(model, data, q)
        assert np.max(np.abs(g - d.qfrc_bias)) < 1e-6


def test_home_pose(pin_model, mj_model):
    model, data = pin_model
    m, d = mj_model
    q = L.Q_HOME
    assert q.shape == (7,)
    margin = np.min(L.Q_MAX - np.abs(q))
    assert margin >= np.radians(20.0)
    pin.framesForwardKinematics(model, data, q)
    X = data.oMf[model.getFrameId(L.SENSOR_FRAME)]
    np.testing.assert_allclose(X.translation, [0.55, 0.0, 0.130], atol=1e-9)
    np.testing.assert_allclose(X.rotation, L.HOME_SENSOR_ROT, atol=1e-9)
    assert X.rotation[:, 2] @ [0, 0, -1] > 1 - 1e-12        # {s}z straight down
    assert X.rotation[:, 0] @ [0, 1, 0] > 1 - 1e-12         # {s}x along world +y (rod axis)
    # elbow up: joint 4 origin above the wrist (joint 6 origin)
    assert data.oMi[4].translation[2] > data.oMi[6].translation[2] + 0.2
    d.qpos[:] = q
    mujoco.mj_forward(m, d)
    sid = m.site(L.SENSOR_FRAME).id
    np.testing.assert_allclose(d.site_xpos[sid], [0.55, 0.0, 0.130], atol=1e-9)
    # 2 cm above the rod top and no contact at home
    rod = m.geom("rod").id
    assert d.site_xpos[sid][2] - (d.geom_xpos[rod][2] + m.geom_size[rod][0]) == pytest.approx(0.020, abs=1e-9)
    assert d.ncon == 0


def test_cover_and_cells(mj_model):
    m, d = mj_model
    d.qpos[:] = random_configs(1, seed=3)[0]
    mujoco.mj_forward(m, d)
    sid = m.site(L.SENSOR_FRAME).id
    ps, Rs = d.site_xpos[sid], d.site_xmat[sid].reshape(3, 3)
    pad = m.body(L.PAD_BODY).id
    tiles = [m.geom(n).id for n in S.COVER_GEOMS]
    nx, ny = S.COVER_TILES
    assert len(tiles) == nx * ny
    lo, hi = np.full(2, np.inf), np.full(2, -np.inf)
    for g in tiles:
        assert m.geom_bodyid[g] == pad
        assert m.geom_type[g] == mujoco.mjtGeom.mjGEOM_BOX
        c = Rs.T @ (d.geom_xpos[g] - ps)
        half = m.geom_size[g]
        assert c[2] + half[2] == pytest.approx(0.0, abs=1e-9)       # outer face at {s}z = 0
        np.testing.assert_allclose(Rs.T @ d.geom_xmat[g].reshape(3, 3), np.eye(3), atol=1e-9)
        assert m.geom_contype[g] and m.geom_conaffinity[g]
        lo, hi = np.minimum(lo, c[:2] - half[:2]), np.maximum(hi, c[:2] + half[:2])
    # together the tiles cover exactly the active area, centred on {s}
    np.testing.assert_allclose(lo, [-7 * 0.0034, -3 * 0.0034], atol=1e-9)
    np.testing.assert_allclose(hi, [7 * 0.0034, 3 * 0.0034], atol=1e-9)
    for i in range(L.N_ROWS):
        for j in range(L.N_COLS):
            np.testing.assert_allclose(L.CELL_CENTERS_M[i, j], [(j - 6.5) * 0.0034, (i - 2.5) * 0.0034], atol=1e-12)
    # only the cover can collide among the robot's geoms
    robot_bodies = {m.body(n).id for n in ("lwr_base", *[f"lwr_link_{i}" for i in range(1, 8)], "flange", "wts_pad")}
    for gid in range(m.ngeom):
        if m.geom_bodyid[gid] in robot_bodies and gid not in tiles:
            assert m.geom_contype[gid] == 0 and m.geom_conaffinity[gid] == 0, m.geom(gid).name


def test_urdf_visuals_are_primitives():
    import xml.etree.ElementTree as ET
    root = ET.parse(L.URDF_PATH).getroot()
    colours = {mat.get("name") for mat in root.findall("material") if mat.find("color") is not None}
    visuals = root.findall("link/visual")
    assert len(visuals) >= 16
    for v in visuals:
        assert v.find("geometry/mesh") is None
        assert v.find("material").get("name") in colours


def test_robot_mjcf_loads_alone():
    m = mujoco.MjModel.from_xml_path(L.MJCF_PATH)
    assert m.nq == 7 and m.nu == 7
