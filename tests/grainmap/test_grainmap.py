"""Grain maps (Appendix A3): readers of every documented form, the edge rule, the stand-ins' truth."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from grainmap_helpers import VGBM_1

from egbm.grainmap.analysis import analyse_grain_map, edge_rule_terms
from egbm.grainmap.io import GrainMap, read_grain_map

SG2 = Path(__file__).resolve().parents[3] / "shared" / "data" / "polylx-sg2-grains" / "sg2.shp"
if not SG2.is_file():
    SG2 = Path("/work/shared/data/polylx-sg2-grains/sg2.shp")
#: polylx's tutorial notebook (data SOURCE.md): sum of areas and mean EAD per phase, file units
PUBLISHED_AREA = {"kfeldspar": 2.443733, "plagioclase": 1.083516, "quartz": 1.166097}
PUBLISHED_MEAN_EAD = {"kfeldspar": 0.089710, "plagioclase": 0.060629, "quartz": 0.068071}


def test_raster_and_geojson_forms_give_the_same_crystals(small_map):
    raster = read_grain_map(small_map["png"], pixel_size_mm=0.05)
    vector = read_grain_map(small_map["geojson"])
    assert raster.mineral.size == vector.mineral.size == small_map["truth_data"]["n_crystals"]
    np.testing.assert_array_equal(raster.mineral, vector.mineral)
    # polygons along pixel edges: exact areas equal pixel counts
    np.testing.assert_allclose(vector.area_m2, raster.area_m2, rtol=1e-9)
    a, _ = analyse_grain_map(raster, bootstrap=0)
    b, _ = analyse_grain_map(vector, bootstrap=0)
    assert a["n_counted"] == b["n_counted"]
    for m in a["minerals"]:
        assert a["minerals"][m]["composition_pct"] == pytest.approx(b["minerals"][m]["composition_pct"], abs=1e-9)


def test_table_a2_check_and_truth(small_map):
    gm = read_grain_map(small_map["png"], pixel_size_mm=0.05)
    truth = small_map["truth_data"]
    summary, crystals = analyse_grain_map(gm, bootstrap=200, seed=3, reference_pct=VGBM_1, truth=truth)
    check = summary["table_a2_check"]
    assert check["passed"], check
    # one crystal per power cell: no pixel fragments of a cell counted as crystals
    assert truth["n_crystals"] == truth["n_cells_in_section"]
    # composition (A2) is the truth's, measured on the same pixels
    for m, pct in truth["composition_pct"].items():
        assert summary["composition_pct"][m] == pytest.approx(pct, abs=1e-6)
    # cut crystals are not counted; the counted ones carry positive weights
    assert 0 < summary["n_counted"] < summary["n_grains"]
    assert np.all(crystals["weight"][crystals["counted"]] > 0)
    assert not np.any(crystals["counted"][np.array(truth["crystals"]["cut_by_section_edge"])])
    # the reported fit recovers the section's own uncut crystals within its 95 % CI, or 0.1
    for m, entry in summary["minerals"].items():
        ref = truth["minerals"][m]["section_sample"]
        fit = entry["lognormal"]
        lo, hi = fit["mu_ci95"]
        assert lo - 0.1 <= ref["mu"] <= hi + 0.1, (m, fit, ref)
    assert set(summary["edge_rule_check"]["summary"]) == {"miles_lantuejoul", "excluded", "all"}


def test_miles_lantuejoul_positions_in_a_rectangle():
    labels = np.ones((30, 40), np.int32)
    labels[10:14, 5:12] = 2      # 4 x 7 crystal inside
    labels[0:3, 0:5] = 3         # touches the edge: not counted
    counted, positions = edge_rule_terms(labels, 3)
    assert counted.tolist() == [False, True, False]
    assert positions[1] == (30 - 4 - 1) * (40 - 7 - 1)


def test_edge_rule_on_an_irregular_window():
    labels = np.zeros((20, 20), np.int32)
    labels[2:18, 2:18] = 1
    labels[5:8, 5:8] = 2
    labels[2:4, 10:12] = 3       # next to the outside (label 0): cut
    counted, positions = edge_rule_terms(labels, 3)
    assert counted.tolist() == [False, True, False]
    assert positions[1] == (16 - 3 - 1) ** 2


@pytest.mark.skipif(not SG2.is_file(), reason="polylx sg2 data set not available")
def test_polylx_shapefile_per_phase_statistics():
    gm = read_grain_map(SG2, unit_mm=1.0)  # file units taken as mm
    summary, crystals = analyse_grain_map(gm, edge_rule="all", bootstrap=0)
    names = {"kfeldspar": 254, "plagioclase": 292, "quartz": 155}
    total = sum(PUBLISHED_AREA.values())
    for phase, n in names.items():
        sel = crystals["mineral"] == {"quartz": 1, "kfeldspar": 2, "plagioclase": 3}[phase]
        assert summary["minerals"][phase]["n_grains"] == n
        area = crystals["area_m2"][sel].sum() * 1e6
        assert area == pytest.approx(PUBLISHED_AREA[phase], rel=1e-6)
        assert summary["minerals"][phase]["composition_pct"] == pytest.approx(100 * PUBLISHED_AREA[phase] / total,
                                                                              rel=0.02)
        mean_ead = crystals["equivalent_diameter_m"][sel].mean() * 1e3
        assert mean_ead == pytest.approx(PUBLISHED_MEAN_EAD[phase], rel=0.02)


def test_bad_inputs_name_the_file_and_field(tmp_path, small_map):
    with pytest.raises(ValueError, match="pixel_size_mm"):
        read_grain_map(small_map["png"])
    bad_csv = tmp_path / "m.csv"
    bad_csv.write_text("id,mineral\n1,quartz\n")
    with pytest.raises(ValueError, match=r"m\.csv.*label and mineral"):
        read_grain_map(small_map["png"], pixel_size_mm=0.05, minerals_csv=bad_csv)
    bad_csv.write_text("label,mineral\n1,garnet\n")
    with pytest.raises(ValueError, match=r"m\.csv line 2 field mineral.*garnet"):
        read_grain_map(small_map["png"], pixel_size_mm=0.05, minerals_csv=bad_csv)
    bad_csv.write_text("label,mineral\n1,quartz\n")
    with pytest.raises(ValueError, match="no mineral row"):
        read_grain_map(small_map["png"], pixel_size_mm=0.05, minerals_csv=bad_csv)
    gj = tmp_path / "g.geojson"
    gj.write_text(json.dumps({"type": "FeatureCollection", "features": [
        {"type": "Feature", "properties": {"colour": "grey"},
         "geometry": {"type": "Polygon", "coordinates": [[[0, 0], [1, 0], [1, 1], [0, 0]]]}}]}))
    with pytest.raises(ValueError, match=r"g\.geojson: feature 0 has none of the fields"):
        read_grain_map(gj)
    with pytest.raises(ValueError, match="suffix"):
        read_grain_map(bad_csv)


def test_weighted_fit_of_a_known_sample():
    """Equal weights: the ML fit of ln D with the n / (n - 1) correction is the sample mean and SD."""
    rng = np.random.default_rng(0)
    d = np.exp(rng.normal(-7, 0.4, 400))
    labels = np.zeros((10, 10), np.int32)
    gm = GrainMap(labels, 1e-4, np.ones(400, np.int8), math.pi * d**2 / 4, "test")
    s, _ = analyse_grain_map(gm, edge_rule="all", bootstrap=100, seed=1)
    fit = s["minerals"]["quartz"]["lognormal"]
    assert fit["mu"] == pytest.approx(np.log(d).mean())
    assert fit["sigma"] == pytest.approx(np.log(d).std(ddof=1))
    assert fit["mu_ci95"][0] < fit["mu"] < fit["mu_ci95"][1]
