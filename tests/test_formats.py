"""The format floor (egbm.formats): the model, packing and grain-raster files every stage
writes and reads, numpy only, with errors that name the file and the field."""

from __future__ import annotations

import numpy as np
import pytest

from egbm.dem.model_file import load_model, write_model
from egbm.dem.testmodels import bonded_pairs, hex_lattice
from egbm.formats.grains import read_grains_npz, write_grains_npz
from egbm.formats.model import read_model, read_model_npz, write_model_npz
from egbm.formats.packing import read_packing_npz, write_packing_npz


@pytest.fixture()
def lattice():
    return bonded_pairs(*hex_lattice(6, 5, 1e-4))


def test_a_model_written_by_the_floor_loads_in_the_dem_unchanged(lattice, tmp_path):
    arrays = lattice.arrays()
    path = write_model_npz(tmp_path / "m.npz", arrays, meta={"kind": "test", "n": np.int64(3)},
                           thickness=0.05)
    model = load_model(path)
    assert model.thickness == 0.05 and model.meta == {"kind": "test", "n": 3}
    for key, value in arrays.items():
        np.testing.assert_array_equal(model.contact_field(key) if key in model.law_fields
                                      else getattr(model, key), value, err_msg=key)
    # the DEM's own writer goes through the floor: the same arrays, byte for byte
    write_model(tmp_path / "d.npz", model)
    a, b = read_model_npz(path), read_model_npz(tmp_path / "d.npz")
    assert sorted(a) == sorted(b)
    for key in a:
        np.testing.assert_array_equal(a[key], b[key], err_msg=key)


def test_read_model_gives_arrays_and_meta(lattice, tmp_path):
    path = write_model_npz(tmp_path / "m.npz", lattice.arrays(), meta={"specimen": "X"})
    arrays, meta = read_model(path)
    assert meta == {"specimen": "X"}
    assert float(arrays["thickness"]) == 1.0
    assert arrays["particle_mineral"].dtype == np.int8
    assert "format" not in arrays and "meta_json" not in arrays


def test_core_dtypes_are_cast_and_bad_arrays_named(lattice, tmp_path):
    arrays = lattice.arrays()
    arrays["particle_mineral"] = arrays["particle_mineral"].astype(np.int64)
    arrays["contact_i"] = arrays["contact_i"].astype(np.float64)
    path = write_model_npz(tmp_path / "m.npz", arrays)
    data = read_model_npz(path)
    assert data["particle_mineral"].dtype == np.int8 and data["contact_i"].dtype == np.int32
    bad = dict(arrays)
    del bad["contact_kn"]
    with pytest.raises(ValueError, match=r"bad\.npz.*contact_kn"):
        write_model_npz(tmp_path / "bad.npz", bad)
    bad = dict(arrays, particle_radius=arrays["particle_radius"][:-1])
    with pytest.raises(ValueError, match=r"`particle_pos` has shape \(30, 2\), expected \(29, 2\)"):
        write_model_npz(tmp_path / "bad.npz", bad)
    bad = dict(arrays, contact_j=arrays["contact_j"] + 1000)
    with pytest.raises(ValueError, match="contact_i`/`contact_j"):
        write_model_npz(tmp_path / "bad.npz", bad)
    bad = dict(arrays, pb_kn=arrays["pb_kn"][:3])
    with pytest.raises(ValueError, match="pb_kn"):
        write_model_npz(tmp_path / "bad.npz", bad)
    assert not (tmp_path / "bad.npz").exists()  # nothing half-written


def test_a_failed_write_keeps_the_previous_file(lattice, tmp_path):
    path = write_model_npz(tmp_path / "m.npz", lattice.arrays(), meta={"v": 1})
    with pytest.raises(TypeError):
        write_model_npz(path, lattice.arrays(), meta={"v": object()})
    assert read_model(path)[1] == {"v": 1}


def test_packing_round_trip_and_errors(tmp_path):
    pos = np.array([[0.0, 0.0], [2e-4, 0.0], [1e-4, 1.7e-4]])
    path = write_packing_npz(tmp_path / "p.npz", particle_pos=pos, particle_radius=np.full(3, 1e-4),
                             contact_i=[0, 0, 1], contact_j=[1, 2, 2],
                             geometry={"radius_m": 1e-3}, meta={"seed": 1})
    data = read_packing_npz(path)
    np.testing.assert_array_equal(data["particle_pos"], pos)
    assert data["contact_j"].dtype == np.int32 and data["geometry"] == {"radius_m": 1e-3}
    with pytest.raises(FileNotFoundError, match="nope.npz"):
        read_packing_npz(tmp_path / "nope.npz")
    np.savez(tmp_path / "other.npz", format=np.array("egbm-model"), format_version=np.array(1))
    with pytest.raises(ValueError, match=r"other\.npz.*expected 'egbm-packing'"):
        read_packing_npz(tmp_path / "other.npz")


def test_grain_raster_round_trip_and_errors(tmp_path):
    grains = np.arange(12, dtype=np.int64).reshape(3, 4)
    labels = np.ones((3, 4), np.uint8)
    path = write_grains_npz(tmp_path / "g.npz", grains=grains, labels=labels, pixel_size_m=5e-5,
                            grain_mineral=np.ones(12, np.int8))
    data = read_grains_npz(path)
    assert data["grains"].dtype == np.int32 and data["pixel_size_m"] == 5e-5
    np.testing.assert_array_equal(data["grains"], grains)
    np.savez(tmp_path / "bad.npz", grains=grains, labels=labels[:2], pixel_size_m=5e-5)
    with pytest.raises(ValueError, match=r"bad\.npz.*equal 2-D shapes"):
        read_grains_npz(tmp_path / "bad.npz")
    np.savez(tmp_path / "nosize.npz", grains=grains, labels=labels)
    with pytest.raises(ValueError, match=r"nosize\.npz.*pixel_size_m"):
        read_grains_npz(tmp_path / "nosize.npz")
