"""The fits recover the paper-like population that generated the traces."""

import json

import numpy as np
import pandas as pd
import pytest

from egbm.thinsection.cli import main
from egbm.thinsection.orientation import centre_on


def test_fits_recover_the_generating_population(paper_like_section, tmp_path):
    s = paper_like_section
    out = tmp_path / "out"
    rc = main(["stats", "--traces", str(s["traces"]), "--areas", str(s["areas"]), "--unit", "mm",
               "--bootstrap", "20", "--seed", "3", "--out", str(out)])
    assert rc == 0
    doc = json.loads((out / "stats.json").read_text())
    q = doc["minerals"]["quartz"]
    assert q["count"] == 1050
    ln = q["length"]["models"]["lognormal"]
    assert ln["mu"] == pytest.approx(-8.13, abs=0.05)
    assert ln["sigma"] == pytest.approx(0.65, abs=0.04)
    logs = np.log(s["lengths_mm"]["quartz"] * 1e-3)
    assert ln["mu"] == pytest.approx(logs.mean(), abs=1e-9)
    assert ln["sigma"] == pytest.approx(logs.std(), abs=1e-9)
    assert q["length"]["best_by_aic"] == "lognormal"
    assert abs(centre_on(q["orientation"]["circular_mean_deg"], 96.37)) <= 4.0
    assert abs(centre_on(q["orientation"]["normal"]["mu_deg"], 96.37)) <= 4.0
    # P21 from the generator's own lengths and areas, independently of the reader
    area_mm2 = sum(by["quartz"] for by in s["areas_mm2"].values())
    expected_p21 = s["lengths_mm"]["quartz"].sum() / area_mm2
    assert q["p21_per_mm"] == pytest.approx(expected_p21, rel=1e-12)
    assert q["area_mm2"] == pytest.approx(area_mm2, rel=1e-12)
    # Table 2: counts and percentages of the two sections together
    table = pd.read_csv(out / "table2.csv").set_index("mineral")
    assert table.loc["quartz", "percent"] == 94.59
    assert table.loc["kfeldspar", "percent"] == 0.90
    assert table.loc["plagioclase", "percent"] == 0.72
    assert table.loc["biotite", "percent"] == 3.78
    assert table.loc["total", "count"] == 1110
    assert doc["minerals"]["plagioclase"]["length"] is None  # 8 traces: counts only
    assert doc["sections"]["S1"]["quartz"]["count"] == 525
    for name in ("figure7_quartz.png", "rose_quartz.png", "figure7_biotite.png", "traces.csv",
                 "provenance.json"):
        assert (out / name).stat().st_size > 0
    used = pd.read_csv(out / "traces.csv")
    assert len(used) == 1110


def test_same_seed_same_stats(paper_like_section, tmp_path):
    s = paper_like_section
    docs = []
    for run in ("a", "b"):
        main(["stats", "--traces", str(s["traces"]), "--areas", str(s["areas"]), "--bootstrap",
              "5", "--no-figures", "--out", str(tmp_path / run)])
        docs.append(json.loads((tmp_path / run / "stats.json").read_text())["minerals"])
    assert docs[0] == docs[1]


def test_orientation_near_zero_survives_the_whole_chain(tmp_path, trace_tools):
    rng = np.random.default_rng(99)
    start, end, _, _ = trace_tools.draw_traces(rng, 600, mu_ln_m=-8.0, sigma_ln_m=0.5,
                                               mean_deg=2.0, sd_deg=15.0, width_mm=20.0,
                                               height_mm=20.0)
    trace_tools.write_traces_csv(tmp_path / "t.csv", [("S", "quartz", *a, *b)
                                                      for a, b in zip(start, end)])
    (tmp_path / "a.csv").write_text("section,mineral,area_mm2\nS,quartz,400\n")
    main(["stats", "--traces", str(tmp_path / "t.csv"), "--areas", str(tmp_path / "a.csv"),
          "--bootstrap", "0", "--no-figures", "--out", str(tmp_path / "o")])
    o = json.loads((tmp_path / "o" / "stats.json").read_text())["minerals"]["quartz"][
        "orientation"]
    assert abs(centre_on(o["normal"]["mu_deg"], 2.0)) <= 3.0
    assert o["normal"]["sigma_deg"] == pytest.approx(15.0, abs=2.0)
    assert abs(centre_on(o["naive_normal"]["mu_deg"], 2.0)) > 20.0
