"""Features on synthetic images with known answers (docs/method.md §3)."""
import math

import numpy as np
import pytest

from console.model.features import FeatureExtractor, extract
from console.model.layout import WTS0614, SensorLayout

PITCH = 3.4


def cell_xy(i, j):
    return (j - 6.5) * PITCH, (i - 2.5) * PITCH


def line_image(angle, offset=(0.0, 0.0), width=1.2, peak=1.0, length=60.0):
    """Pressure of a straight edge through `offset` at `angle` to {s}x (Gaussian profile across)."""
    x, y = WTS0614.x_mm - offset[0], WTS0614.y_mm - offset[1]
    across = -x * math.sin(angle) + y * math.cos(angle)
    along = x * math.cos(angle) + y * math.sin(angle)
    img = peak * np.exp(-0.5 * (across / width) ** 2)
    img[np.abs(along) > length / 2] = 0.0
    img[img < 1e-3] = 0.0
    return img


def test_cell_geometry_convention():
    # cell (i, j) centre at x = (j - 6.5) * 3.4 mm, y = (i - 2.5) * 3.4 mm
    assert WTS0614.shape == (6, 14)
    for i, j in [(0, 0), (5, 13), (2, 7), (4, 1)]:
        assert WTS0614.x_mm[i, j] == pytest.approx(cell_xy(i, j)[0])
        assert WTS0614.y_mm[i, j] == pytest.approx(cell_xy(i, j)[1])


@pytest.mark.parametrize("i,j", [(0, 0), (2, 6), (5, 13), (3, 9)])
def test_single_cell_point_contact(i, j):
    p = np.zeros((6, 14))
    p[i, j] = 1.5
    f = extract(p)
    assert f.formation == "point"
    assert f.force == pytest.approx(1.5)
    np.testing.assert_allclose(f.cop, cell_xy(i, j), atol=1e-9)
    np.testing.assert_allclose(f.coc, cell_xy(i, j), atol=1e-9)
    np.testing.assert_allclose(f.zmp, 0.0, atol=1e-9)


def test_cop_is_pressure_weighted_and_coc_is_not():
    p = np.zeros((6, 14))
    p[2, 3], p[2, 5] = 3.0, 1.0
    f = extract(p)
    x3, y = cell_xy(2, 3)
    x5, _ = cell_xy(2, 5)
    assert f.cop[0] == pytest.approx((3 * x3 + 1 * x5) / 4)
    assert f.coc[0] == pytest.approx((x3 + x5) / 2)
    assert f.cop[1] == pytest.approx(y)
    np.testing.assert_allclose(f.zmp, f.coc - f.cop)
    assert f.zmp[0] > 0  # CoC lies on the light side of the CoP


@pytest.mark.parametrize("angle", [0.0, 0.2, -0.35, 0.6, 1.0, -1.2, math.pi / 2])
def test_edge_angle_of_lines(angle):
    f = extract(line_image(angle))
    assert f.formation == "edge"
    want = angle if angle <= math.pi / 2 else angle - math.pi
    # the angle is defined modulo pi: compare on the circle of doubled angles
    assert math.cos(2 * (f.alpha - want)) == pytest.approx(1.0, abs=2e-3)
    assert -math.pi / 2 < f.alpha <= math.pi / 2


def test_vertical_edge_is_plus_half_pi():
    p = np.zeros((6, 14))
    p[:, 7] = 1.0
    f = extract(p)
    assert f.formation == "edge"
    assert f.alpha == pytest.approx(math.pi / 2)


def test_offset_edge_cop_and_angle():
    f = extract(line_image(0.0, offset=(0.0, 3.4)))
    assert f.cop[1] == pytest.approx(3.4, abs=0.05)
    assert f.cop[0] == pytest.approx(0.0, abs=1e-6)
    assert abs(f.alpha) < 1e-6


def test_offset_point_contact():
    x = WTS0614.x_mm - 10.0
    y = WTS0614.y_mm + 2.0
    p = 2.0 * np.exp(-0.5 * (x**2 + y**2) / 2.0**2)
    f = extract(p)
    assert f.formation == "point"
    np.testing.assert_allclose(f.cop, [10.0, -2.0], atol=0.15)


def test_zmp_of_a_tilted_edge():
    # an edge along {s}x pressed harder at +x: CoP moves to +x, CoC stays: ZMP_x < 0
    p = np.zeros((6, 14))
    p[2, :] = np.linspace(0.2, 1.8, 14)
    f = extract(p)
    assert f.formation == "edge"
    assert f.cop[0] > 1.0
    assert f.coc[0] == pytest.approx(0.0, abs=1e-9)
    assert f.zmp[0] == pytest.approx(-f.cop[0])


def test_no_contact_and_noise_floor():
    f = extract(np.zeros((6, 14)))
    assert f.formation == "none" and not f.in_contact
    assert f.force == 0.0
    rng = np.random.default_rng(0)
    f = extract(np.abs(rng.normal(0, 0.001, (6, 14))))
    assert f.formation == "none"


@pytest.mark.parametrize(
    "bad,word",
    [
        (np.full((6, 14), np.nan), "NaN"),
        (np.where(np.eye(6, 14) > 0, np.inf, 0.0), "inf"),
        (-np.ones((6, 14)), "negative"),
        (np.ones((14, 6)), "shape"),
        (np.array([["a"] * 14] * 6), "dtype"),
    ],
)
def test_bad_frames_raise_with_reason(bad, word):
    with pytest.raises(ValueError, match=word):
        extract(bad)


def test_single_nan_cell_is_named():
    p = np.ones((6, 14))
    p[3, 4] = np.nan
    with pytest.raises(ValueError, match=r"NaN \(1 cells\)"):
        extract(p)


def test_integer_frames_and_other_layouts():
    p = np.zeros((6, 14), dtype=np.uint16)
    p[1, 1] = 3
    assert extract(p).force == 3.0
    small = SensorLayout("4x4", 4, 4, 4.25)
    img = np.zeros((4, 4))
    img[0, 3] = 1.0
    f = extract(img, small)
    np.testing.assert_allclose(f.cop, [1.5 * 4.25, -1.5 * 4.25])
    with pytest.raises(ValueError, match="shape"):
        FeatureExtractor(small).extract(np.zeros((6, 14)))
