"""DFN: achieved P21, which bonds are weakened, and the DFN-off / alpha_m variants."""

import numpy as np
import pytest
from specimen_helpers import PIXEL, stats_dict

from egbm.dem.model_file import load_model
from egbm.specimen import build_egbm, build_egbm_arrays, make_variant, table_a1, with_weakening
from egbm.specimen.dfn import MineralRegion
from egbm.specimen.fabric import segments_intersect


def _build(packing, photo, minerals=("quartz",), alpha=0.8, seed=4, p21=1.2):
    grains, segs = photo
    return build_egbm_arrays(packing=packing, grains_npz=grains, boundaries=segs * PIXEL, centre_m=(35e-3, 40e-3),
                             rotation_deg=8.0, params=table_a1(), dfn_stats=stats_dict(p21),
                             dfn={"enabled": True, "alpha_m": alpha, "minerals": list(minerals)}, seed=seed)


@pytest.mark.parametrize("p21", [0.4, 1.2, 3.0])
def test_achieved_p21_within_5_percent(packing, photo, p21):
    arrays, meta = _build(packing, photo, p21=p21)
    q = meta["dfn"]["per_mineral"]["quartz"]
    assert q["target_p21_per_m"] == pytest.approx(p21 * 1e3)
    assert abs(q["achieved_p21_per_m"] / q["target_p21_per_m"] - 1) <= 0.05
    # independent check: length of the stored (clipped) pieces over the quartz region area
    pieces = arrays["dfn_traces"]
    length = np.hypot(pieces[:, 2] - pieces[:, 0], pieces[:, 3] - pieces[:, 1]).sum()
    region = MineralRegion(packing.pos, arrays["particle_mineral"], [1], packing.geometry)
    area = region.area(0.1e-3)
    assert abs(length / area / (p21 * 1e3) - 1) <= 0.05
    # every piece lies in quartz: its midpoint is nearest a quartz particle
    mids = 0.5 * (pieces[:, :2] + pieces[:, 2:])
    assert region.contains(mids).all()


def test_only_quartz_bonds_crossing_traces_are_weakened(packing, photo):
    arrays, meta = _build(packing, photo)
    weak = arrays["dfn_weakened"]
    ci, cj, m = arrays["contact_i"], arrays["contact_j"], arrays["particle_mineral"]
    assert weak.sum() > 20
    assert np.all(arrays["contact_model"][weak] == 1)
    assert np.all((m[ci[weak]] == 1) & (m[cj[weak]] == 1))
    np.testing.assert_allclose(arrays["pb_ten"][weak], 0.8 * 39.1e6)
    np.testing.assert_allclose(arrays["pb_coh"][weak], 0.8 * 39.1e6)
    np.testing.assert_array_equal(arrays["pb_ten"][~weak], arrays["pb_ten_intact"][~weak])
    # brute force: the quartz parallel bonds whose centre segment crosses a piece
    pieces = arrays["dfn_traces"]
    qpb = np.flatnonzero((arrays["contact_model"] == 1) & (m[ci] == 1))
    a0 = np.repeat(packing.pos[ci[qpb]], pieces.shape[0], axis=0)
    a1 = np.repeat(packing.pos[cj[qpb]], pieces.shape[0], axis=0)
    b0 = np.tile(pieces[:, :2], (qpb.size, 1))
    b1 = np.tile(pieces[:, 2:], (qpb.size, 1))
    hit = segments_intersect(a0, a1, b0, b1).reshape(qpb.size, pieces.shape[0]).any(axis=1)
    np.testing.assert_array_equal(weak[qpb], hit)
    assert not weak[np.setdiff1d(np.arange(weak.size), qpb)].any()


def test_other_minerals_by_argument(packing, photo):
    arrays, meta = _build(packing, photo, minerals=("quartz", "kfeldspar"))
    weak, ci, m = arrays["dfn_weakened"], arrays["contact_i"], arrays["particle_mineral"]
    assert set(np.unique(m[ci[weak]])) == {1, 2}
    k = meta["dfn"]["per_mineral"]["kfeldspar"]
    assert abs(k["achieved_p21_per_m"] / k["target_p21_per_m"] - 1) <= 0.05


def test_dfn_is_seeded(packing, photo):
    a, _ = _build(packing, photo, seed=9)
    b, _ = _build(packing, photo, seed=9)
    c, _ = _build(packing, photo, seed=10)
    np.testing.assert_array_equal(a["dfn_traces"], b["dfn_traces"])
    np.testing.assert_array_equal(a["dfn_weakened"], b["dfn_weakened"])
    assert not np.array_equal(a["dfn_weakened"], c["dfn_weakened"])


def test_dfn_off_variant_differs_only_in_weakened_strengths(packing, photo, tmp_path):
    grains, segs = photo
    on = tmp_path / "on.npz"
    build_egbm(on, packing=packing, grains_npz=grains, boundaries=segs * PIXEL, centre_m=(35e-3, 40e-3),
               rotation_deg=0.0, params=table_a1(), dfn_stats=stats_dict(), dfn={"enabled": True}, seed=3)
    off = tmp_path / "off.npz"
    make_variant(off, model=on, dfn_off=True)
    a, b = load_model(on), load_model(off)
    weak = a.dfn_weakened
    assert weak.any() and not b.dfn_weakened.any()
    for key, va in a.arrays().items():
        vb = b.arrays()[key]
        if key in ("pb_ten", "pb_coh"):
            np.testing.assert_array_equal(va[~weak], vb[~weak])
            np.testing.assert_array_equal(vb[weak], getattr(a, key + "_intact")[weak])
            assert np.all(va[weak] < vb[weak])
        elif key != "dfn_weakened":
            np.testing.assert_array_equal(va, vb, err_msg=key)
    assert b.meta["dfn"]["enabled"] is False and b.meta["variant"] == "dfn_off"
    # alpha_m variant from the file, and the in-memory function agree
    alpha = tmp_path / "a04.npz"
    make_variant(alpha, model=on, alpha_m=0.4)
    c = load_model(alpha)
    np.testing.assert_allclose(c.pb_ten[weak], 0.4 * a.pb_ten_intact[weak])
    np.testing.assert_array_equal(c.pb_ten[~weak], a.pb_ten[~weak])
    arr, meta = with_weakening(a.arrays(), 0.4, a.meta)
    np.testing.assert_array_equal(arr["pb_coh"], c.pb_coh)
    assert meta["dfn"]["alpha_m"] == 0.4
    with pytest.raises(ValueError, match="alpha_m"):
        with_weakening(a.arrays(), 1.5)
    with pytest.raises(ValueError, match="exactly one"):
        make_variant(tmp_path / "x.npz", model=on)


def test_missing_stats_field_is_named(packing, photo):
    grains, segs = photo
    stats = stats_dict()
    del stats["minerals"]["quartz"]["length"]
    with pytest.raises(ValueError, match="minerals.quartz"):
        build_egbm_arrays(packing=packing, grains_npz=grains, boundaries=segs * PIXEL, centre_m=(35e-3, 40e-3),
                          rotation_deg=0.0, params=table_a1(), dfn_stats=stats, dfn={"enabled": True}, seed=1)


def test_alpha_zero_unbonds_the_weakened_bonds_and_dfn_off_restores_them(packing, photo, tmp_path):
    arrays, meta = _build(packing, photo, alpha=0.0)
    weak = arrays["dfn_weakened"]
    assert weak.any() and np.all(arrays["contact_model"][weak] == 0)
    arrays.pop("thickness")
    off, _ = with_weakening(arrays, None, meta)
    assert np.all(off["contact_model"][weak] == 1)
    np.testing.assert_array_equal(off["pb_ten"][weak], arrays["pb_ten_intact"][weak])
    from egbm.specimen import write_model

    write_model(tmp_path / "a0.npz", arrays, meta)
    assert load_model(tmp_path / "a0.npz").n_contacts == arrays["contact_i"].size
