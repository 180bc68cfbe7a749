"""Model-file round trip and refusals (docs/model-format.md)."""

import json

import numpy as np
import pytest

from egbm.dem.model_file import load_model, save_model


def two_disk_arrays():
    return dict(
        particle_pos=np.array([[0.0, 0.0], [2e-4, 0.0]]),
        particle_radius=np.array([1e-4, 1e-4]),
        particle_density=np.array([2650.0, 2650.0]),
        particle_mineral=np.array([1, 1], np.int8),
        particle_grain=np.array([0, 0], np.int32),
        contact_i=np.array([0], np.int32), contact_j=np.array([1], np.int32),
        contact_model=np.array([1], np.int8),
        contact_kn=np.array([6.4e10]), contact_ks=np.array([6.4e10]), contact_mu=np.array([1.2]),
        pb_kn=np.array([3.2e14]), pb_ks=np.array([3.2e14]), pb_radius=np.array([1e-4]),
        pb_ten=np.array([39.1e6]), pb_coh=np.array([39.1e6]), pb_fa_deg=np.array([30.0]),
        pb_mcf=np.array([1.0]),
        mineral_emod=np.full(5, 64e9), mineral_kratio=np.ones(5), mineral_mu=np.full(5, 1.2),
        meta_json=json.dumps({"specimen": "two", "kind": "test"}),
    )


def test_round_trip_fills_optional_keys(tmp_path):
    path = save_model(tmp_path / "m.npz", **two_disk_arrays())
    model = load_model(path)
    assert model.n_particles == 2 and model.n_contacts == 1
    assert model.meta["specimen"] == "two"
    assert model.sj_normal.shape == (1, 2) and model.dfn_weakened.dtype == np.bool_
    np.testing.assert_array_equal(model.pb_ten_intact, model.pb_ten)
    with np.load(path) as npz:
        assert str(npz["format"]) == "egbm-model" and int(npz["format_version"]) == 1


@pytest.mark.parametrize("key, value, words", [
    ("particle_radius", np.array([1e-4, 0.0]), "particle_radius"),
    ("particle_density", np.array([2650.0, -1.0]), "particle_density"),
    ("pb_kn", np.array([0.0]), "pb_kn"),
    ("pb_ten", np.array([-1.0]), "pb_ten"),
    ("particle_pos", np.zeros((2, 3)), "particle_pos"),
    ("contact_j", np.array([0], np.int32), "contact_i"),
])
def test_bad_arrays_refused_by_name(tmp_path, key, value, words):
    arrays = two_disk_arrays()
    arrays[key] = value
    with pytest.raises(ValueError, match=words):
        save_model(tmp_path / "bad.npz", **arrays)
    assert not (tmp_path / "bad.npz").exists()


def test_missing_key_named(tmp_path):
    arrays = two_disk_arrays()
    del arrays["pb_coh"]
    with pytest.raises(ValueError, match="pb_coh"):
        save_model(tmp_path / "bad.npz", **arrays)


def test_other_version_refused(tmp_path):
    path = save_model(tmp_path / "m.npz", **two_disk_arrays())
    with np.load(path) as npz:
        data = dict(npz)
    data["format_version"] = np.array(2)
    np.savez(tmp_path / "v2.npz", **data)
    with pytest.raises(ValueError, match=r"v2\.npz.*version is 2.*version 1"):
        load_model(tmp_path / "v2.npz")


@pytest.mark.parametrize("spread", [1e-3, 1.0, 40.0])
def test_near_pairs_holds_every_close_pair_once(spread):
    """The overlap check's cell grid against scipy's KD-tree on random points, duplicates,
    a line of points and a point far away from the rest."""
    from scipy.spatial import cKDTree

    from egbm.dem.model_file import near_pairs

    rng = np.random.default_rng(7)
    for n in (2, 3, 50, 400):
        pos = rng.random((n, 2)) * spread
        pos[1] = pos[0]
        for cutoff in (1e-3 * spread, 0.05 * spread, 0.3 * spread, 3.0 * spread):
            for points in (pos, np.column_stack([pos[:, 0], np.zeros(n)]),
                           np.vstack([pos, [[1e12, -1e12]]])):
                i, j = near_pairs(points, cutoff)
                got = {(min(a, b), max(a, b)) for a, b in zip(i.tolist(), j.tolist())}
                assert len(got) == len(i) and not any(a == b for a, b in got)
                want = {tuple(p) for p in cKDTree(points).query_pairs(cutoff)}
                assert want <= got


def test_near_pairs_of_fewer_than_two_points_is_empty():
    from egbm.dem.model_file import near_pairs

    for pos in (np.empty((0, 2)), np.zeros((1, 2))):
        i, j = near_pairs(pos, 1.0)
        assert i.size == 0 and j.size == 0
