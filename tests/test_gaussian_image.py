"""Sensor layouts as data files and the Gaussian tactile images (docs/method.md §1, §7)."""
from __future__ import annotations

import json

import numpy as np
import pytest

from console.model.gaussian_image import GaussianImageParams, GaussianImager, knn_weights
from console.model.layout import LAYOUT_DIR, WTS0614, LayoutError, SensorLayout, layout_names, load_layout

GRIDS = ("wts0614", "tekscan-4x4")


def contact(lay: SensorLayout, centre, sigma_mm: float = 2.0, line=None, frac: float = 0.5) -> np.ndarray:
    """Readings of a known contact: a point load (or a segment of ``line`` = (angle, length))
    at ``centre`` spread by the cover as a Gaussian of ``sigma_mm``, integrated over each cell
    (grid layouts: 5 x 5 samples per cell) and scaled to ``frac`` of the range at the peak."""
    P = lay.positions_mm
    h = lay.pitch_mm if lay.is_grid else 0.0
    off = (np.arange(5) - 2) / 5.0 * h
    ox, oy = np.meshgrid(off, off)
    pts = P[:, None, :] + np.stack([ox.ravel(), oy.ravel()], axis=1)[None]  # (n, 25, 2)
    d = pts - np.asarray(centre, float)
    if line is not None:
        ang, length = line
        u = np.array([np.cos(ang), np.sin(ang)])
        t = np.clip(d @ u, -length / 2, length / 2)
        d = d - t[..., None] * u
    r = np.exp(-(d**2).sum(-1) / (2 * sigma_mm**2)).mean(axis=1)
    lo, hi = lay.value_range
    r = r / r.max() * frac * (hi - lo)
    return ((hi - r) if lay.inverted else (lo + r)).reshape(lay.shape)


# -- layouts -------------------------------------------------------------------------------------
def test_shipped_layouts_load():
    assert {"wts0614", "tekscan-4x4", "biotac"} <= set(layout_names())
    w = load_layout("wts0614")
    assert w is WTS0614 and w.shape == (6, 14) and w.value_range == (0.0, 2.9) and not w.inverted
    assert w.x_mm[0, 0] == pytest.approx(-22.1) and w.y_mm[0, 0] == pytest.approx(-8.5)
    t = load_layout("tekscan-4x4")
    assert t.shape == (4, 4) and t.value_range == (0.0, 7.0) and t.unit == "N"
    span = t.positions_mm.max(axis=0) - t.positions_mm.min(axis=0) + t.pitch_mm
    assert span == pytest.approx([17.0, 17.0])
    b = load_layout("biotac")
    assert b.n_taxels == 19 and b.shape == (1, 19) and b.inverted and b.value_range == (0.0, 3300.0)
    assert len({tuple(p) for p in b.positions_mm.round(3)}) == 19  # 19 distinct electrodes


def test_grey_levels_and_inversion():
    b = load_layout("biotac")
    np.testing.assert_allclose(b.grey(np.full(19, 3300.0)), 0.0)  # no force
    np.testing.assert_allclose(b.grey(np.zeros(19)), 255.0)  # strongest press
    np.testing.assert_allclose(b.grey(np.full(19, 1650.0)), 127.5)
    t = load_layout("tekscan-4x4")
    np.testing.assert_allclose(t.grey(np.array([0.0, 3.5, 7.0, 9.0] * 4)), [0, 127.5, 255, 255] * 4)
    np.testing.assert_allclose(t.readings_of(t.grey(np.full(16, 2.0))), 2.0)


def _write(tmp_path, d) -> str:
    p = tmp_path / "bad.json"
    p.write_text(json.dumps(d))
    return str(p)


GOOD = {"name": "x", "rows": 2, "cols": 3, "pitch_mm": 2.0, "value_range": [0, 5]}


@pytest.mark.parametrize("change, field", [
    ({"rows": 0}, "rows"), ({"cols": 2.5}, "cols"), ({"pitch_mm": -1}, "pitch_mm"),
    ({"pitch_mm": "3"}, "pitch_mm"), ({"value_range": [5, 1]}, "value_range"),
    ({"value_range": [0]}, "value_range"), ({"inverted": "yes"}, "inverted"), ({"name": ""}, "name"),
    ({"pich_mm": 3}, "pich_mm"), ({"taxels_mm": [[0, 0], [1]]}, "taxels_mm"),
    ({"taxels_mm": [[0, 0], [0, 0]]}, "taxels_mm"), ({"cell_saturation_n": 0}, "cell_saturation_n"),
    ({"unit": 3}, "unit"),
])
def test_bad_layout_file_names_the_field(tmp_path, change, field):
    d = dict(GOOD, **change)
    if "taxels_mm" in change:
        d.pop("rows"), d.pop("cols")
    with pytest.raises(LayoutError, match=f"field '{field}'"):
        SensorLayout.from_json(_write(tmp_path, d))


@pytest.mark.parametrize("missing", ["name", "rows", "pitch_mm", "value_range"])
def test_missing_field_is_named(tmp_path, missing):
    d = {k: v for k, v in GOOD.items() if k != missing}
    with pytest.raises(LayoutError, match=f"field '{missing}': missing"):
        SensorLayout.from_json(_write(tmp_path, d))


def test_not_json_and_taxels_with_grid_shape_refused(tmp_path):
    p = tmp_path / "x.json"
    p.write_text("{not json")
    with pytest.raises(LayoutError, match="not JSON"):
        SensorLayout.from_json(p)
    with pytest.raises(LayoutError, match="field 'rows'"):
        SensorLayout.from_json(_write(tmp_path, {"name": "t", "rows": 1, "taxels_mm": [[0, 0], [1, 1]],
                                                 "value_range": [0, 1]}))
    with pytest.raises(ValueError, match="unknown sensor layout 'nope'.*wts0614"):
        load_layout("nope")


def test_every_shipped_file_passes_the_checks():
    for p in LAYOUT_DIR.glob("*.json"):
        assert SensorLayout.from_json(p).name == p.stem


# -- images ---------------------------------------------------------------------------------------
def test_knn_weights_share_ties():
    W = knn_weights(np.where(np.eye(3), np.inf, [[0, 1, 1], [1, 0, 2], [1, 2, 0]]).astype(float), 1)
    np.testing.assert_allclose(W[0], [0, 0.5, 0.5])  # two at the same distance share k = 1
    lay = load_layout("wts0614")
    im = GaussianImager(lay)
    np.testing.assert_allclose(im.neighbour_weights.sum(axis=1), 1.0)
    # an interior cell: 4 edge neighbours (1/5 each) and the 4 diagonals sharing the fifth
    i = 2 * 14 + 6
    w = im.neighbour_weights[i].reshape(6, 14)
    assert w[2, 7] == pytest.approx(0.2) and w[3, 7] == pytest.approx(0.05)


@pytest.mark.parametrize("name", ["wts0614", "tekscan-4x4", "biotac"])
def test_vectorised_image_matches_the_formula(name):
    lay = load_layout(name)
    rng = np.random.default_rng(1)
    for pixel in (2.5, 1.0):
        im = GaussianImager(lay, GaussianImageParams(pixel_mm=pixel))
        for _ in range(3):
            lo, hi = lay.value_range
            r = rng.uniform(lo, hi, lay.shape) * (rng.random(lay.shape) < 0.4)
            if lay.inverted:
                r = hi - r
            np.testing.assert_allclose(im.image(r), im.image_ref(r), atol=1e-9)
            assert 0.0 <= im.img.min() and im.img.max() <= 255.0


def test_no_force_is_a_blank_image():
    for name in ("wts0614", "tekscan-4x4", "biotac"):
        lay = load_layout(name)
        im = GaussianImager(lay)
        lo, hi = lay.value_range
        f = im.features(np.full(lay.shape, hi if lay.inverted else lo))
        assert im.img.max() == 0.0 and list(f) == [0.0, 0.0, 0.0]


def test_deviation_grows_with_the_neighbours_load():
    lay = load_layout("wts0614")
    im = GaussianImager(lay)
    light, hard = contact(lay, (0, 0), frac=0.1), contact(lay, (0, 0), frac=0.9)
    im.image(light)
    s_light = im.sigma.copy()
    im.image(hard)
    assert (im.sigma >= s_light).all() and im.sigma.max() > s_light.max() + 1.0
    np.testing.assert_allclose(s_light.min(), 0.5 * 3.4, rtol=0.05)  # the floor: half the pitch


@pytest.mark.parametrize("name", GRIDS)
@pytest.mark.parametrize("pixel", [2.5, 1.0, 0.5])
def test_point_contact_barycentre_within_half_a_pixel(name, pixel):
    lay = load_layout(name)
    im = GaussianImager(lay, GaussianImageParams(pixel_mm=pixel))
    half = lay.positions_mm.max(axis=0) - lay.pitch_mm  # stay a pitch inside the taxels
    rng = np.random.default_rng(3)
    for c in [(0.0, 0.0), *rng.uniform(-half, half, (8, 2))]:
        sx, sy, sm = im.features(contact(lay, c))
        assert sm > 0
        assert np.hypot(sx - c[0], sy - c[1]) <= pixel / 2, (c, sx, sy)


@pytest.mark.parametrize("name", GRIDS)
@pytest.mark.parametrize("angle", [0.0, 0.4, np.pi / 2])
def test_line_contact_barycentre_within_half_a_pixel(name, angle):
    lay = load_layout(name)
    im = GaussianImager(lay)
    length = 6.0 if name == "tekscan-4x4" else 10.0
    for c in [(0.0, 0.0), (1.7, -0.9), (-2.3, 1.2)]:
        sx, sy, _ = im.features(contact(lay, c, sigma_mm=1.5, line=(angle, length)))
        assert np.hypot(sx - c[0], sy - c[1]) <= im.params.pixel_mm / 2, (c, sx, sy)


def test_same_contact_on_wts_and_tekscan_within_1_mm():
    wts, tek = GaussianImager("wts0614"), GaussianImager("tekscan-4x4")
    for c, line in [((0, 0), None), ((2.0, -1.5), None), ((-3.0, 2.5), None), ((1.0, 1.0), (0.3, 6.0)),
                    ((-2.0, 0.5), (np.pi / 2, 5.0))]:
        a = wts.features(contact(wts.layout, c, line=line))
        b = tek.features(contact(tek.layout, c, line=line))
        assert np.hypot(a[0] - b[0], a[1] - b[1]) <= 1.0, (c, a, b)


def test_magnitude_is_pixel_size_independent_and_grows_with_load():
    lay = load_layout("wts0614")
    r = contact(lay, (1.0, 0.5))
    m = [GaussianImager(lay, GaussianImageParams(pixel_mm=a)).features(r)[2] for a in (2.5, 1.0, 0.5)]
    np.testing.assert_allclose(m, m[0], rtol=0.03)
    im = GaussianImager(lay)
    assert im.features(contact(lay, (1, 0.5), frac=0.3))[2] < im.features(contact(lay, (1, 0.5), frac=0.6))[2]


def test_bad_image_params_refused():
    for kw, word in [({"pixel_mm": 0}, "pixel_mm"), ({"k": 0}, "k"), ({"k": 2.5}, "k"),
                     ({"mu_mm_per_grey": -1}, "mu")]:
        with pytest.raises(ValueError, match=word):
            GaussianImager("wts0614", GaussianImageParams(**kw))
    with pytest.raises(ValueError, match="readings, expected 84"):
        GaussianImager("wts0614").image(np.zeros(16))


def test_no_allocation_per_frame():
    import tracemalloc

    im = GaussianImager("wts0614", GaussianImageParams(pixel_mm=0.5))
    r = contact(im.layout, (0.5, 0.5))
    out = np.zeros(3)
    im.features(r, out)
    tracemalloc.start()
    for _ in range(50):
        im.features(r, out)
    size, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    assert peak < 20_000  # no image-sized buffer (48 x 102 doubles = 39 kB) per frame
