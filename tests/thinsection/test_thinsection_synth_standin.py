"""egbm stats on the synth stage's stand-in thin sections recovers what generated them."""

import json

import numpy as np
import pandas as pd
import pytest

from egbm.thinsection.cli import main
from egbm.thinsection.orientation import centre_on

synth = pytest.importorskip("egbm.synth.thinsection")


@pytest.mark.slow
def test_stats_recover_the_standin_generator(tmp_path):
    if not hasattr(synth, "generate_thinsections"):
        pytest.skip("egbm.synth.thinsection has no generate_thinsections yet")
    files = synth.generate_thinsections(out_dir=tmp_path / "synth", seed=1)
    out = tmp_path / "stats"
    assert main(["stats", "--traces", str(files["traces_csv"]), "--areas",
                 str(files["areas_csv"]), "--bootstrap", "10", "--no-figures",
                 "--out", str(out)]) == 0
    q = json.loads((out / "stats.json").read_text())["minerals"]["quartz"]
    truth = synth.DEFAULT_TRACE_DISTRIBUTIONS["quartz"]
    assert q["count"] == synth.TABLE2_COUNTS["quartz"]
    ln = q["length"]["models"]["lognormal"]
    assert ln["mu"] == pytest.approx(truth.length_mu_ln_m, abs=0.05)
    assert ln["sigma"] == pytest.approx(truth.length_sigma_ln, abs=0.04)
    assert abs(centre_on(q["orientation"]["normal"]["mu_deg"], truth.orientation_mean_deg)) <= 4
    traces = pd.read_csv(files["traces_csv"])
    quartz = traces[traces["mineral"] == "quartz"]
    length_mm = np.hypot(quartz["x2"] - quartz["x1"], quartz["y2"] - quartz["y1"]).sum()
    areas = pd.read_csv(files["areas_csv"])
    area_mm2 = areas.loc[areas["mineral"] == "quartz", "area_mm2"].sum()
    assert q["p21_per_mm"] == pytest.approx(length_mm / area_mm2, rel=1e-12)
