"""Material genesis: carving, contacts, stress, reproducibility, packing file."""

import numpy as np
import pytest

from egbm.specimen import inside_scb, load_packing, make_packing, save_packing
from egbm.specimen.genesis import contact_pairs

SMALL = dict(r_min=0.4e-3, r_max=0.8e-3, radius=10e-3, notch_length=5e-3, notch_width=1.8e-3)


def test_genesis_is_reproducible_with_seed():
    a = make_packing(**SMALL, seed=42)
    b = make_packing(**SMALL, seed=42)
    c = make_packing(**SMALL, seed=43)
    np.testing.assert_array_equal(a.pos, b.pos)
    np.testing.assert_array_equal(a.radius, b.radius)
    np.testing.assert_array_equal(a.contact_i, b.contact_i)
    assert a.pos.shape != c.pos.shape or not np.array_equal(a.pos, c.pos)


def test_carved_shape_contacts_and_stress(packing):
    g = packing.geometry
    assert np.all(inside_scb(packing.pos, radius=g["radius_m"], notch_length=g["notch_length_m"],
                             notch_width=g["notch_width_m"]))
    # nothing left in the notch slot, nothing below the flat edge or beyond the arc
    x, y = packing.pos.T
    assert not np.any((np.abs(x) < g["notch_width_m"] / 2) & (y < g["notch_length_m"] - g["notch_width_m"] / 2))
    assert np.all(np.hypot(x, y) <= g["radius_m"]) and np.all(y >= 0)
    # the stress servo scales all radii by a common factor close to 1 (reported in the meta)
    assert packing.radius.min() >= 0.97 * 0.4e-3 and np.quantile(packing.radius, 0.97) <= 1.03 * 0.8e-3
    # contacts: exactly the pairs with gap <= 0, i < j
    ci, cj = contact_pairs(packing.pos, packing.radius, gap=0.0)
    np.testing.assert_array_equal(ci, packing.contact_i)
    np.testing.assert_array_equal(cj, packing.contact_j)
    assert np.all(packing.contact_i < packing.contact_j)
    gap = np.linalg.norm(packing.pos[cj] - packing.pos[ci], axis=1) - packing.radius[ci] - packing.radius[cj]
    assert np.all(gap <= 0)
    m = packing.meta
    # small isotropic stress: within the servo tolerance of 0.1 MPa, overlaps a few 1e-6 of R
    assert abs(m["isotropic_stress_pa"] - 1e5) <= 0.25e5
    assert m["mean_overlap_over_mean_radius"] < 1e-4
    assert 0.10 < m["specimen_porosity"] < 0.22
    assert m["coordination_number"] > 3.0
    assert m["floater_fraction_before_carving"] < 0.02


def test_packing_file_round_trip_and_refusal(packing, tmp_path):
    path = tmp_path / "p.npz"
    save_packing(path, packing)
    back = load_packing(path)
    np.testing.assert_array_equal(back.pos, packing.pos)
    np.testing.assert_array_equal(back.contact_j, packing.contact_j)
    assert back.geometry == packing.geometry
    bad = tmp_path / "bad.npz"
    np.savez(bad, format=np.array("something-else"), format_version=np.array(1))
    with pytest.raises(ValueError, match="egbm-packing"):
        load_packing(bad)
    with pytest.raises(FileNotFoundError):
        load_packing(tmp_path / "missing.npz")


@pytest.mark.parametrize("kw, msg", [({"r_min": 0.0}, "r_min"), ({"notch_length": 20e-3}, "notch_length"),
                                     ({"r_max": 3e-3}, "too large")])
def test_bad_genesis_input_is_refused(kw, msg):
    args = {**SMALL, **kw}
    with pytest.raises(ValueError, match=msg):
        make_packing(**args, seed=1)
