import json
import math

import numpy as np
import pandas as pd
import pytest

from egbm.analysis import study

LAB = 1.279e6


def frame(rows):
    base = {
        "kind": "image",
        "n_cracks": 10,
        "n_intra_tensile": 5,
        "n_intra_shear": 1,
        "n_inter_tensile": 2,
        "n_inter_shear": 2,
        "peak_load_N": 7e4,
        "k_ic_Pa_sqrt_m": LAB,
        "crack_initiation_threshold": 0.5,
        "inter_share": 0.4,
        "n_intra_quartz": 0,
        "n_intra_quartz_weakened": 0,
    }
    return pd.DataFrame([{**base, **r} for r in rows])


def test_classification_with_known_cutoffs():
    runs = frame(
        [
            {"specimen": "EGBM-1", "k_ic_Pa_sqrt_m": 1.2 * LAB, "crack_initiation_threshold": 0.8},
            {"specimen": "EGBM-3", "k_ic_Pa_sqrt_m": 1.1 * LAB, "crack_initiation_threshold": 0.3},
            {"specimen": "EGBM-2", "k_ic_Pa_sqrt_m": 0.8 * LAB, "crack_initiation_threshold": 0.7},
            {"specimen": "EGBM-4", "k_ic_Pa_sqrt_m": 0.7 * LAB, "crack_initiation_threshold": 0.2},
            {
                "specimen": "VGBM-1",
                "kind": "voronoi",
                "k_ic_Pa_sqrt_m": 2 * LAB,
                "crack_initiation_threshold": 0.9,
            },
        ]
    )
    table, cuts = study.classify_patterns(runs, k_cut=1.0, cit_cut=0.5)
    assert table["specimen"].tolist() == ["EGBM-1", "EGBM-3", "EGBM-2", "EGBM-4"]  # VGBM left out
    assert table["type"].tolist() == [1, 2, 3, 4]
    assert table["paper_type"].tolist() == [1, 2, 3, 4]  # these four sit where the paper put them
    assert cuts["k_rule"] == "fixed"
    assert (cuts["n_with_paper_type"], cuts["n_agree_with_paper"]) == (4, 4)
    # a value on the cut-off counts as high
    on_cut, _ = study.classify_patterns(runs, k_cut=1.1, cit_cut=0.3)
    assert on_cut["type"].tolist()[1] == 1


def test_median_rule_splits_sixteen_into_halves():
    rng = np.random.default_rng(0)
    runs = frame(
        [
            {
                "specimen": f"EGBM-{n}",
                "k_ic_Pa_sqrt_m": LAB * rng.uniform(0.6, 1.2),
                "crack_initiation_threshold": rng.uniform(0.2, 0.9),
            }
            for n in range(1, 17)
        ]
    )
    table, cuts = study.classify_patterns(runs)
    assert cuts["k_rule"] == cuts["cit_rule"] == "median"
    assert cuts["k_cut"] == pytest.approx(np.median(runs["k_ic_Pa_sqrt_m"] / LAB))
    assert table["type"].isin([1, 2]).sum() == 8 and table["type"].isin([1, 3]).sum() == 8


def test_natural_split_rules_find_the_gap_between_two_clusters():
    low = [0.60, 0.62, 0.65, 0.66, 0.70]
    high = [0.95, 0.97, 0.98, 1.00, 1.02, 1.05]
    values = low + high
    for rule in ("jenks", "largest_gap"):
        cut = study.natural_split(values, rule)
        assert cut == pytest.approx(0.5 * (0.70 + 0.95)), rule
    # jenks minimises the within-group squares: check against every split by brute force
    x = np.sort([0.1, 0.2, 0.25, 0.5, 0.55, 0.9, 0.93, 1.0])
    sse = [np.var(x[:k]) * k + np.var(x[k:]) * (len(x) - k) for k in range(1, len(x))]
    k = int(np.argmin(sse)) + 1
    assert study.natural_split(x, "jenks") == pytest.approx(0.5 * (x[k - 1] + x[k]))
    # the largest gap and jenks can disagree: one far outlier
    y = [0.0, 0.1, 0.2, 0.3, 0.4, 0.5, 3.0]
    assert study.natural_split(y, "largest_gap") == pytest.approx(1.75)
    assert study.natural_split(y, "median") == pytest.approx(0.3)
    with pytest.raises(ValueError, match="rule must be one of"):
        study.natural_split(y, "otsu")


def test_bootstrap_stability_is_seeded_and_low_only_near_a_cut():
    rng = np.random.default_rng(1)
    rows = [{"specimen": f"EGBM-{n}", "k_ic_Pa_sqrt_m": LAB * (0.6 if n <= 8 else 1.1)
             + rng.normal(0, 0.01 * LAB),
             "crack_initiation_threshold": (0.3 if n % 2 else 0.9) + rng.normal(0, 0.01)}
            for n in range(1, 17)]
    rows[0]["k_ic_Pa_sqrt_m"] = 0.85 * LAB  # between the clusters: its type depends on the cut
    runs = frame(rows)
    st = study.classification_stability(runs, rule="jenks", n_resamples=300, seed=4)
    again = study.classification_stability(runs, rule="jenks", n_resamples=300, seed=4)
    pd.testing.assert_frame_equal(st, again)
    by = st.set_index("specimen")["stability"]
    assert (by.drop("EGBM-1") > 0.9).all()
    assert by["EGBM-1"] < 0.9
    table, cuts = study.classify_patterns(runs, rule="jenks")
    assert cuts["k_rule"] == cuts["cit_rule"] == "jenks"
    assert table["type"].tolist() == st["type"].tolist()
    fixed = study.classification_stability(runs, k_cut=1.0, cit_cut=0.5, n_resamples=50)
    assert (fixed["stability"] == 1.0).all()  # fixed cut-offs do not move with the resample


def test_sensitivity_table_reports_the_specimens_that_move():
    runs = frame(
        [
            {
                "specimen": "A",
                "k_ic_Pa_sqrt_m": 1.05 * LAB,
                "crack_initiation_threshold": 0.8,
            },  # flips at k_cut*1.1
            {
                "specimen": "B",
                "k_ic_Pa_sqrt_m": 1.5 * LAB,
                "crack_initiation_threshold": 0.46,
            },  # flips at cit_cut*0.9
            {"specimen": "C", "k_ic_Pa_sqrt_m": 0.5 * LAB, "crack_initiation_threshold": 0.1},
        ]
    )
    sens = study.classification_sensitivity(runs, k_cut=1.0, cit_cut=0.5)
    sens = sens.set_index(["moved", "factor"])
    assert sens.loc[("base", 1.0), "n_changed"] == 0
    assert sens.loc[("k_cut", 1.1), "changes"] == "A:1->3"
    assert sens.loc[("k_cut", 0.9), "n_changed"] == 0
    assert sens.loc[("cit_cut", 0.9), "changes"] == "B:2->1"
    assert sens.loc[("cit_cut", 1.1), "k_cut"] == 1.0
    assert sens.loc[("cit_cut", 1.1), "cit_cut"] == pytest.approx(0.55)
    assert (sens[["n_type1", "n_type2", "n_type3", "n_type4"]].sum(axis=1) == 3).all()


def test_classification_without_cit_is_an_error():
    runs = frame([{"specimen": "A", "crack_initiation_threshold": np.nan}])
    with pytest.raises(ValueError, match=r"\['A'\] have no crack initiation threshold"):
        study.classify_patterns(runs)


def test_ablation_deltas():
    on = frame(
        [
            {"specimen": "EGBM-5", "peak_load_N": 60e3, "n_cracks": 100, "n_inter_shear": 20},
            {"specimen": "EGBM-6", "peak_load_N": 70e3},
        ]
    )
    off = frame(
        [{"specimen": "EGBM-5", "peak_load_N": 63.972e3, "n_cracks": 90, "n_inter_shear": 25}]
    )
    table = study.ablation_table(on, off)
    assert table["specimen"].tolist() == ["EGBM-5"]
    assert table["peak_load_change_pct"].iloc[0] == pytest.approx(6.62)
    assert table["delta_n_cracks"].iloc[0] == -10
    assert table["delta_n_inter_shear"].iloc[0] == 5
    assert table["delta_n_intra_tensile"].iloc[0] == 0
    with pytest.raises(ValueError, match=r"\['EGBM-9'\] have no DFN-on run"):
        study.ablation_table(on, frame([{"specimen": "EGBM-9"}]))


def test_pooled_quartz_share_skips_runs_without_quartz_cracks():
    on = frame(
        [
            {"specimen": "A", "n_intra_quartz": 10, "n_intra_quartz_weakened": 3},
            {"specimen": "B", "n_intra_quartz": 20, "n_intra_quartz_weakened": 7},
            {"specimen": "C", "n_intra_quartz": 0, "n_intra_quartz_weakened": 0},
            {
                "specimen": "V",
                "kind": "voronoi",
                "n_intra_quartz": 50,
                "n_intra_quartz_weakened": 50,
            },
        ]
    )
    share = study.dfn_quartz_share(on)
    assert share["share"] == pytest.approx(10 / 30)
    assert share["specimens"] == ["A", "B"] and share["excluded"] == ["C"]
    assert math.isnan(study.dfn_quartz_share(on[on.specimen == "C"])["share"])


def test_alpha_sweep_change_is_relative_to_least_weakened():
    runs = frame(
        [
            {
                "specimen": "A",
                "alpha_m": a,
                "k_ic_Pa_sqrt_m": k,
                "crack_initiation_threshold": 0.5,
                "main_crack_tortuosity": 1.1,
            }
            for a, k in ((0.0, 0.9e6), (0.4, 1.0e6), (0.8, 1.2e6))
        ]
    )
    table = study.alpha_sweep_table(runs)
    assert table["alpha_m"].tolist() == [0.0, 0.4, 0.8]
    assert table["k_ic_change_pct"].tolist() == pytest.approx([-25.0, -100 / 6, 0.0])
    with pytest.raises(ValueError, match="duplicate"):
        study.alpha_sweep_table(pd.concat([runs, runs]))


def test_group_comparison_is_reproducible_and_exact_for_separated_groups():
    rng = np.random.default_rng(1)
    egbm = [
        {"specimen": f"E{n}", "k_ic_Pa_sqrt_m": v, "inter_share": 0.3}
        for n, v in enumerate(rng.uniform(0.9e6, 1.4e6, 16))
    ]
    vgbm = [
        {"specimen": f"V{n}", "kind": "voronoi", "k_ic_Pa_sqrt_m": v, "inter_share": 0.7}
        for n, v in enumerate((0.73e6, 0.78e6, 0.81e6))
    ]
    runs = frame(egbm + vgbm)
    runs.loc[:15, "inter_share"] += rng.normal(0, 0.02, 16)
    runs.loc[16:, "inter_share"] += rng.normal(0, 0.02, 3)
    a = study.compare_groups(runs, n_resamples=2000, seed=7)
    b = study.compare_groups(runs, n_resamples=2000, seed=7)
    pd.testing.assert_frame_equal(a, b)
    k = a.set_index("metric").loc["k_ic_Pa_sqrt_m"]
    assert k["mannwhitney_u"] == 48.0 and k["rank_biserial"] == 1.0
    assert k["p_value"] == pytest.approx(2 / math.comb(19, 3))
    assert k["ci_low_first"] <= k["mean_first"] <= k["ci_high_first"]
    assert k["ci_low_diff"] > 0
    other = study.compare_groups(runs, n_resamples=2000, seed=8)
    other = other.set_index("metric").loc["k_ic_Pa_sqrt_m"]
    assert other["ci_low_first"] != k["ci_low_first"]


def test_runs_table_and_cli_study_commands(synthetic_case, tmp_path, egbm_cli):
    run_dir, model = synthetic_case
    results = []
    for name, extra in (("on", []), ("off", ["--tag", "variant=dfn_off"])):
        out = tmp_path / f"{name}.json"
        assert (
            egbm_cli(
                ["analyse", "run", str(run_dir), "--model", str(model), "--out", str(out), *extra]
            )
            == 0
        )
        results.append(out)
    table_csv = tmp_path / "runs.csv"
    assert (
        egbm_cli(["analyse", "table", "--runs", *map(str, results), "--out", str(table_csv)]) == 0
    )
    table = pd.read_csv(table_csv)
    assert len(table) == 2 and table["k_ic_Pa_sqrt_m"].notna().all()
    assert table["tag_variant"].tolist()[1] == "dfn_off"
    assert study.runs_table([json.loads(results[0].read_text())])["specimen"].tolist() == ["EGBM-4"]
    abl = tmp_path / "abl.csv"
    share = tmp_path / "share.json"
    assert (
        egbm_cli(
            [
                "analyse",
                "ablation",
                "--with-dfn",
                str(results[0]),
                "--without-dfn",
                str(results[1]),
                "--out",
                str(abl),
                "--share-out",
                str(share),
            ]
        )
        == 0
    )
    assert pd.read_csv(abl)["peak_load_change_pct"].iloc[0] == 0.0
    assert json.loads(share.read_text())["specimens"] == ["EGBM-4"]
    bad = tmp_path / "bad.csv"
    assert (
        egbm_cli(
            ["analyse", "classify", "--runs", str(tmp_path / "missing.json"), "--out", str(bad)]
        )
        == 2
    )
    assert not bad.exists()


def test_alpha_sweep_refuses_dfn_off_runs():
    runs = frame([{"specimen": "A", "alpha_m": 0.8, "dfn_enabled": False}])
    with pytest.raises(ValueError, match="DFN disabled"):
        study.alpha_sweep_table(runs)
