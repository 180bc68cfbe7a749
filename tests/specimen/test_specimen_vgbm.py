"""Voronoi GBMs: Table A2 compositions, smooth joints and their power-diagram normals."""

import numpy as np
import pytest
from specimen_helpers import stats_dict

from egbm.specimen import build_vgbm_arrays, table_a1

TABLE_A2 = {
    "VGBM-1": {"quartz": 64.75, "kfeldspar": 18.17, "plagioclase": 11.54, "biotite": 5.54},
    "VGBM-2": {"quartz": 37.38, "kfeldspar": 26.03, "plagioclase": 20.65, "biotite": 15.94},
    "VGBM-3": {"quartz": 59.02, "kfeldspar": 27.91, "plagioclase": 6.12, "biotite": 6.95},
}
SIZES = {"quartz": {"mu": float(np.log(3.0e-3)), "sigma": 0.35}, "kfeldspar": {"mu": float(np.log(3.5e-3)), "sigma": 0.3},
         "plagioclase": {"mu": float(np.log(2.5e-3)), "sigma": 0.3}, "biotite": {"mu": float(np.log(1.8e-3)), "sigma": 0.3}}


@pytest.mark.parametrize("name", sorted(TABLE_A2))
def test_composition_within_half_a_point(packing, name):
    arrays, meta = build_vgbm_arrays(packing=packing, composition=TABLE_A2[name], grain_size_stats=SIZES,
                                     params=table_a1(), dfn_stats=stats_dict(), dfn={"enabled": True}, seed=5,
                                     specimen=name)
    area = np.pi * packing.radius**2
    m = arrays["particle_mineral"]
    for code, mineral in enumerate(("quartz", "kfeldspar", "plagioclase", "biotite"), start=1):
        achieved = 100 * area[m == code].sum() / area.sum()
        assert abs(achieved - TABLE_A2[name][mineral]) <= 0.5, (mineral, achieved)
        assert meta["voronoi"]["achieved_pct"][mineral] == pytest.approx(achieved)
    # the same bonding rule as the EGBM: smooth joints exactly between different grains
    ci, cj, g = arrays["contact_i"], arrays["contact_j"], arrays["particle_grain"]
    np.testing.assert_array_equal(arrays["contact_model"] == 2, g[ci] != g[cj])
    assert meta["dfn"]["n_weakened"] > 0
    assert np.all(m[ci[arrays["dfn_weakened"]]] == 1)


def test_grain_sizes_follow_the_input(packing):
    _, meta = build_vgbm_arrays(packing=packing, composition=TABLE_A2["VGBM-1"], grain_size_stats=SIZES,
                                params=table_a1(), dfn_stats=None, dfn={"enabled": False}, seed=6)
    check = meta["voronoi"]["cell_size_check"]
    q = check["minerals"]["quartz"]
    assert q["n_counted"] > 20
    assert abs(q["mu_difference"]) <= 0.05 and abs(q["sigma_difference"]) <= 0.05, q


# The thin-section laws of the stand-in grain maps (docs/grain-maps.md): finer cells than SIZES.
THIN_SECTION_LAWS_MM = {"quartz": (1.2, 0.45), "kfeldspar": (1.8, 0.50), "plagioclase": (1.4, 0.45),
                        "biotite": (0.8, 0.40)}


@pytest.mark.parametrize("name", sorted(TABLE_A2))
def test_cells_match_the_thin_section_law(packing, name):
    """Every VGBM's cells inside the specimen, measured with the thin sections' edge rule, have each
    mineral's ln-mean and ln-sigma within 0.05 of the input law.

    The criterion is about the power cells (measured on the tessellation's pixel raster, not on
    particles), so the session packing (R_min 0.4 mm, coarser than the paper's) serves; the
    specimen outline is the paper's (R 25 mm, notch 12.5 mm).
    """
    from egbm.specimen.vgbm import voronoi_grains

    laws = {m: {"mu": float(np.log(d * 1e-3)), "sigma": s} for m, (d, s) in THIN_SECTION_LAWS_MM.items()}
    tess = voronoi_grains(pos=packing.pos, radius=packing.radius, geometry=packing.geometry,
                          composition=TABLE_A2[name], grain_size_stats=laws, seed=31 + int(name[-1]))
    check = tess["report"]["cell_size_check"]
    for mineral, row in check["minerals"].items():
        print(name, mineral, row["n_counted"], round(row["mu_difference"], 4), round(row["sigma_difference"], 4))
    assert set(check["minerals"]) == set(laws)
    for mineral, row in check["minerals"].items():
        assert row["n_counted"] >= 10, (mineral, row)
        assert abs(row["mu_difference"]) <= 0.05, (mineral, row)
        assert abs(row["sigma_difference"]) <= 0.05, (mineral, row)
    assert check["passed"]
    comp = tess["report"]["achieved_pct"]
    for mineral, pct in TABLE_A2[name].items():
        assert abs(comp[mineral] - pct) <= 0.5


def test_joint_normals_are_the_power_diagram_normals(packing):
    from egbm.specimen.vgbm import voronoi_grains

    tess = voronoi_grains(pos=packing.pos, radius=packing.radius, geometry=packing.geometry,
                          composition=TABLE_A2["VGBM-2"], grain_size_stats=SIZES, seed=3)
    arrays, _ = build_vgbm_arrays(packing=packing, composition=TABLE_A2["VGBM-2"], grain_size_stats=SIZES,
                                  params=table_a1(), dfn_stats=None, dfn={"enabled": False}, seed=3)
    sj = arrays["contact_model"] == 2
    ci, cj = arrays["contact_i"][sj], arrays["contact_j"][sj]
    g = tess["grain"]
    d = tess["seeds"][g[cj]] - tess["seeds"][g[ci]]
    cross = d[:, 0] * arrays["sj_normal"][sj][:, 1] - d[:, 1] * arrays["sj_normal"][sj][:, 0]
    np.testing.assert_allclose(cross / np.linalg.norm(d, axis=1), 0.0, atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(arrays["sj_normal"][sj], axis=1), 1.0)


def test_bad_composition_is_refused(packing):
    with pytest.raises(ValueError, match="sum"):
        build_vgbm_arrays(packing=packing, composition={"quartz": 50, "kfeldspar": 10}, grain_size_stats=SIZES,
                          params=table_a1(), dfn_stats=None, dfn={"enabled": False}, seed=1)
    with pytest.raises(ValueError, match="grain_size_stats"):
        build_vgbm_arrays(packing=packing, composition=TABLE_A2["VGBM-1"], grain_size_stats={"quartz": SIZES["quartz"]},
                          params=table_a1(), dfn_stats=None, dfn={"enabled": False}, seed=1)


def test_retarget_rounds_go_on_while_the_size_check_fails(packing):
    """Rounds beyond the planned ones run only while the size check fails (2026-12-18: the
    paper-resolution VGBM-3, 7 % biotite, failed with 4 rounds and passes with 5)."""
    from egbm.specimen.vgbm import voronoi_grains

    laws = {m: {"mu": float(np.log(d * 1e-3)), "sigma": s} for m, (d, s) in THIN_SECTION_LAWS_MM.items()}
    kwargs = dict(pos=packing.pos, radius=packing.radius, geometry=packing.geometry,
                  composition=TABLE_A2["VGBM-3"], grain_size_stats=laws, seed=34, retarget_rounds=0)
    none = voronoi_grains(**kwargs, max_retarget_rounds=0)["report"]
    assert not none["cell_size_check"]["passed"] and none["retarget_rounds"] == 0
    more = voronoi_grains(**kwargs, max_retarget_rounds=12)["report"]
    assert more["cell_size_check"]["passed"] and 1 <= more["retarget_rounds"] <= 12
