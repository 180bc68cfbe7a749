"""Unit tests of the imaging steps on small hand-made images."""

from __future__ import annotations

import numpy as np
import pytest
import shapely
from scipy import ndimage
from skimage.color import rgb2lab

from egbm.imaging import (
    Thresholds,
    boundary_segments,
    check_coverage,
    classify,
    label_grains,
    median_classify,
    pixel_polygons,
    process_photo,
    remove_specks,
    simplify_coverage,
    srgb_to_lab,
)
from egbm.imaging.grains import composition, grain_table, size_statistics
from egbm.minerals import BIOTITE, KFELDSPAR, PLAGIOCLASE, QUARTZ

T = Thresholds(28, 55, 10.5)


def test_lab_matches_skimage_reference():
    rgb = np.random.default_rng(1).integers(0, 256, (64, 64, 3)).astype(np.uint8)
    lab = srgb_to_lab(rgb)
    assert lab.dtype == np.float32
    np.testing.assert_allclose(lab, rgb2lab(rgb), atol=0.05)
    white = srgb_to_lab(np.full((1, 1, 3), 255, np.uint8))
    assert white[0, 0, 0] == pytest.approx(100.0, abs=0.01)


def test_classify_follows_table1_rules():
    L = np.array([[10.0, 27.9, 28.0, 54.9, 55.0, 70.0]])
    b = np.array([[30.0, 30.0, 30.0, 30.0, 10.4, 10.5]])
    assert classify(L, b, T).tolist() == [[BIOTITE, BIOTITE, QUARTZ, QUARTZ, PLAGIOCLASE, KFELDSPAR]]


@pytest.mark.parametrize("radius", [1, 2, 5])
def test_median_classify_equals_scipy_median_then_threshold(radius):
    rng = np.random.default_rng(radius)
    L = ndimage.gaussian_filter(rng.uniform(0, 100, (50, 37)), 2) * 3 - 100 + rng.normal(0, 8, (50, 37))
    b = rng.normal(10, 6, (50, 37))
    k = 2 * radius + 1
    expected = classify(ndimage.median_filter(L, size=k, mode="reflect"),
                        ndimage.median_filter(b, size=k, mode="reflect"), T)
    np.testing.assert_array_equal(median_classify(L, b, T, radius), expected)


def test_thresholds_out_of_order_and_parse_errors():
    with pytest.raises(ValueError, match="L_biotite_quartz < L_quartz_feldspar"):
        Thresholds(55, 28, 10.5)
    with pytest.raises(ValueError, match="three numbers"):
        Thresholds.parse("28,55")
    with pytest.raises(ValueError, match="b_kfeldspar"):
        Thresholds(28, 55, float("nan"))
    assert Thresholds.parse("28, 55, 10.5") == T


def test_remove_specks_gives_speck_to_dominant_neighbour():
    labels = np.full((20, 20), QUARTZ, np.uint8)
    labels[:, 10:] = KFELDSPAR
    labels[5:7, 8:10] = BIOTITE          # 4 px speck: 2 edges to K-feldspar, 4 to quartz
    labels[15, 15] = PLAGIOCLASE         # 1 px speck inside K-feldspar
    out = remove_specks(labels, 5)
    assert out[5, 8] == QUARTZ and out[6, 9] == QUARTZ
    assert out[15, 15] == KFELDSPAR
    assert np.sum(out != labels) == 5
    # a region at the threshold size stays
    assert np.array_equal(remove_specks(labels, 4)[5:7, 8:10], labels[5:7, 8:10])


def test_grain_statistics_equations_a1_a2():
    labels = np.full((10, 10), QUARTZ, np.uint8)
    labels[:, 6:] = PLAGIOCLASE
    labels[0:2, 0:2] = BIOTITE
    grains, gm = label_grains(labels)
    table = grain_table(grains, gm, 1e-3)
    assert sorted(table["area_px"].tolist()) == [4, 40, 56]
    big = table["area_px"] == 56
    assert table["equivalent_diameter_m"][big][0] == pytest.approx(np.sqrt(4 * 56e-6 / np.pi))
    comp = composition(labels)
    assert comp == pytest.approx({"quartz": 0.56, "kfeldspar": 0.0, "plagioclase": 0.40, "biotite": 0.04})


def test_lognormal_fit_recovers_parameters():
    rng = np.random.default_rng(3)
    d = np.exp(rng.normal(np.log(2e-3), 0.4, 2000))
    table = {"mineral": np.full(d.size, QUARTZ, np.uint8), "equivalent_diameter_m": d}
    fit = size_statistics(table)["quartz"]["fits"]["lognormal"]
    assert fit["mu_ln_m"] == pytest.approx(np.log(2e-3), abs=0.03)
    assert fit["sigma_ln"] == pytest.approx(0.4, abs=0.02)


def _random_grains(shape=(90, 110), seed=0):
    rng = np.random.default_rng(seed)
    f = ndimage.gaussian_filter(rng.standard_normal(shape), 4)
    labels = (np.digitize(f, np.quantile(f, [0.3, 0.5, 0.8])) + 1).astype(np.uint8)
    labels[rng.random(shape) < 0.01] = BIOTITE  # isolated pixels: islands, corner contacts
    return label_grains(labels)


@pytest.mark.parametrize("tolerance", [0.0, 1.5, 4.0])
def test_fabric_is_an_exact_coverage_of_the_image(tolerance):
    grains, gm = _random_grains()
    h, w = grains.shape
    polys = simplify_coverage(pixel_polygons(grains), tolerance)
    assert len(polys) == grains.max()
    check_coverage(polys, grains.shape)
    union = shapely.union_all(polys)
    assert union.symmetric_difference(shapely.box(0, 0, w, h)).area == pytest.approx(0, abs=1e-9)
    assert shapely.coverage_is_valid(polys)
    tree = shapely.STRtree(polys)
    i, j = tree.query(polys, predicate="intersects")
    sel = i < j
    overlaps = shapely.area(shapely.intersection(polys[i[sel]], polys[j[sel]]))
    assert np.max(overlaps) == pytest.approx(0, abs=1e-9)


def test_exact_polygons_match_pixel_areas_and_holes():
    grains, gm = _random_grains(seed=4)
    polys = pixel_polygons(grains)
    np.testing.assert_allclose(shapely.area(polys), np.bincount(grains.ravel())[1:])
    # every grain's representative point lies on a pixel of that grain
    pts = shapely.get_coordinates(shapely.point_on_surface(polys))
    rows, cols = np.floor(pts[:, 1]).astype(int), np.floor(pts[:, 0]).astype(int)
    inside = (rows < grains.shape[0]) & (cols < grains.shape[1])
    assert np.all(grains[rows[inside], cols[inside]] == np.arange(1, len(polys) + 1)[inside])


def test_boundary_segments_cover_every_shared_edge():
    grains, gm = _random_grains(seed=5)
    polys = simplify_coverage(pixel_polygons(grains), 1.5)
    seg = boundary_segments(polys, np.arange(1, len(polys) + 1), gm)
    h, w = grains.shape
    interior = sum(p.length for p in polys) - 2 * (h + w)
    assert np.sum(seg["length_px"]) == pytest.approx(interior / 2, rel=1e-9)
    assert np.all(seg["grain_left"] < seg["grain_right"])
    assert np.all((seg["angle_deg"] >= 0) & (seg["angle_deg"] < 180))
    np.testing.assert_array_equal(seg["mineral_left"], gm[seg["grain_left"]])
    # horizontal pixel edge -> 0 deg, vertical -> 90 deg at zero tolerance
    exact = boundary_segments(pixel_polygons(grains), np.arange(1, grains.max() + 1), gm)
    assert set(np.round(exact["angle_deg"], 9)) <= {0.0, 90.0}


def test_process_photo_on_noisy_voronoi(small_photo):
    rgb, truth, truth_grains = small_photo
    r = process_photo(rgb, pixel_size_m=5e-5, thresholds=T, median_radius_px=2, min_speck_px=30)
    assert np.mean(r.labels == truth) > 0.99
    assert np.mean(r.segmented == truth) < np.mean(r.labels == truth)  # the enhancement helped
    areas = np.bincount(truth_grains.ravel())[1:]
    assert abs(r.grains.max() - np.sum(areas >= 30)) <= 0.1 * np.sum(areas >= 30)
    auto = r.summary["thresholds"]["auto"]
    assert 20 < auto["L_biotite_quartz"] < 36 and 48 < auto["L_quartz_feldspar"] < 62
    assert 6 < auto["b_kfeldspar"] < 15
    ra = process_photo(rgb, pixel_size_m=5e-5, auto=True, median_radius_px=2, min_speck_px=30)
    assert np.mean(ra.labels == truth) > 0.99
    assert ra.summary["thresholds"]["used"] == auto
