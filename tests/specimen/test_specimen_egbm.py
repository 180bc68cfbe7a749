"""Image-based models: grain mapping, smooth joints on boundaries, joint normals, stiffness."""

import numpy as np
import pytest
from specimen_helpers import CELL_H, CELL_W, PIXEL, stats_dict

from egbm.dem.model_file import load_model
from egbm.specimen import build_egbm, build_egbm_arrays, table_a1
from egbm.specimen.fabric import model_to_photo, photo_to_model

NO_DFN = {"enabled": False}


def _build(packing, photo, rotation=0.0, centre=(35e-3, 40e-3), dfn=None):
    grains, segs = photo
    return build_egbm_arrays(packing=packing, grains_npz=grains, boundaries=segs * PIXEL, centre_m=centre,
                             rotation_deg=rotation, params=table_a1(), dfn_stats=stats_dict(),
                             dfn=dfn or NO_DFN, seed=1)


def test_window_mapping_is_an_involution():
    pts = np.random.default_rng(0).uniform(-0.02, 0.02, (50, 2))
    back = photo_to_model(model_to_photo(pts, (0.03, 0.04), 33.0), (0.03, 0.04), 33.0)
    np.testing.assert_allclose(back, pts, atol=1e-15)
    # the flat edge's centre lands on the given photo point; model +y points up the photo (-y)
    p = model_to_photo(np.array([[0.0, 0.0], [0.0, 0.01]]), (0.03, 0.04), 0.0)
    np.testing.assert_allclose(p, [[0.03, 0.04], [0.03, 0.03]])


@pytest.mark.parametrize("rotation", [0.0, 27.0])
def test_smooth_joints_exactly_on_grain_boundaries(packing, photo, rotation):
    arrays, _ = _build(packing, photo, rotation)
    ci, cj = arrays["contact_i"], arrays["contact_j"]
    g = arrays["particle_grain"]
    across = g[ci] != g[cj]
    assert across.any() and (~across).any()
    np.testing.assert_array_equal(arrays["contact_model"] == 2, across)
    np.testing.assert_array_equal(arrays["contact_model"] == 1, ~across)
    # grains and minerals are those of the pixel under each centre
    grains, _ = photo
    p = model_to_photo(packing.pos, (35e-3, 40e-3), rotation)
    col, row = (p[:, 0] // PIXEL).astype(int), (p[:, 1] // PIXEL).astype(int)
    np.testing.assert_array_equal(g, grains["grains"][row, col])
    np.testing.assert_array_equal(arrays["particle_mineral"], grains["labels"][row, col])


@pytest.mark.parametrize("rotation", [0.0, 27.0])
def test_joint_normals_are_unit_and_follow_the_straight_boundary(packing, photo, rotation):
    arrays, _ = _build(packing, photo, rotation)
    sj = arrays["contact_model"] == 2
    n = arrays["sj_normal"][sj]
    np.testing.assert_allclose(np.linalg.norm(n, axis=1), 1.0, atol=1e-12)
    ci, cj = arrays["contact_i"][sj], arrays["contact_j"][sj]
    branch = packing.pos[cj] - packing.pos[ci]
    assert np.all(np.einsum("ij,ij->i", n, branch) > 0)
    g = arrays["particle_grain"]
    column_change = (g[ci] % 10) != (g[cj] % 10)  # grains side by side: vertical photo boundary
    row_change = (g[ci] // 10) != (g[cj] // 10)
    # photo directions of the boundaries, mapped into the model (linear part of the window map)
    origin = photo_to_model(np.zeros((1, 2)), (35e-3, 40e-3), rotation)
    vertical = photo_to_model(np.array([[0.0, 1.0]]), (35e-3, 40e-3), rotation) - origin
    horizontal = photo_to_model(np.array([[1.0, 0.0]]), (35e-3, 40e-3), rotation) - origin
    only_col, only_row = column_change & ~row_change, row_change & ~column_change
    assert only_col.sum() > 10 and only_row.sum() > 10
    # the joint plane runs along the boundary: the normal is perpendicular to its direction
    np.testing.assert_allclose(n[only_col] @ vertical[0], 0.0, atol=1e-9)
    np.testing.assert_allclose(n[only_row] @ horizontal[0], 0.0, atol=1e-9)


def test_mineral_fractions_match_the_window(packing, photo):
    _, meta = _build(packing, photo, 12.0)
    win, part = meta["composition"]["window_pct"], meta["composition"]["particles_pct"]
    for name in ("quartz", "kfeldspar", "plagioclase", "biotite"):
        assert abs(win[name] - part[name]) <= 2.0, (name, win[name], part[name])
    assert sum(win.values()) == pytest.approx(100.0)


def test_stiffness_strength_and_density_follow_table_a1(packing, photo):
    arrays, _ = _build(packing, photo)
    p = table_a1()
    names = {1: "quartz", 2: "kfeldspar", 3: "plagioclase", 4: "biotite"}
    r, mnr = packing.radius, arrays["particle_mineral"]
    ci, cj = arrays["contact_i"], arrays["contact_j"]
    for k in np.flatnonzero(arrays["contact_model"] == 1)[:50]:
        m = p["minerals"][names[mnr[ci[k]]]]
        rsum, rmin = r[ci[k]] + r[cj[k]], min(r[ci[k]], r[cj[k]])
        assert arrays["contact_kn"][k] == pytest.approx(2 * rmin * m["contact_modulus"] / rsum)
        assert arrays["contact_ks"][k] == pytest.approx(arrays["contact_kn"][k] / m["contact_kratio"])
        assert arrays["pb_kn"][k] == pytest.approx(m["pb_modulus"] / rsum)
        assert arrays["pb_ks"][k] == pytest.approx(m["pb_modulus"] / rsum / m["pb_kratio"])
        assert arrays["pb_ten"][k] == m["pb_tensile"] and arrays["pb_coh"][k] == m["pb_cohesion"]
        assert arrays["pb_radius"][k] == pytest.approx(rmin)
    for k in np.flatnonzero(arrays["contact_model"] == 2)[:50]:
        m1, m2 = p["minerals"][names[mnr[ci[k]]]], p["minerals"][names[mnr[cj[k]]]]
        rsum = r[ci[k]] + r[cj[k]]
        kn = 0.5 * (m1["pb_modulus"] + m2["pb_modulus"]) / rsum
        ks = 0.5 * (m1["pb_modulus"] / m1["pb_kratio"] + m2["pb_modulus"] / m2["pb_kratio"]) / rsum
        assert arrays["sj_kn"][k] == pytest.approx(0.6 * kn)
        assert arrays["sj_ks"][k] == pytest.approx(0.8 * ks)
        assert arrays["sj_ten"][k] == 14e6 and arrays["sj_coh"][k] == 13e6
        assert arrays["pb_ten"][k] == 0 and arrays["pb_kn"][k] == 0
    dens = {1: 2650, 2: 2600, 3: 2600, 4: 2850}
    np.testing.assert_array_equal(arrays["particle_density"], [dens[c] for c in mnr])
    np.testing.assert_allclose(arrays["mineral_emod"][1:], [64e9, 40e9, 52e9, 24e9])


def test_model_file_written_and_valid(packing, photo, tmp_path):
    grains, segs = photo
    out = tmp_path / "egbm.npz"
    meta = build_egbm(out, packing=packing, grains_npz=grains, boundaries=segs * PIXEL, centre_m=(35e-3, 40e-3),
                      rotation_deg=5.0, params=table_a1(), dfn_stats=stats_dict(),
                      dfn={"enabled": True, "alpha_m": 0.8}, seed=2, specimen="EGBM-T", span=30e-3)
    model = load_model(out)
    assert model.meta["specimen"] == "EGBM-T" and model.meta["kind"] == "image"
    assert model.meta["geometry"]["span_m"] == 30e-3
    assert model.n_particles == packing.n_particles
    assert meta["dfn"]["n_weakened"] == int(model.dfn_weakened.sum()) > 0


def test_window_outside_the_photo_is_refused(packing, photo):
    with pytest.raises(ValueError, match="leaves the photo"):
        _build(packing, photo, centre=(10e-3, 40e-3))


def test_cell_sizes_of_fixture():
    assert CELL_W * PIXEL > 5e-3 and CELL_H * PIXEL > 5e-3


def test_boundaries_csv_with_grain_pairs(packing, photo, tmp_path):
    """The imaging stage's boundaries.csv (pixel coordinates, grain_left/right) is read, the
    segment between the contact's own two grains is used, and the normals agree with the
    exact straight boundaries."""
    import pandas as pd

    grains, segs = photo
    gid = grains["grains"]
    rows = []
    for x1, y1, x2, y2 in segs:  # split each straight line at the grain corners it passes
        if x1 == x2:
            for r0 in range(0, int(y2), 200):
                c = int(x1)
                rows.append([x1, r0, x2, r0 + 200, gid[r0, c - 1], gid[r0, c]])
        else:
            for c0 in range(0, int(x2), 100):
                r = int(y1)
                rows.append([c0, y1, c0 + 100, y2, gid[r - 1, c0], gid[r, c0]])
    frame = pd.DataFrame(rows, columns=["x1", "y1", "x2", "y2", "grain_left", "grain_right"])
    frame.to_csv(tmp_path / "boundaries.csv", index=False)
    a, meta = build_egbm_arrays(packing=packing, grains_npz=grains, boundaries=tmp_path / "boundaries.csv",
                                centre_m=(35e-3, 40e-3), rotation_deg=14.0, params=table_a1(), dfn_stats=None,
                                dfn={"enabled": False}, seed=1)
    b, _ = _build(packing, photo, 14.0)
    assert meta["image"]["boundary_grain_pairs_used"]
    sj = a["contact_model"] == 2
    # a corner contact may pick the other line of the corner without pair information
    agree = np.abs(np.einsum("ij,ij->i", a["sj_normal"][sj], b["sj_normal"][sj])) > 1 - 1e-9
    assert agree.mean() > 0.97
    ci, cj, g = a["contact_i"][sj], a["contact_j"][sj], a["particle_grain"]
    origin = photo_to_model(np.zeros((1, 2)), (35e-3, 40e-3), 14.0)
    vertical = photo_to_model(np.array([[0.0, 1.0]]), (35e-3, 40e-3), 14.0) - origin
    only_col = ((g[ci] % 10) != (g[cj] % 10)) & ((g[ci] // 10) == (g[cj] // 10))
    np.testing.assert_allclose(a["sj_normal"][sj][only_col] @ vertical[0], 0.0, atol=1e-9)
