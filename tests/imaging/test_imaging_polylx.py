"""polylx sg2: a real grain map, rasterised, must come back with its published per-phase numbers."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from egbm.imaging import Thresholds, check_coverage, process_photo
from egbm.imaging.shapefile import read_polygon_shapefile

SG2 = Path(__file__).resolve().parents[3] / "shared" / "data" / "polylx-sg2-grains" / "sg2.shp"
if not SG2.is_file():
    SG2 = Path("/work/shared/data/polylx-sg2-grains/sg2.shp")
pytestmark = pytest.mark.skipif(not SG2.is_file(), reason="polylx sg2 data set not available")

#: published in polylx's tutorial notebook (SOURCE.md): sum of areas and mean EAD per phase
PUBLISHED_AREA = {"kfeldspar": 2.443733, "plagioclase": 1.083516, "quartz": 1.166097}
PUBLISHED_MEAN_EAD = {"kfeldspar": 0.089710, "plagioclase": 0.060629, "quartz": 0.068071}
PIXEL = 0.002  # file units (plausibly mm) per pixel: the 1 % smallest grains are >= 4 px across


def test_reader_reproduces_published_polygon_numbers():
    polys, records = read_polygon_shapefile(SG2)
    assert len(polys) == 701
    names = np.array([r["name"] for r in records])
    assert {n: int(np.sum(names == n)) for n in ("ksp", "pl", "qtz")} == {"ksp": 254, "pl": 292, "qtz": 155}
    area = {n: sum(p.area for p, m in zip(polys, names, strict=True) if m == n) for n in ("ksp", "pl", "qtz")}
    assert area["ksp"] == pytest.approx(2.443733, abs=1e-6)
    assert area["pl"] == pytest.approx(1.083516, abs=1e-6)
    assert area["qtz"] == pytest.approx(1.166097, abs=1e-6)


@pytest.fixture(scope="module")
def result():
    from polylx_raster import rasterise_sg2

    rgb, _, _, _ = rasterise_sg2(SG2, PIXEL)
    # a clean raster: no median filter; touching grains of one phase are told apart by colour;
    # fragments below 5 px from rasterising thin necks merge into their neighbours
    return process_photo(rgb, pixel_size_m=PIXEL * 1e-3, thresholds=Thresholds(28, 55, 10.5),
                         median_radius_px=0, min_speck_px=5, simplify_px=1.0, split_delta_e=1.0)


def test_area_fractions_within_two_percent(result):
    comp = result.summary["composition"]
    phases = ("kfeldspar", "plagioclase", "quartz")  # background (biotite colour) left out
    total = sum(comp[p] for p in phases)
    published_total = sum(PUBLISHED_AREA.values())
    for p in phases:
        expected = PUBLISHED_AREA[p] / published_total
        print(p, comp[p] / total, expected)
        assert comp[p] / total == pytest.approx(expected, rel=0.02)


def test_mean_equivalent_diameters_within_two_percent(result):
    stats = result.summary["size_statistics"]
    for p, expected in PUBLISHED_MEAN_EAD.items():
        mean_file_units = stats[p]["mean_m"] * 1e3  # pixel size was given as PIXEL mm
        print(p, stats[p]["n_grains"], mean_file_units, expected)
        assert mean_file_units == pytest.approx(expected, rel=0.02)
    check_coverage(result.polygons, result.labels.shape)
