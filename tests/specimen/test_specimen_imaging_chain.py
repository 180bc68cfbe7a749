"""The imaging stage's real outputs (synthetic photo -> segment_photo) feed build_egbm."""

import numpy as np
import pytest
from specimen_helpers import stats_dict

from egbm.specimen import build_egbm, table_a1
from egbm.specimen.fabric import load_boundary_pairs, load_boundary_segments


def test_egbm_from_imaging_outputs(packing, tmp_path):
    synth = pytest.importorskip("egbm.synth.photo")
    imaging = pytest.importorskip("egbm.imaging")
    synth.generate_photo(out=tmp_path / "photo.png", specimen=1, seed=101, size_px=1200, pixel_size_m=0.05e-3,
                         composition=None, thresholds=None)
    imaging.segment_photo(photo=tmp_path / "photo.png", out_dir=tmp_path / "img", pixel_size_m=0.05e-3, auto=True,
                          figures=False)
    img = tmp_path / "img"
    segs = load_boundary_segments(img / "boundaries.csv", 0.05e-3)
    assert load_boundary_pairs(img / "boundaries.csv").shape == (segs.shape[0], 2)
    for boundaries in ("boundaries.csv", "fabric.geojson"):
        meta = build_egbm(tmp_path / f"m_{boundaries}.npz", packing=packing, grains_npz=img / "grains.npz",
                          boundaries=img / boundaries, centre_m=(30e-3, 40e-3), rotation_deg=-20.0, params=table_a1(),
                          dfn_stats=stats_dict(), dfn={"enabled": True}, seed=1)
        win, part = meta["composition"]["window_pct"], meta["composition"]["particles_pct"]
        assert max(abs(win[k] - part[k]) for k in win) <= 2.0
        assert meta["counts"]["n_smooth_joints"] > 0
        # most joint normals come from a fabric segment that the bond line crosses
        assert meta["image"]["joint_normals_from_crossed_segment"] > 0.8
    assert np.isfinite(meta["dfn"]["achieved_p21_per_m"]["quartz"])
