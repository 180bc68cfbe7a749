"""The paper's mechanism claims as tested statements (``results/tables/claims.csv``).

One row per claim: the statistic, its 95 % confidence interval or p-value, n, and a verdict
(``supported``, ``not supported`` or ``not testable here``) with the rule that gave it. Every
statistic comes from :mod:`scipy.stats` (Fisher's exact test, Spearman's rho with a paired
percentile bootstrap, exact binomial intervals, the Kolmogorov-Smirnov test, Mann-Whitney U
through :func:`egbm.analysis.study.compare_groups`); seeds come from the config.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Mapping, Sequence

import numpy as np
import pandas as pd
from scipy import stats

from .study import compare_groups

SUPPORTED, NOT_SUPPORTED, NOT_TESTABLE = "supported", "not supported", "not testable here"
CLAIM_COLUMNS = ["claim_id", "claim", "section", "statistic_name", "statistic", "ci_low",
                 "ci_high", "p_value", "n", "verdict", "rule", "note"]
QUARTZ_CODE = 1  # egbm.minerals.QUARTZ


def _row(claim_id, claim, section, statistic_name, statistic, *, ci=(math.nan, math.nan),
         p=math.nan, n=0, verdict, rule, note="") -> dict:
    return {"claim_id": claim_id, "claim": claim, "section": section,
            "statistic_name": statistic_name, "statistic": float(statistic),
            "ci_low": float(ci[0]), "ci_high": float(ci[1]), "p_value": float(p), "n": int(n),
            "verdict": verdict, "rule": rule, "note": note}


def spearman_with_ci(x, y, *, n_resamples: int = 2000, confidence: float = 0.95,
                     seed: int = 0) -> dict:
    """Spearman's rho with its p-value and a paired percentile-bootstrap CI (scipy.stats)."""
    x, y = np.asarray(x, float), np.asarray(y, float)
    keep = np.isfinite(x) & np.isfinite(y)
    x, y = x[keep], y[keep]
    n = len(x)
    if n < 4 or np.ptp(x) == 0 or np.ptp(y) == 0:
        return {"rho": math.nan, "p": math.nan, "ci": (math.nan, math.nan), "n": n}
    res = stats.spearmanr(x, y)

    def rho(a, b):
        with warnings.catch_warnings():  # a resample with a constant axis has no ranking: 0
            warnings.simplefilter("ignore", stats.ConstantInputWarning)
            r = stats.spearmanr(a, b).statistic
        return 0.0 if not np.isfinite(r) else r

    boot = stats.bootstrap((x, y), rho, paired=True, vectorized=False, n_resamples=n_resamples,
                           confidence_level=confidence, method="percentile",
                           rng=np.random.default_rng(seed))
    ci = (float(boot.confidence_interval.low), float(boot.confidence_interval.high))
    return {"rho": float(res.statistic), "p": float(res.pvalue), "ci": ci, "n": n}


def binomial_share(k: int, n: int, *, p0: float = 0.5, alternative: str = "two-sided",
                   confidence: float = 0.95) -> dict:
    """k of n with its exact (Clopper-Pearson) CI and the binomial test against p0."""
    if n <= 0:
        return {"share": math.nan, "ci": (math.nan, math.nan), "p": math.nan, "n": 0}
    test = stats.binomtest(int(k), int(n), p=p0, alternative=alternative)
    # the interval is always the two-sided one; only the p-value follows ``alternative``
    ci = stats.binomtest(int(k), int(n), p=p0).proportion_ci(confidence_level=confidence,
                                                             method="exact")
    return {"share": k / n, "ci": (float(ci.low), float(ci.high)), "p": float(test.pvalue),
            "n": int(n)}


def trace_angles_deg(cracks: pd.DataFrame) -> np.ndarray:
    """Axial angle of each crack trace from vertical in [0, 180) degrees (0: vertical).

    A trace runs perpendicular to its normal (nx, ny): the trace's angle from vertical equals
    the normal's angle from horizontal.
    """
    return np.mod(np.degrees(np.arctan2(cracks["ny"].to_numpy(float),
                                        cracks["nx"].to_numpy(float))), 180.0)


def quartz_fraction_near_ligament(model, *, half_width: float, notch: float,
                                  radius: float) -> float:
    """Area fraction of quartz among the particles within ``half_width`` [m] of the ligament
    (x = 0, notch tip y = a to the top y = R), the fracture zone of an SCB test."""
    pos = np.asarray(model.particle_pos, float)
    r = np.asarray(model.particle_radius, float)
    zone = (np.abs(pos[:, 0]) <= half_width) & (pos[:, 1] >= notch) & (pos[:, 1] <= radius)
    area = np.pi * r[zone] ** 2
    if not area.sum() > 0:
        return math.nan
    return float(area[np.asarray(model.particle_mineral)[zone] == QUARTZ_CODE].sum() / area.sum())


def claims_table(*, runs: pd.DataFrame, classes: pd.DataFrame, cuts: Mapping,
                 ablation: pd.DataFrame | None = None, quartz_share: Mapping | None = None,
                 intra_cracks: pd.DataFrame | None = None,
                 quartz_near_ligament: Mapping[str, float] | None = None,
                 fracture_zone_half_width: float | None = None, seed: int = 0,
                 n_resamples: int = 2000, alpha: float = 0.05,
                 subvertical_deg: float = 30.0) -> pd.DataFrame:
    """The claims of paper sections 5.2-5.4 tested on the study's runs.

    Parameters
    ----------
    runs : DataFrame
        ``results/tables/scb_runs.csv`` (the DFN-on runs of every specimen).
    classes, cuts : the classification table and its cut-offs (``egbm analyse classify``).
    ablation : DataFrame, optional
        ``results/tables/dfn_ablation.csv``.
    quartz_share : dict, optional
        ``dfn_quartz_share.json`` (pooled intragranular quartz cracks in weakened bonds).
    intra_cracks : DataFrame, optional
        The intragranular cracks of the EGBM runs, pooled (``nx``, ``ny``, ``mode``).
    quartz_near_ligament : dict, optional
        Specimen -> quartz area fraction near the ligament (:func:`quartz_fraction_near_ligament`).
    fracture_zone_half_width : float, optional
        [m], the distance used for ``quartz_near_ligament`` (stated in the claim).
    seed, n_resamples : bootstrap settings; ``alpha`` the significance level of the verdicts.
    """
    rows: list[dict] = []
    egbm = runs[runs["kind"] == "image"].copy()
    level = f"{1 - alpha:.0%}"

    # 1. grain-boundary initiation goes with a low CIT (section 5.4): Fisher's exact test
    merged = classes[["specimen", "crack_initiation_threshold"]].merge(
        egbm[["specimen", "first_crack_type"]], on="specimen", how="left")
    inter_first = merged["first_crack_type"].astype(str).str.startswith("inter")
    low_cit = merged["crack_initiation_threshold"] < float(cuts["cit_cut"])
    table = np.array([[int((inter_first & low_cit).sum()), int((inter_first & ~low_cit).sum())],
                      [int((~inter_first & low_cit).sum()), int((~inter_first & ~low_cit).sum())]])
    note = (f"2x2 [[inter & low, inter & high], [intra & low, intra & high]] = "
            f"{table.tolist()}; CIT cut {float(cuts['cit_cut']):.4g} ({cuts.get('cit_rule', '')})")
    if table.sum(axis=0).min() == 0 or table.sum(axis=1).min() == 0:
        rows.append(_row("initiation_low_cit", "Initiation at a grain boundary gives a low CIT",
                         "5.4", "odds ratio", math.nan, n=int(table.sum()), verdict=NOT_TESTABLE,
                         rule="needs both first-crack kinds and both CIT groups",
                         note=note + "; a row or column is empty"))
    else:
        fisher = stats.fisher_exact(table, alternative="greater")
        odds = stats.contingency.odds_ratio(table)  # conditional MLE with its exact CI
        ci = odds.confidence_interval(confidence_level=1 - alpha)
        rows.append(_row("initiation_low_cit", "Initiation at a grain boundary gives a low CIT",
                         "5.4", "odds ratio (conditional; Fisher's exact p, one-sided greater)",
                         odds.statistic, ci=(ci.low, ci.high), p=fisher.pvalue,
                         n=int(table.sum()),
                         verdict=SUPPORTED if fisher.pvalue < alpha else NOT_SUPPORTED,
                         rule=f"supported if p < {alpha}", note=note))

    # 2. a long, smooth crack path goes with high K_IC (section 5.4)
    k = egbm["k_ic_Pa_sqrt_m"].to_numpy(float)
    for cid, col, sign, text in (
            ("kic_vs_main_crack_length", "main_crack_length_m", +1,
             "A long crack path goes with a high K_IC"),
            ("kic_vs_tortuosity", "main_crack_tortuosity", -1,
             "A smooth (less tortuous) crack path goes with a high K_IC"),
            ("kic_vs_intergranular_share", "inter_share", -1,
             "Intergranular cracking lowers K_IC")):
        res = spearman_with_ci(k, egbm[col].to_numpy(float), n_resamples=n_resamples, seed=seed)
        lo, hi = res["ci"]
        ok = (lo > 0) if sign > 0 else (hi < 0)
        rows.append(_row(cid, text, "5.2" if "intergranular" in cid else "5.4",
                         f"Spearman rho (K_IC, {col})", res["rho"], ci=res["ci"], p=res["p"],
                         n=res["n"],
                         verdict=(NOT_TESTABLE if not np.isfinite(res["rho"])
                                  else SUPPORTED if ok else NOT_SUPPORTED),
                         rule=f"supported if the {level} bootstrap CI lies "
                              f"{'above' if sign > 0 else 'below'} 0",
                         note=f"EGBMs; paired percentile bootstrap, {n_resamples} resamples, "
                              f"seed {seed}"))
    rows.append(_row("kic_path_not_vice_versa", "... but not vice versa (a high K_IC does not "
                     "imply a long, smooth path)", "5.4", "-", math.nan, n=len(egbm),
                     verdict=NOT_TESTABLE,
                     rule="an asymmetric implication needs more than a rank correlation",
                     note="a correlation is symmetric in its two variables; 16 specimens do not "
                          "resolve a one-way implication"))

    # 3. VGBMs: lower K_IC, more intergranular cracking, less tortuous paths (section 5.2)
    groups = compare_groups(runs, metrics=("k_ic_Pa_sqrt_m", "inter_share",
                                           "main_crack_tortuosity"),
                            n_resamples=max(n_resamples, 2000), seed=seed)
    for metric, cid, text, sign in (
            ("k_ic_Pa_sqrt_m", "vgbm_lower_kic", "VGBMs have a lower K_IC than EGBMs", +1),
            ("inter_share", "vgbm_more_intergranular",
             "VGBMs crack more along grain boundaries than EGBMs", -1),
            ("main_crack_tortuosity", "egbm_more_tortuous",
             "EGBM crack paths are more tortuous than VGBM paths", +1)):
        g = groups.set_index("metric").loc[metric]
        diff, lo, hi, p = g["mean_diff"], g["ci_low_diff"], g["ci_high_diff"], g["p_value"]
        if not np.isfinite(p):
            verdict = NOT_TESTABLE
        else:
            direction = diff > 0 if sign > 0 else diff < 0
            verdict = SUPPORTED if (direction and p < alpha) else NOT_SUPPORTED
        rows.append(_row(cid, text, "5.2", f"mean {metric}: EGBM - VGBM", diff, ci=(lo, hi),
                         p=p, n=int(g["n_first"] + g["n_second"]), verdict=verdict,
                         rule=f"supported if the difference has the claimed sign and the "
                              f"Mann-Whitney p < {alpha}",
                         note=f"n = {int(g['n_first'])} EGBMs, {int(g['n_second'])} VGBMs "
                              "(results/tables/egbm_vs_vgbm.csv)"))

    # 4. crack modes and orientations (section 5.2), pooled over the EGBMs
    n_is, n_ii = int(egbm["n_inter_shear"].sum()), int(egbm["n_inter_tensile"].sum())
    b = binomial_share(n_is, n_is + n_ii, p0=0.5)
    rows.append(_row("intergranular_half_shear", "Intergranular cracks are about half shear, "
                     "half tensile", "5.2", "shear share of intergranular cracks", b["share"],
                     ci=b["ci"], p=b["p"], n=b["n"],
                     verdict=(NOT_TESTABLE if not b["n"] else
                              SUPPORTED if b["ci"][0] <= 0.5 <= b["ci"][1] else NOT_SUPPORTED),
                     rule=f"supported if 0.5 lies in the exact {level} binomial CI",
                     note="pooled over the EGBM runs; p: binomial test against 0.5"))
    n_it, n_ish = int(egbm["n_intra_tensile"].sum()), int(egbm["n_intra_shear"].sum())
    b = binomial_share(n_it, n_it + n_ish, p0=0.9, alternative="greater")
    rows.append(_row("intragranular_tensile", "Intragranular cracks are almost all tensile",
                     "5.2", "tensile share of intragranular cracks", b["share"], ci=b["ci"],
                     p=b["p"], n=b["n"],
                     verdict=(NOT_TESTABLE if not b["n"] else
                              SUPPORTED if b["ci"][0] >= 0.9 else NOT_SUPPORTED),
                     rule=f"'almost all' read as >= 90 %: supported if the {level} CI's lower "
                          "bound is >= 0.9",
                     note="pooled over the EGBM runs; p: one-sided binomial test against 0.9"))
    if intra_cracks is not None and len(intra_cracks):
        ang = trace_angles_deg(intra_cracks)
        from_vertical = np.minimum(ang, 180.0 - ang)
        near = int((from_vertical <= subvertical_deg).sum())
        uniform_share = 2 * subvertical_deg / 180.0
        b = binomial_share(near, len(ang), p0=uniform_share, alternative="greater")
        ks = stats.kstest(ang, stats.uniform(loc=0.0, scale=180.0).cdf)
        doubled = stats.directional_stats(
            np.column_stack([np.cos(np.radians(2 * ang)), np.sin(np.radians(2 * ang))]))
        mean_axis = np.degrees(np.arctan2(doubled.mean_direction[1],
                                          doubled.mean_direction[0])) / 2 % 180
        rows.append(_row("intragranular_subvertical", "Intragranular cracks are (sub)vertical",
                         "5.2", f"share within {subvertical_deg:g} deg of vertical", b["share"],
                         ci=b["ci"], p=b["p"], n=b["n"],
                         verdict=SUPPORTED if b["p"] < alpha else NOT_SUPPORTED,
                         rule=f"supported if the share exceeds the uniform {uniform_share:.3f} "
                              f"(one-sided binomial p < {alpha})",
                         note=f"pooled intragranular cracks of the EGBMs; orientation against "
                              f"uniform on [0, 180): Kolmogorov-Smirnov p = {ks.pvalue:.3g}; "
                              f"doubled-angle mean resultant length "
                              f"{doubled.mean_resultant_length:.3f}, mean axis "
                              f"{min(mean_axis, 180 - mean_axis):.1f} deg from vertical"))
    else:
        rows.append(_row("intragranular_subvertical", "Intragranular cracks are (sub)vertical",
                         "5.2", "-", math.nan, verdict=NOT_TESTABLE, rule="needs crack tables",
                         note="no intragranular cracks"))

    # 5. removing the DFN raises P_max only where quartz lies in the fracture zone (section 5.3)
    if ablation is not None and quartz_near_ligament:
        ab = ablation.copy()
        ab["quartz_near_ligament"] = ab["specimen"].map(quartz_near_ligament)
        res = spearman_with_ci(ab["quartz_near_ligament"], ab["peak_load_change_pct"],
                               n_resamples=n_resamples, seed=seed)
        width = ("" if fracture_zone_half_width is None
                 else f" within {fracture_zone_half_width * 1e3:g} mm of the ligament")
        rows.append(_row("dfn_off_needs_quartz",
                         "Removing the DFN raises P_max only where quartz lies in the "
                         "fracture zone", "5.3",
                         f"Spearman rho (quartz area fraction{width}, P_max change)",
                         res["rho"], ci=res["ci"], p=res["p"], n=res["n"],
                         verdict=(NOT_TESTABLE if not np.isfinite(res["rho"]) else
                                  SUPPORTED if res["ci"][0] > 0 else NOT_SUPPORTED),
                         rule=f"supported if the {level} bootstrap CI lies above 0",
                         note="DFN-off specimens; changes (%): " + ", ".join(
                             f"{s} {c:+.1f} (quartz {q:.2f})" for s, c, q in zip(
                                 ab["specimen"], ab["peak_load_change_pct"],
                                 ab["quartz_near_ligament"]))))
    else:
        rows.append(_row("dfn_off_needs_quartz", "Removing the DFN raises P_max only where "
                         "quartz lies in the fracture zone", "5.3", "-", math.nan,
                         verdict=NOT_TESTABLE, rule="needs the DFN-off runs and their models"))

    # 6. about 30 % of the quartz intragranular cracks lie in weakened bonds (section 5.3)
    if quartz_share and quartz_share.get("n_intra_quartz"):
        n_q, n_w = int(quartz_share["n_intra_quartz"]), int(quartz_share["n_weakened"])
        b = binomial_share(n_w, n_q, p0=0.307)
        rows.append(_row("quartz_weakened_share", "About 30 % (30.7 %) of the quartz "
                         "intragranular cracks lie in weakened bonds", "5.3",
                         "share in DFN-weakened bonds", b["share"], ci=b["ci"], p=b["p"],
                         n=b["n"],
                         verdict=SUPPORTED if b["ci"][0] <= 0.307 <= b["ci"][1] else NOT_SUPPORTED,
                         rule=f"supported if 0.307 lies in the exact {level} binomial CI",
                         note=f"pooled over {len(quartz_share.get('specimens', []))} EGBMs with "
                              "intragranular quartz cracks; p: binomial test against 0.307"))
    else:
        rows.append(_row("quartz_weakened_share", "About 30 % of the quartz intragranular cracks "
                         "lie in weakened bonds", "5.3", "-", math.nan, verdict=NOT_TESTABLE,
                         rule="needs intragranular quartz cracks", note="none in the runs"))
    return pd.DataFrame(rows, columns=CLAIM_COLUMNS)


def pooled_intragranular(crack_tables: Sequence[pd.DataFrame]) -> pd.DataFrame:
    """The intragranular cracks of several runs in one table."""
    parts = [c[c["kind"] == "intragranular"] for c in crack_tables if len(c)]
    if not parts:
        return pd.DataFrame(columns=["nx", "ny", "mode"])
    return pd.concat(parts, ignore_index=True)


__all__ = ["CLAIM_COLUMNS", "binomial_share", "claims_table", "pooled_intragranular",
           "quartz_fraction_near_ligament", "spearman_with_ci", "trace_angles_deg"]
