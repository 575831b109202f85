"""The lamina signed-distance kind of the simulated sensor (backends/sim_sensor.py) and the volute
lamina it serves (backends/sim_model.py, static/build_models.py; docs/method.md §6b, §11)."""
from __future__ import annotations

import math
import os

import mujoco
import numpy as np
import pytest

from backends import sim_model as SM
from backends import sim_sensor as S
from backends.sim_model import scene_path
from backends.sim_truth import active_touch_facts


def _rot(rng) -> np.ndarray:
    q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    return q


def _star(n=7, r0=0.02, r1=0.008) -> np.ndarray:
    a = np.linspace(0.0, 2 * np.pi, 2 * n, endpoint=False)
    r = np.where(np.arange(2 * n) % 2 == 0, r0, r1)
    return np.stack([r * np.cos(a), r * np.sin(a)], 1)


@pytest.mark.parametrize("poly", [SM.volute_outline(), SM.volute_outline()[::-1], _star()],
                         ids=["volute", "volute-clockwise", "star"])
def test_kernel_matches_reference(poly):
    rng = np.random.default_rng(1)
    pts = rng.uniform([-0.05, -0.07, -0.01], [0.08, 0.04, 0.01], (3000, 3))
    A, c = _rot(rng), rng.normal(size=3) * 0.002
    want = S.sdf_lamina_ref(poly, 0.0025, A, c, pts)
    sdf = np.zeros(len(pts))
    S.sdf_lamina(poly, 0.0025, A, c, pts, sdf, True)
    np.testing.assert_allclose(sdf, want, atol=1e-12)
    assert 0.002 < (want < 0).mean() < 0.5  # both signs occur
    # union semantics: min with what is there unless ``first``
    sdf2 = np.full(len(pts), -1.0)
    S.sdf_lamina(poly, 0.0025, A, c, pts, sdf2, False)
    np.testing.assert_array_equal(sdf2, -1.0)


def test_square_lamina_is_a_box_and_polygon_circle_a_cylinder():
    rng = np.random.default_rng(2)
    pts = rng.uniform(-0.03, 0.03, (2000, 3))
    I3, z3 = np.eye(3), np.zeros(3)
    square = np.array([[-0.01, -0.015], [0.01, -0.015], [0.01, 0.015], [-0.01, 0.015]])
    box = S.sdf_ref(S.SDF_BOX, [0.01, 0.015, 0.004], I3, z3, pts)
    np.testing.assert_allclose(S.sdf_lamina_ref(square, 0.004, I3, z3, pts), box, atol=1e-12)
    a = np.radians(np.arange(0.0, 360.0, 1.0))
    circle = 0.02 * np.stack([np.cos(a), np.sin(a)], 1)
    cyl = S.sdf_ref(S.SDF_CYLINDER, [0.02, 0.004], I3, z3, pts)
    sag = 0.02 * (1 - math.cos(math.radians(0.5)))
    np.testing.assert_allclose(S.sdf_lamina_ref(circle, 0.004, I3, z3, pts), cyl, atol=sag + 1e-12)


def test_known_distances_at_the_volutes_corners():
    """In the body frame: the concave corner (20, 0) mm and the convex corner (60, 0) mm of the step."""
    poly, I3, z3 = SM.volute_outline(), np.eye(3), np.zeros(3)
    pts = np.array([[0.025, 0.003, 0.0],    # outside, above the step: 3 mm from it
                    [0.018, 0.004, 0.0],    # inside the 20 mm turn, 2 mm from its arc (radius ~18.4)
                    [0.065, 0.0, 0.0],      # outside beyond the convex corner: 5 mm
                    [0.030, -0.004, 0.0],   # inside, under the step: 4 mm below it
                    [0.030, -0.010, 0.012]])  # above the top face by 2 mm
    d = S.sdf_lamina_ref(poly, 0.010, I3, z3, pts)  # a thick plate: the in-plane distances are the nearest
    np.testing.assert_allclose(d[[0, 2, 3, 4]], [0.003, 0.005, -0.004, 0.002], atol=1e-9)
    assert d[1] == pytest.approx(np.hypot(0.018, 0.004) - 0.020, abs=2e-5)


def test_volute_geometry():
    """Quarter turns of radius 20..50 mm, tangent-continuous, closed by a 40 mm straight step; the
    convex pieces of the scene tile the outline (their union's area is the polygon's)."""
    c = SM.volute_centres()
    for k in range(1, 4):  # junction k: both arcs meet at the same point
        np.testing.assert_allclose(SM.volute_arc(k - 1)[-1], SM.volute_arc(k)[0], atol=1e-12)
    arcs = [SM.volute_arc(k) for k in range(4)]
    for k, arc in enumerate(arcs):
        np.testing.assert_allclose(np.linalg.norm(arc - c[k], axis=1), SM.VOLUTE_RADII_M[k], atol=1e-12)
    o = SM.volute_outline()
    assert np.linalg.norm(o[-1] - o[0]) == pytest.approx(0.040, abs=1e-12)
    x, y = o[:, 0], o[:, 1]
    area = 0.5 * np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y)  # > 0: counter-clockwise
    pieces = sum(0.5 * r * r * (np.pi / 2) for r in SM.VOLUTE_RADII_M) + 0.010 * 0.010
    assert area == pytest.approx(pieces, rel=2e-4)  # chords: slightly under the arcs
    facts = active_touch_facts("volute_on_table")
    per = np.asarray(facts["perimeter_xy_m"])
    np.testing.assert_allclose(per[0], per[-1])
    np.testing.assert_allclose(per[:-1] - SM.VOLUTE_CENTER_XY, o, atol=1e-12)


@pytest.fixture(scope="module")
def volute_model():
    return mujoco.MjModel.from_xml_path(scene_path("volute_on_table"))


def test_mujoco_pieces_agree_with_the_sensor_field(volute_model):
    """A probe sphere's distance to the nearest convex piece (MuJoCo's collision) equals the
    lamina field's distance at its centre minus its radius, at points round the whole edge."""
    m = volute_model
    spec = mujoco.MjSpec.from_file(scene_path("volute_on_table"))
    body = spec.worldbody.add_body(name="probe", mocap=True, pos=[0, 0, 1])
    body.add_geom(name="probe", type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[0.001, 0, 0], contype=0, conaffinity=0)
    m = spec.compile()
    d = mujoco.MjData(m)
    pieces = [m.geom(f"volute_{k}").id for k in range(4)] + [m.geom("volute_core").id]
    probe = m.geom("probe").id
    laminae = S.lamina_outlines(m)
    b, poly, half_t = laminae[pieces[0]]
    rng = np.random.default_rng(3)
    per = np.asarray(active_touch_facts("volute_on_table")["perimeter_xy_m"])
    z_top = SM.TABLE_TOP_Z + SM.LAMINA_THICKNESS_M
    checked = 0
    for p in per[rng.choice(len(per), 60, replace=False)]:
        q = np.array([p[0], p[1], z_top]) + np.r_[rng.uniform(-0.004, 0.004, 2), rng.uniform(0.0015, 0.004)]
        d.mocap_pos[0] = q
        mujoco.mj_forward(m, d)
        dist = min(mujoco.mj_geomDistance(m, d, probe, g, 0.05, None) for g in pieces)
        field = S.sdf_lamina_ref(poly, half_t, np.eye(3), -d.xpos[b], q[None])[0]
        assert dist == pytest.approx(field - 0.001, abs=2e-4), q
        checked += 1
    assert checked == 60


def test_sensor_uses_one_lamina_field_and_refuses_a_missing_outline(volute_model):
    sen = S.SimTactileSensor(volute_model)
    kinds = {volute_model.geom(g).name: int(sen._sdf_kind[g]) for g in sen._laminae}
    assert kinds == {n: S.SDF_LAMINA for n in ("volute_0", "volute_1", "volute_2", "volute_3", "volute_core")}
    xml = open(scene_path("volute_on_table")).read()
    start = xml.index("  <custom>")
    broken = xml[:start] + xml[xml.index("</custom>") + len("</custom>"):]
    arm = os.path.abspath(os.path.join(os.path.dirname(scene_path("volute_on_table")), "..", "lwr4plus.xml"))
    spec = mujoco.MjSpec.from_string(broken.replace('file="../lwr4plus.xml"', f'file="{arm}"'))
    with pytest.raises(ValueError, match="lamina_outline_volute"):
        S.lamina_outlines(spec.compile())
