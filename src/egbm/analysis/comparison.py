"""Measured against the paper (``results/tables/paper_comparison.csv``), and one study's
results against another's (a quick-profile preview against the paper-resolution study)."""

from __future__ import annotations

import math
from collections.abc import Mapping
from pathlib import Path

import numpy as np
import pandas as pd
from scipy import stats

#: the paper's numbers that the study is compared with (sections 5.1-5.3)
PAPER_EGBM_K_IC_RANGE = (0.75, 1.43)  # MPa m^0.5, 16 EGBMs
PAPER_VGBM_K_IC = {"VGBM-1": 0.73, "VGBM-2": 0.78, "VGBM-3": 0.81}  # MPa m^0.5
PAPER_CALIBRATION_P_MAX_KN = 66.3  # the calibrated model (Figure 12)
PAPER_LAB_P_MAX_KN = 71.0  # about 71 kN, section 5.1
PAPER_DFN_OFF_CHANGE_PCT = {"EGBM-5": 6.62, "EGBM-14": 5.12}
PAPER_QUARTZ_WEAKENED_SHARE = 0.307

COMPARISON_COLUMNS = ["quantity", "unit", "paper", "measured", "difference", "note"]


def _row(quantity, unit, paper, measured, note="") -> dict:
    paper_f = math.nan if paper is None else float(paper)
    meas_f = math.nan if measured is None else float(measured)
    return {"quantity": quantity, "unit": unit, "paper": paper_f, "measured": meas_f,
            "difference": meas_f - paper_f, "note": note}


def paper_comparison(*, runs: pd.DataFrame, ablation: pd.DataFrame | None = None,
                     quartz_share: Mapping | None = None, calibration: Mapping | None = None,
                     calibration_specimen: str | None = None,
                     ucs_summary: Mapping | None = None) -> pd.DataFrame:
    """Every comparison of docs/results.md as one row: quantity, unit, paper, measured,
    difference (measured - paper), note. ``runs``: ``scb_runs.csv``; ``calibration``: the
    ``calibration.json`` record (None: the study ran uncalibrated)."""
    rows = []
    egbm = runs[runs["kind"] == "image"]
    k = egbm["k_ic_Pa_sqrt_m"].to_numpy(float) / 1e6
    lo, hi = PAPER_EGBM_K_IC_RANGE
    n = len(k)
    rows += [
        _row("EGBM K_IC min", "MPa m^0.5", lo, k.min() if n else None, f"{n} EGBMs"),
        _row("EGBM K_IC max", "MPa m^0.5", hi, k.max() if n else None, f"{n} EGBMs"),
        _row("EGBM K_IC range (max - min)", "MPa m^0.5", hi - lo,
             np.ptp(k) if n else None, "spread"),
        _row("EGBM K_IC max / min", "-", hi / lo, k.max() / k.min() if n else None,
             "relative spread"),
        _row("EGBM K_IC mean", "MPa m^0.5", None, k.mean() if n else None,
             "the paper gives no mean"),
    ]
    by_spec = runs.set_index("specimen")
    for spec, paper in PAPER_VGBM_K_IC.items():
        measured = (by_spec.loc[spec, "k_ic_Pa_sqrt_m"] / 1e6 if spec in by_spec.index else None)
        rows.append(_row(f"{spec} K_IC", "MPa m^0.5", paper, measured))
    spec = calibration_specimen or (calibration or {}).get("specimen")
    p_study = (by_spec.loc[spec, "peak_load_N"] / 1e3
               if spec is not None and spec in by_spec.index else None)
    state = ("calibrated" if calibration else "Table A1 as printed (uncalibrated)")
    rows.append(_row(f"calibration specimen {spec} P_max", "kN", PAPER_CALIBRATION_P_MAX_KN,
                     p_study, f"study run, {state}; paper's calibrated model"))
    rows.append(_row(f"calibration specimen {spec} P_max (laboratory)", "kN", PAPER_LAB_P_MAX_KN,
                     p_study, "about 71 kN, section 5.1"))
    if calibration:
        rows.append(_row("calibration K_IC", "MPa m^0.5", calibration["target"]["k_ic_mpa_sqrt_m"],
                         calibration["k_ic_mpa_sqrt_m"],
                         f"{calibration['n_scb_trials']} SCB trials, strength factor "
                         f"{calibration['strength_factor']:.4g}, tolerance "
                         f"{calibration['tolerance']:.0%} met: {calibration['tolerance_met']}"))
    if ablation is not None:
        ab = ablation.set_index("specimen")
        for s, paper in PAPER_DFN_OFF_CHANGE_PCT.items():
            rows.append(_row(f"{s} P_max change without DFN", "%", paper,
                             ab.loc[s, "peak_load_change_pct"] if s in ab.index else None))
        others = ab.drop(index=[s for s in PAPER_DFN_OFF_CHANGE_PCT if s in ab.index])
        if len(others):
            rows.append(_row("other DFN-off specimens: largest |P_max change|", "%", 0.0,
                             float(others["peak_load_change_pct"].abs().max()),
                             "paper: about 0 for the others; "
                             + ", ".join(f"{s} {c:+.1f}" for s, c in
                                         others["peak_load_change_pct"].items())))
    if quartz_share:
        rows.append(_row("quartz intragranular cracks in weakened bonds", "%",
                         100 * PAPER_QUARTZ_WEAKENED_SHARE,
                         100 * quartz_share["share"] if quartz_share.get("n_intra_quartz")
                         else None,
                         f"{quartz_share.get('n_weakened')} of {quartz_share.get('n_intra_quartz')}"
                         " pooled"))
    if ucs_summary:
        u = ucs_summary.get("ucs", ucs_summary)
        rows.append(_row("UCS", "MPa", None, u["ucs_Pa"] / 1e6, "the paper states no value"))
        rows.append(_row("Young's modulus E", "GPa", None, u["youngs_modulus_Pa"] / 1e9,
                         "the paper states no value"))
    else:
        rows.append(_row("UCS and E of the calibrated set", "-", None, None,
                         "not measured in this run: no UCS or E target is configured "
                         "(`snakemake -c2 ucs` measures them)"))
    return pd.DataFrame(rows, columns=COMPARISON_COLUMNS)


def compare_studies(a: str | Path, b: str | Path) -> dict:
    """One study's results against another's (e.g. quick profile ``a`` against the paper
    profile ``b``): per-specimen K_IC mean absolute error, Spearman rho of the K_IC ranking,
    and the agreement of the cracking-pattern types. ``a``/``b``: study results folders (with
    ``tables/scb_runs.csv`` and ``tables/classification.csv``) or working directories holding
    ``results/``."""
    def tables(root):
        root = Path(root)
        base = root / "results" if (root / "results" / "tables").is_dir() else root
        runs_csv, cls_csv = base / "tables" / "scb_runs.csv", base / "tables" / "classification.csv"
        for p in (runs_csv, cls_csv):
            if not p.is_file():
                raise FileNotFoundError(f"{p}: not found; expected a study results folder")
        return pd.read_csv(runs_csv), pd.read_csv(cls_csv)

    runs_a, cls_a = tables(a)
    runs_b, cls_b = tables(b)
    k = runs_a[["specimen", "kind", "k_ic_Pa_sqrt_m"]].merge(
        runs_b[["specimen", "k_ic_Pa_sqrt_m"]], on="specimen", suffixes=("_a", "_b"))
    diff = (k["k_ic_Pa_sqrt_m_a"] - k["k_ic_Pa_sqrt_m_b"]) / 1e6
    rho = stats.spearmanr(k["k_ic_Pa_sqrt_m_a"], k["k_ic_Pa_sqrt_m_b"]) if len(k) >= 3 else None
    t = cls_a[["specimen", "type"]].merge(cls_b[["specimen", "type"]], on="specimen",
                                          suffixes=("_a", "_b"))
    same = t["type_a"] == t["type_b"]
    return {
        "a": str(a), "b": str(b), "n_specimens": int(len(k)),
        "k_ic_mae_mpa_sqrt_m": float(diff.abs().mean()),
        "k_ic_mean_bias_mpa_sqrt_m": float(diff.mean()),
        "k_ic_mean_rel_error": float((diff * 1e6 / k["k_ic_Pa_sqrt_m_b"]).abs().mean()),
        "k_ic_spearman_rho": None if rho is None else float(rho.statistic),
        "k_ic_spearman_p": None if rho is None else float(rho.pvalue),
        "n_classified": int(len(t)), "n_same_type": int(same.sum()),
        "type_agreement": float(same.mean()) if len(t) else math.nan,
        "cohen_kappa": _kappa(t["type_a"], t["type_b"]),
        "per_specimen": [
            {"specimen": s, "k_ic_a": float(x) / 1e6, "k_ic_b": float(y) / 1e6}
            for s, x, y in zip(k["specimen"], k["k_ic_Pa_sqrt_m_a"], k["k_ic_Pa_sqrt_m_b"])],
        "types": [{"specimen": s, "type_a": int(x), "type_b": int(y)}
                  for s, x, y in zip(t["specimen"], t["type_a"], t["type_b"])],
    }


def _kappa(x, y) -> float:
    """Cohen's kappa of two labelings (agreement beyond chance), from their contingency table."""
    x, y = np.asarray(x), np.asarray(y)
    if len(x) == 0:
        return math.nan
    labels = sorted(set(x.tolist()) | set(y.tolist()))
    table = stats.contingency.crosstab(x, y, levels=(labels, labels)).count
    n = table.sum()
    po = np.trace(table) / n
    pe = float(table.sum(axis=1) @ table.sum(axis=0)) / n**2
    return float((po - pe) / (1 - pe)) if pe < 1 else math.nan




__all__ = ["compare_studies", "paper_comparison"]
