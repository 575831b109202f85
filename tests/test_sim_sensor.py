"""Simulated WTS-0614 on real MuJoCo contacts: the pad is pressed onto the fixed rod."""
import mujoco
import numpy as np
import pytest

from console import robot as L
from backends import sim_model as S
from backends.sim_sensor import SensorParams, SimTactileSensor

CLEAN = dict(noise_std_n=0.0, drift_n_per_s=0.0)


def press(m, force, yaw=0.0, offset=(0.0, 0.0), T=1.2, K=1000.0):
    """Cartesian impedance on {s} (MuJoCo's own Jacobian + gravity compensation): approach from
    Q_HOME straight down at 5 cm/s to a setpoint force/K below the rod top; returns MjData."""
    d = mujoco.MjData(m)
    d.qpos[:] = L.Q_HOME
    mujoco.mj_forward(m, d)
    sid = m.site(L.SENSOR_FRAME).id
    jp, jr = np.zeros((3, 7)), np.zeros((3, 7))
    c, s = np.cos(yaw), np.sin(yaw)
    R_des = L.HOME_SENSOR_ROT @ np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    rod_top = S.ROD_CENTER[2] + S.ROD_RADIUS_M
    dt = m.opt.timestep
    for k in range(int(T / dt)):
        mujoco.mj_jacSite(m, d, jp, jr, sid)
        p = d.site_xpos[sid]
        R = d.site_xmat[sid].reshape(3, 3)
        z = max(rod_top - force / K, 0.130 - 0.05 * k * dt)
        p_des = np.array([S.ROD_CENTER[0] + offset[0], S.ROD_CENTER[1] + offset[1], z])
        er = 0.5 * sum(np.cross(R[:, i], R_des[:, i]) for i in range(3))
        F = K * (p_des - p) - 2.8 * np.sqrt(K) * (jp @ d.qvel)
        M = 100.0 * er - 5.0 * (jr @ d.qvel)
        tau = d.qfrc_bias + jp.T @ F + jr.T @ M - 1.0 * d.qvel
        d.ctrl[:] = np.clip(tau, -L.TAU_MAX, L.TAU_MAX)
        mujoco.mj_step(m, d)
    return d


@pytest.fixture(scope="module")
def model():
    return mujoco.MjModel.from_xml_path(S.scene_path("rod_on_table"))


@pytest.fixture(scope="module")
def pressed_along(model):
    """Rod along {s}x under the pad centre, about 5 N."""
    return press(model, 5.5)


@pytest.fixture(scope="module")
def pressed_across(model):
    """Rod along {s}y (pad turned 90 deg), about 8 N."""
    return press(model, 9.0, yaw=np.pi / 2)


def _check_finite(x):
    assert x.shape == (6, 14) and x.dtype == np.float64
    assert np.all(np.isfinite(x)) and np.all(x >= 0.0)


@pytest.mark.parametrize("which", ["pressed_along", "pressed_across"])
def test_sum_matches_contact_force(model, which, request):
    d = request.getfixturevalue(which)
    sen = SimTactileSensor(model, SensorParams(border_sensitivity=1.0, **CLEAN))
    total = sen.contact_normal_force(d)
    assert 3.0 <= total <= 10.0
    cells = sen.cell_forces(d)
    _check_finite(cells)
    assert abs(cells.sum() - total) <= 0.05 * total
    frame = sen.sample(d, 0.0)
    _check_finite(frame)
    assert abs(frame.sum() - total) <= 0.05 * total
    # soft rubber: the pad sinks a little into the rod, not through it
    pen = -np.min(d.contact.dist[: d.ncon])
    assert 0.2e-3 < pen < 2.5e-3
    # only the cover touches anything
    cover = {model.geom(n).id for n in S.COVER_GEOMS}
    for g1, g2 in d.contact.geom[: d.ncon]:
        assert g1 in cover or g2 in cover


def _lit_cells(model, d):
    """True cell forces of a press (uniform sensitivity, no noise) and the cells above 2 % of the peak."""
    f = SimTactileSensor(model, SensorParams(border_sensitivity=1.0, **CLEAN)).cell_forces(d)
    return f, f > 0.02 * f.max()


def test_centred_edge_lights_centre_rows(model, pressed_along):
    f, lit = _lit_cells(model, pressed_along)
    rows = np.flatnonzero(lit.any(axis=1))
    assert set(rows) <= {1, 2, 3, 4} and {2, 3} <= set(rows)
    assert lit[2].all() and lit[3].all()          # the rod spans the whole long side
    assert f[[0, 5]].sum() == 0.0
    cop_y = (f.sum(axis=1) @ L.CELL_Y_M) / f.sum()
    assert abs(cop_y) < 0.5e-3


def test_rod_across_lights_centre_columns(model, pressed_across):
    f, lit = _lit_cells(model, pressed_across)
    cols = np.flatnonzero(lit.any(axis=0))
    assert set(cols) <= {5, 6, 7, 8} and {6, 7} <= set(cols)
    cop_x = (f.sum(axis=0) @ L.CELL_X_M) / f.sum()
    assert abs(cop_x) < 0.5e-3


def test_border_less_sensitive(model, pressed_along):
    sen = SimTactileSensor(model, SensorParams(border_sensitivity=0.85, **CLEAN))
    true = sen.cell_forces(pressed_along)
    frame = sen.sample(pressed_along, 0.0)
    # same true load at the ends of the rod and in the middle of the pad ...
    assert true[2:4, [0, 13]].mean() == pytest.approx(true[2:4, 6:8].mean(), rel=0.05)
    # ... reads less at the border columns
    ratio = frame[2:4, [0, 13]].mean() / frame[2:4, 6:8].mean()
    assert ratio == pytest.approx(0.85, rel=0.05)
    sens = sen.sensitivity
    assert sens[0, 0] == sens[5, 7] == sens[3, 13] == 0.85 and sens[2, 6] == 1.0
    uniform = sen.apply_effects(np.full((6, 14), 1.0), 0.0)
    assert np.all(uniform[0] < uniform[2, 6]) and np.all(uniform[1:5, 1:13] == 1.0)


def test_saturation(model):
    sen = SimTactileSensor(model, SensorParams(border_sensitivity=1.0, **CLEAN))
    x = np.zeros((6, 14))
    x[2, 3], x[2, 4], x[2, 5], x[2, 6], x[2, 7] = 1.0, 2.9, 5.0, 50.0, np.inf
    y = sen.apply_effects(x, 0.0)
    assert y[2, 3] == pytest.approx(1.0)                   # linear below the knee
    assert 2.6 < y[2, 4] < 2.9                             # bending near full scale
    assert 2.85 < y[2, 5] <= 2.9 and y[2, 6] == pytest.approx(2.9)
    assert y[2, 7] == pytest.approx(2.9) and np.all(y <= 2.9)
    s = np.linspace(0, 10, 200)                             # monotone, continuous
    out = np.array([sen.apply_effects(np.full((6, 14), v), 0.0)[2, 6] for v in s])
    assert np.all(np.diff(out) >= 0) and np.max(np.diff(out)) < 0.06
    with_noise = SimTactileSensor(model, SensorParams(noise_std_n=0.05, seed=1))
    for _ in range(20):
        assert np.all(with_noise.apply_effects(np.full((6, 14), 10.0), 0.0) <= 2.9)


def test_noise_reproducible_and_never_negative(model, pressed_along):
    p = SensorParams(noise_std_n=0.02, drift_n_per_s=0.05, seed=42)
    a, b = SimTactileSensor(model, p), SimTactileSensor(model, p)
    fa = [a.sample(pressed_along, 0.01 * k) for k in range(20)]
    fb = [b.sample(pressed_along, 0.01 * k) for k in range(20)]
    for x, y in zip(fa, fb):
        np.testing.assert_array_equal(x, y)
        _check_finite(x)
    assert not np.array_equal(fa[0], fa[1])
    c = SimTactileSensor(model, SensorParams(noise_std_n=0.02, drift_n_per_s=0.05, seed=7))
    assert not np.array_equal(c.sample(pressed_along, 0.0), fa[0])
    a.reset()
    np.testing.assert_array_equal(a.sample(pressed_along, 0.0), fa[0])
    a.reset(seed=7)
    c.reset()
    np.testing.assert_array_equal(a.sample(pressed_along, 0.0), c.sample(pressed_along, 0.0))
    # the noise has the requested spread on loaded cells below the knee
    q = SimTactileSensor(model, SensorParams(noise_std_n=0.02, seed=3))
    frames = np.array([q.apply_effects(np.full((6, 14), 1.0), 0.0) for _ in range(200)])
    assert frames.std(axis=0).mean() == pytest.approx(0.02, rel=0.1)


def test_drift_random_walk(model):
    sen = SimTactileSensor(model, SensorParams(noise_std_n=0.0, drift_n_per_s=0.1, seed=5, border_sensitivity=1.0))
    ones = np.full((6, 14), 1.0)
    for k in range(101):                                   # 1 s at 100 Hz
        y = sen.apply_effects(ones, 0.01 * k)
    dev = (y - 1.0).std()
    assert 0.05 < dev < 0.2                                # ~ 0.1 N after 1 s


def test_no_contact_and_nan_inputs(model):
    d = mujoco.MjData(model)
    d.qpos[:] = L.Q_HOME
    mujoco.mj_forward(model, d)
    sen = SimTactileSensor(model, SensorParams(seed=0))
    assert sen.contact_normal_force(d) == 0.0
    assert np.all(sen.cell_forces(d) == 0.0)
    x = sen.sample(d, 0.0)
    _check_finite(x)
    assert x.max() < 0.1
    bad = np.full((6, 14), np.nan)
    _check_finite(sen.apply_effects(bad, 0.01))
    out = np.empty((6, 14))
    assert sen.sample(d, 0.02, out=out) is out
    _check_finite(out)


def test_spread_preserves_sum(model, pressed_across):
    sen0 = SimTactileSensor(model, SensorParams(border_sensitivity=1.0, **CLEAN))
    sen = SimTactileSensor(model, SensorParams(border_sensitivity=1.0, spread=0.3, **CLEAN))
    a, b = sen0.sample(pressed_across, 0.0), sen.sample(pressed_across, 0.0)
    assert b.sum() == pytest.approx(a.sum(), rel=1e-9)
    assert np.count_nonzero(b > 1e-6) > np.count_nonzero(a > 1e-6)
    corner = np.zeros((6, 14))
    corner[0, 0] = 1.0
    y = sen.apply_effects(corner, 0.0)
    assert y.sum() == pytest.approx(1.0) and y[0, 1] == pytest.approx(0.15) and y[1, 0] == pytest.approx(0.15)


def test_elliptic_cones_give_the_same_total(model):
    m = mujoco.MjModel.from_xml_path(S.scene_path("rod_on_table"))
    m.opt.cone = mujoco.mjtCone.mjCONE_ELLIPTIC
    d = press(m, 5.5, T=0.8)
    sen = SimTactileSensor(m, SensorParams(**CLEAN))
    f = sen.cell_forces(d)
    total = sen.contact_normal_force(d)
    assert total > 2.0
    assert abs(f.sum() - total) <= 0.05 * total


def test_indentation_field_of_a_sphere(model):
    """A sphere pressed off-centre: the cells light around the point under it."""
    from backends import sim_sensor as kernels

    sen = SimTactileSensor(model, SensorParams(**CLEAN))
    # the cover's samples against a sphere of radius 8 mm, 0.6 mm deep at {s} (6.8, -3.4) mm
    centre_s = np.array([6.8e-3, -3.4e-3, 8e-3 - 0.6e-3])
    sdf = np.zeros(len(sen._pts_s))
    kernels.sdf_union(kernels.SDF_SPHERE, np.array([8e-3, 0, 0]), np.eye(3), -centre_s, sen._pts_s, sdf, True)
    depth = np.maximum(-sdf, 0.0)
    w = np.bincount(sen._pt_cell, weights=depth, minlength=85)[:84].reshape(6, 14)
    cop = np.array([(w.sum(axis=0) @ L.CELL_X_M), (w.sum(axis=1) @ L.CELL_Y_M)]) / w.sum()
    np.testing.assert_allclose(cop, [6.8e-3, -3.4e-3], atol=0.3e-3)
    assert (w > 0).sum() >= 4


@pytest.mark.parametrize("kind,size,point,expect", [
    ("SDF_SPHERE", (0.01, 0, 0), (0.0, 0.0, 0.004), -0.006),
    ("SDF_CAPSULE", (0.005, 0.1, 0), (0.0, 0.003, 0.05), -0.002),      # beside the axis
    ("SDF_CAPSULE", (0.005, 0.1, 0), (0.0, 0.0, 0.108), 0.003),        # past the cap
    ("SDF_CYLINDER", (0.01, 0.02, 0), (0.015, 0.0, 0.0), 0.005),
    ("SDF_CYLINDER", (0.01, 0.02, 0), (0.0, 0.0, 0.018), -0.002),
    ("SDF_BOX", (0.01, 0.02, 0.03), (0.0, 0.0, 0.0), -0.01),
    ("SDF_BOX", (0.01, 0.02, 0.03), (0.013, 0.024, 0.0), 0.005),
    ("SDF_ELLIPSOID", (0.03, 0.011, 0.011), (0.03, 0.0, 0.0), 0.0),    # on the surface
    ("SDF_PLANE", (1, 1, 0), (0.3, -0.2, -0.004), -0.004),
])
def test_signed_distance_kernels(kind, size, point, expect):
    from backends import sim_sensor as kernels

    sdf = np.zeros(1)
    kernels.sdf_union(getattr(kernels, kind), np.array(size, float), np.eye(3), np.zeros(3),
                      np.array([point], float), sdf, True)
    assert sdf[0] == pytest.approx(expect, abs=1e-9)


@pytest.mark.parametrize("cone", ["pyramidal", "elliptic"])
def test_cover_force_decoding_matches_mj_contactForce(cone):
    """The compiled decoding of efc_force equals mj_contactForce's normal forces along {s}z."""
    m = mujoco.MjModel.from_xml_path(S.scene_path("rod_on_table"))
    m.opt.cone = getattr(mujoco.mjtCone, f"mjCONE_{cone.upper()}")
    d = press(m, 6.0, yaw=0.3, T=0.8)
    sen = SimTactileSensor(m, SensorParams(**CLEAN))
    sen.cell_forces(d)
    cover = {m.geom(n).id for n in S.COVER_GEOMS}
    zs = d.site_xmat[m.site(L.SENSOR_FRAME).id, 2::3]
    f6, want = np.zeros(6), 0.0
    for k in range(d.ncon):
        c = d.contact[k]
        if c.geom[0] in cover or c.geom[1] in cover:
            mujoco.mj_contactForce(m, d, k, f6)
            along = f6[0] * (c.frame[:3] @ zs)
            want += along if c.geom[0] in cover else -along
    assert want > 3.0
    assert sen.last_force_n == pytest.approx(want, rel=1e-9)
