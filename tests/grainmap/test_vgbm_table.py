"""The VGBM comparison table reads the runs table and the VGBMs' build meta."""

from __future__ import annotations

import json

import pandas as pd
import pytest

from egbm.grainmap.comparison import vgbm_comparison


def test_vgbm_rows_and_egbm_mean(tmp_path):
    runs = pd.DataFrame({"specimen": ["EGBM-1", "EGBM-2", "VGBM-1", "EGBM-1"],
                         "kind": ["image", "image", "voronoi", "image"],
                         "variant": [None, None, None, "alpha_0.4"],
                         "k_ic_Pa_sqrt_m": [1.0e6, 2.0e6, 1.5e6, 9.0e6],
                         "inter_share": [0.2, 0.4, 0.7, 0.9], "n_cracks": [10, 20, 30, 40]})
    runs.to_csv(tmp_path / "runs.csv", index=False)
    build = tmp_path / "build.json"
    build.write_text(json.dumps({"specimen": "VGBM-1", "voronoi": {"n_grains": 700, "cell_size_check": {"passed": True}},
                                 "inputs": {"grain_size_stats": {"quartz": {"mu": -6.725, "sigma": 0.45}}}}))
    frame = vgbm_comparison(tmp_path / "runs.csv", [build], grain_sizes_from="thinsections")
    v = frame.iloc[0]
    assert v["specimen"] == "VGBM-1" and v["k_ic_MPa_sqrt_m"] == pytest.approx(1.5)
    assert v["inter_share"] == pytest.approx(0.7) and bool(v["cell_size_check_passed"])
    assert v["median_de_mm_quartz"] == pytest.approx(1.2, rel=1e-3)
    e = frame.iloc[1]  # the alpha variant is not a DFN-on run
    assert e["k_ic_MPa_sqrt_m"] == pytest.approx(1.5) and e["inter_share"] == pytest.approx(0.3)


def test_runs_table_without_columns_is_refused(tmp_path):
    pd.DataFrame({"specimen": ["VGBM-1"]}).to_csv(tmp_path / "runs.csv", index=False)
    with pytest.raises(ValueError, match="runs.csv: missing columns"):
        vgbm_comparison(tmp_path / "runs.csv", [], grain_sizes_from="photos")
