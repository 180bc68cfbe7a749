"""The claims table and the comparisons with the paper and between two studies."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest
from scipy import stats

from egbm.analysis import study
from egbm.analysis.claims import claims_table, quartz_fraction_near_ligament, trace_angles_deg
from egbm.analysis.comparison import compare_studies, paper_comparison
from egbm.cli import main as egbm_cli

LAB = 1.279e6


def _runs(seed=0):
    rng = np.random.default_rng(seed)
    rows = []
    for n in range(1, 17):
        inter = rng.uniform(0.0, 0.8)
        rows.append({"specimen": f"EGBM-{n}", "kind": "image",
                     "k_ic_Pa_sqrt_m": LAB * (1.1 - 0.5 * inter + rng.normal(0, 0.03)),
                     "crack_initiation_threshold": 0.6 if n % 3 == 0 else 0.97 + 0.001 * n,
                     "first_crack_type": "inter_shear" if n % 3 == 0 or n == 4 else "intra_tensile",
                     "inter_share": inter, "main_crack_length_m": 0.01 + rng.uniform(0, 0.004),
                     "main_crack_tortuosity": 1.05 + rng.uniform(0, 0.1),
                     "n_intra_tensile": 30 + n, "n_intra_shear": n % 2,
                     "n_inter_tensile": 5 + n % 4, "n_inter_shear": 6 + n % 5,
                     "peak_load_N": 5e4})
    for n, k in ((1, 0.6), (2, 0.55), (3, 0.65)):
        rows.append({"specimen": f"VGBM-{n}", "kind": "voronoi", "k_ic_Pa_sqrt_m": k * LAB,
                     "crack_initiation_threshold": 0.99, "first_crack_type": "intra_tensile",
                     "inter_share": 0.02 * n, "main_crack_length_m": 0.009,
                     "main_crack_tortuosity": 1.04, "n_intra_tensile": 30, "n_intra_shear": 0,
                     "n_inter_tensile": 0, "n_inter_shear": 1, "peak_load_N": 4e4})
    return pd.DataFrame(rows)


def _inputs():
    runs = _runs()
    classes, cuts = study.classify_patterns(runs, rule="jenks")
    ablation = pd.DataFrame({"specimen": [f"EGBM-{n}" for n in range(1, 11)],
                             "peak_load_change_pct": [0, 0, 6.5, 0, 22.8, 0, 0.5, 0, 3.0, 0]})
    near = dict(zip(ablation["specimen"], [0.1, 0.2, 0.6, 0.15, 0.8, 0.05, 0.3, 0.2, 0.5, 0.1]))
    share = {"share": 39 / 129, "n_intra_quartz": 129, "n_weakened": 39,
             "specimens": [f"EGBM-{n}" for n in range(1, 9)]}
    rng = np.random.default_rng(3)
    angle = np.radians(rng.normal(0, 20, 400))  # traces near vertical: normals near horizontal
    cracks = pd.DataFrame({"nx": np.cos(angle), "ny": np.sin(angle), "mode": "tensile",
                           "kind": "intragranular"})
    return dict(runs=runs, classes=classes, cuts=cuts, ablation=ablation, quartz_share=share,
                intra_cracks=cracks, quartz_near_ligament=near, fracture_zone_half_width=5e-3)


def test_claims_table_has_one_row_per_claim_with_a_verdict():
    table = claims_table(**_inputs(), seed=41, n_resamples=500)
    assert table["claim_id"].is_unique and len(table) == 13
    assert set(table["verdict"]) <= {"supported", "not supported", "not testable here"}
    by = table.set_index("claim_id")
    assert by.loc["kic_vs_intergranular_share", "verdict"] == "supported"  # built in above
    assert by.loc["kic_vs_intergranular_share", "statistic"] < 0
    assert by.loc["dfn_off_needs_quartz", "verdict"] == "supported"
    assert by.loc["intragranular_subvertical", "verdict"] == "supported"
    assert by.loc["kic_path_not_vice_versa", "verdict"] == "not testable here"
    again = claims_table(**_inputs(), seed=41, n_resamples=500)
    pd.testing.assert_frame_equal(table, again)  # seeded


def test_two_claim_rows_recomputed_independently():
    inputs = _inputs()
    table = claims_table(**inputs, seed=41, n_resamples=500).set_index("claim_id")
    # Fisher's exact test, one-sided, as the hypergeometric tail of the 2x2 count
    runs, cut = inputs["runs"], inputs["cuts"]["cit_cut"]
    egbm = runs[runs["kind"] == "image"]
    inter = [t.startswith("inter") for t in egbm["first_crack_type"]]
    low = [c < cut for c in egbm["crack_initiation_threshold"]]
    a = sum(i and g for i, g in zip(inter, low))
    n_inter, n_low, n = sum(inter), sum(low), len(inter)
    p = stats.hypergeom.sf(a - 1, n, n_low, n_inter)
    row = table.loc["initiation_low_cit"]
    assert row["p_value"] == pytest.approx(p, rel=1e-9) and row["n"] == n
    # quartz share: Clopper-Pearson interval from the beta distribution
    k, m = 39, 129
    lo, hi = stats.beta.ppf(0.025, k, m - k + 1), stats.beta.ppf(0.975, k + 1, m - k)
    row = table.loc["quartz_weakened_share"]
    assert row["statistic"] == pytest.approx(k / m)
    assert (row["ci_low"], row["ci_high"]) == pytest.approx((lo, hi), rel=1e-9)
    assert row["verdict"] == ("supported" if lo <= 0.307 <= hi else "not supported")


def test_trace_angles_and_quartz_zone():
    cracks = pd.DataFrame({"nx": [1.0, 0.0, -1.0], "ny": [0.0, 1.0, 0.0]})
    assert trace_angles_deg(cracks).tolist() == pytest.approx([0.0, 90.0, 0.0])

    class M:
        particle_pos = np.array([[0.0, 0.02], [0.004, 0.02], [0.01, 0.02], [0.0, 0.005]])
        particle_radius = np.array([1e-3, 1e-3, 1e-3, 1e-3])
        particle_mineral = np.array([1, 2, 1, 1])

    # in the zone: the first two (x within 5 mm, y between the notch tip and the top)
    assert quartz_fraction_near_ligament(M, half_width=5e-3, notch=0.0125, radius=0.025) == 0.5


def test_paper_comparison_rows():
    inputs = _inputs()
    record = {"specimen": "EGBM-4", "target": {"k_ic_mpa_sqrt_m": 1.279}, "k_ic_mpa_sqrt_m": 1.28,
              "n_scb_trials": 2, "strength_factor": 1.9, "tolerance": 0.01, "tolerance_met": True}
    abl = inputs["ablation"].copy()
    table = paper_comparison(runs=inputs["runs"], ablation=abl, quartz_share=inputs["quartz_share"],
                             calibration=record).set_index("quantity")
    egbm_k = inputs["runs"].query("kind == 'image'")["k_ic_Pa_sqrt_m"] / 1e6
    assert table.loc["EGBM K_IC min", "measured"] == pytest.approx(egbm_k.min())
    assert table.loc["EGBM K_IC min", "paper"] == 0.75
    assert table.loc["VGBM-2 K_IC", "measured"] == pytest.approx(0.55 * 1.279)
    assert table.loc["EGBM-5 P_max change without DFN", "measured"] == pytest.approx(22.8)
    assert table.loc["quartz intragranular cracks in weakened bonds", "measured"] == \
        pytest.approx(100 * 39 / 129)
    assert table.loc["calibration specimen EGBM-4 P_max", "measured"] == pytest.approx(50.0)


def test_compare_studies_cli(tmp_path):
    runs = _runs()
    for name, scale in (("quick", 1.1), ("paper", 1.0)):
        tables = tmp_path / name / "results" / "tables"
        tables.mkdir(parents=True)
        r = runs.copy()
        r["k_ic_Pa_sqrt_m"] *= scale
        r.to_csv(tables / "scb_runs.csv", index=False)
        classes, _ = study.classify_patterns(r, rule="median")
        if name == "quick":
            classes.loc[0, "type"] = 5 - classes.loc[0, "type"]
        classes.to_csv(tables / "classification.csv", index=False)
    out = tmp_path / "cmp.json"
    assert egbm_cli(["analyse", "compare-studies", str(tmp_path / "quick"),
                     str(tmp_path / "paper"), "--out", str(out)]) == 0
    data = json.loads(out.read_text())
    assert data["n_specimens"] == 19
    assert data["k_ic_spearman_rho"] == pytest.approx(1.0)
    assert data["k_ic_mae_mpa_sqrt_m"] == pytest.approx(0.1 * runs["k_ic_Pa_sqrt_m"].mean() / 1e6)
    assert (data["n_same_type"], data["n_classified"]) == (15, 16)
    with pytest.raises(FileNotFoundError, match="scb_runs.csv: not found"):
        compare_studies(tmp_path / "nothing", tmp_path / "paper")
