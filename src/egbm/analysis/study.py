"""Study-level tables: all runs, DFN ablation, alpha_m sweep, cracking-pattern types, EGBM vs VGBM."""

from __future__ import annotations

import json
import logging
import math
import re
from collections.abc import Iterable, Sequence
from pathlib import Path

import numpy as np
import pandas as pd
from scipy import stats

from egbm.settings import CUTOFF_RULES  # noqa: F401 (the rule names, re-exported)

from .cracks import CRACK_TYPES
from .toughness import LAB_K_IC

#: cracking-pattern types of the paper (section 5.4), by EGBM number
PAPER_TYPES = {
    1: 1,
    6: 1,
    10: 1,
    3: 2,
    7: 2,
    9: 2,
    15: 2,
    2: 3,
    12: 3,
    13: 3,
    14: 3,
    4: 4,
    5: 4,
    8: 4,
    11: 4,
    16: 4,
}
TYPE_NAMES = {
    1: "high K_IC / high CIT",
    2: "high K_IC / low CIT",
    3: "low K_IC / high CIT",
    4: "low K_IC / low CIT",
}

RUN_COLUMNS = [
    "specimen",
    "kind",
    "variant",
    "experiment",
    "alpha_m",
    "dfn_enabled",
    "dfn_active",
    "peak_load_N",
    "disp_at_peak_m",
    "k_ic_Pa_sqrt_m",
    "k_ic_normalised",
    "crack_initiation_threshold",
    "first_crack_load_N",
    "first_crack_type",
    "first_crack_distance_m",
    "first_crack_angle_deg",
    "n_cracks",
    *[f"n_{t}" for t in CRACK_TYPES],
    *[f"share_{t}" for t in CRACK_TYPES],
    "n_intragranular",
    "n_intergranular",
    "inter_share",
    "intra_subvertical_share",
    "inter_subvertical_share",
    "n_intra_quartz",
    "n_intra_quartz_weakened",
    "share_intra_quartz_weakened",
    "main_crack_length_m",
    "main_crack_tortuosity",
    "main_crack_n_cracks",
    "main_crack_touches_notch",
    "qs_rel_diff",
    "qs_passed",
    "stop_reason",
    "run_dir",
]

logger = logging.getLogger(__name__)


def read_results(paths: Iterable[str | Path]) -> list[dict]:
    """Read per-run result JSON files (from ``egbm analyse run``)."""
    out = []
    for p in paths:
        p = Path(p)
        if not p.is_file():
            raise FileNotFoundError(f"{p}: run result not found")
        data = json.loads(p.read_text())
        for key in ("specimen", "peak_load_N", "k_ic_Pa_sqrt_m"):
            if key not in data:
                raise ValueError(
                    f"{p}: not a run result (no {key!r}); write it with `egbm analyse run`"
                )
        out.append(data)
    return out


def runs_table(results: Sequence[dict]) -> pd.DataFrame:
    """One row per run result with the scalar metrics (columns :data:`RUN_COLUMNS`, then tags)."""
    rows = []
    for r in results:
        row = {k: r.get(k) for k in RUN_COLUMNS}
        main = r.get("main_crack") or {}
        row["main_crack_length_m"] = main.get("length_m")
        row["main_crack_tortuosity"] = main.get("tortuosity")
        row["main_crack_n_cracks"] = main.get("n_cracks")
        row["main_crack_touches_notch"] = main.get("touches_notch")
        qs = r.get("quasi_static") or {}
        row["qs_rel_diff"] = qs.get("rel_diff")
        row["qs_passed"] = qs.get("passed")
        for key, value in (r.get("tags") or {}).items():
            row[f"tag_{key}"] = value
        rows.append(row)
    frame = pd.DataFrame(rows)
    for col in RUN_COLUMNS:
        if col not in frame.columns:
            frame[col] = None
    numeric = [
        c
        for c in RUN_COLUMNS
        if c.startswith(
            (
                "n_",
                "share_",
                "k_ic",
                "peak",
                "disp",
                "main_crack_l",
                "main_crack_t",
                "qs_rel",
                "first_crack_l",
                "first_crack_d",
                "first_crack_a",
                "crack_init",
                "inter_share",
                "intra_sub",
                "inter_sub",
                "alpha",
            )
        )
    ]
    for col in numeric:
        frame[col] = pd.to_numeric(frame[col], errors="coerce")
    return frame


def _check_unique(frame: pd.DataFrame, name: str) -> None:
    dup = frame["specimen"][frame["specimen"].duplicated()].tolist()
    if dup:
        raise ValueError(f"{name}: specimen(s) {dup} appear more than once")


def ablation_table(with_dfn: pd.DataFrame, without_dfn: pd.DataFrame) -> pd.DataFrame:
    """Per specimen: peak-load change (DFN off vs on) in %, K_IC change, crack-count changes by type.

    ``peak_load_change_pct`` = 100 (P_off - P_on) / P_on, positive when removing the DFN raised the
    peak load (the paper's +6.62 % for EGBM-5). Count changes are off - on. Only specimens present
    in both tables are listed; a specimen in ``without_dfn`` but not ``with_dfn`` is an error.
    """
    _check_unique(with_dfn, "DFN-on runs")
    _check_unique(without_dfn, "DFN-off runs")
    missing = sorted(set(without_dfn["specimen"]) - set(with_dfn["specimen"]))
    if missing:
        raise ValueError(f"ablation: DFN-off run(s) {missing} have no DFN-on run to compare with")
    count_cols = ["n_cracks", *[f"n_{t}" for t in CRACK_TYPES]]
    keep = ["specimen", "peak_load_N", "k_ic_Pa_sqrt_m", *count_cols]
    merged = with_dfn[keep].merge(without_dfn[keep], on="specimen", suffixes=("_on", "_off"))
    out = pd.DataFrame(
        {
            "specimen": merged["specimen"],
            "peak_load_on_N": merged["peak_load_N_on"],
            "peak_load_off_N": merged["peak_load_N_off"],
        }
    )
    out["peak_load_change_pct"] = (
        100.0 * (merged["peak_load_N_off"] - merged["peak_load_N_on"]) / merged["peak_load_N_on"]
    )
    out["k_ic_on_Pa_sqrt_m"] = merged["k_ic_Pa_sqrt_m_on"]
    out["k_ic_off_Pa_sqrt_m"] = merged["k_ic_Pa_sqrt_m_off"]
    for col in count_cols:
        out[f"{col}_on"] = merged[f"{col}_on"]
        out[f"{col}_off"] = merged[f"{col}_off"]
        out[f"delta_{col}"] = merged[f"{col}_off"] - merged[f"{col}_on"]
    return out.reset_index(drop=True)


def dfn_quartz_share(
    with_dfn: pd.DataFrame, *, min_quartz_cracks: int = 1, kind: str | None = "image"
) -> dict:
    """Share of intragranular quartz cracks that broke a DFN-weakened bond, pooled.

    Pooled over the runs whose cracks cross quartz, i.e. with at least ``min_quartz_cracks``
    intragranular quartz cracks (the paper's ~30.7 %, over the EGBMs whose crack crosses quartz).
    ``kind`` restricts to one specimen kind (None: all).

    Returns
    -------
    dict
        ``share`` (NaN when no run qualifies), ``n_intra_quartz``, ``n_weakened``, ``specimens``
        (those pooled), ``excluded`` (those without enough quartz cracks), ``per_specimen``.
    """
    frame = with_dfn if kind is None else with_dfn[with_dfn["kind"] == kind]
    n_q = frame["n_intra_quartz"].fillna(0).astype(int)
    pooled = frame[n_q >= min_quartz_cracks]
    total = int(pooled["n_intra_quartz"].sum())
    weak = int(pooled["n_intra_quartz_weakened"].sum())
    return {
        "share": weak / total if total else math.nan,
        "n_intra_quartz": total,
        "n_weakened": weak,
        "min_quartz_cracks": min_quartz_cracks,
        "specimens": pooled["specimen"].tolist(),
        "excluded": frame.loc[n_q < min_quartz_cracks, "specimen"].tolist(),
        "per_specimen": {
            s: (w / q if q else None)
            for s, w, q in zip(
                frame["specimen"], frame["n_intra_quartz_weakened"], frame["n_intra_quartz"]
            )
        },
    }


def alpha_sweep_table(runs: pd.DataFrame, *, alpha_column: str = "alpha_m") -> pd.DataFrame:
    """K_IC, peak load and crack counts against alpha_m, one row per (specimen, alpha_m).

    Also ``k_ic_change_pct``: the change of K_IC relative to the specimen's largest alpha_m in the
    sweep (the least weakened), so the effect of stronger weakening reads directly.
    """
    required = ["specimen", alpha_column, "k_ic_Pa_sqrt_m"]
    missing = [c for c in required if c not in runs.columns]
    if missing:
        raise ValueError(f"alpha sweep: runs table lacks {missing}")
    if (
        "dfn_enabled" in runs.columns
        and (runs["dfn_enabled"].astype(str).str.lower() == "false").any()
    ):
        bad = runs.loc[runs["dfn_enabled"].astype(str).str.lower() == "false", "specimen"].tolist()
        raise ValueError(
            f"alpha sweep: run(s) of {bad} have the DFN disabled; alpha_m means nothing there"
        )
    if runs[alpha_column].isna().any():
        bad = runs.loc[runs[alpha_column].isna(), "specimen"].tolist()
        raise ValueError(
            f"alpha sweep: run(s) of {bad} have no {alpha_column!r}; the model meta "
            "must give dfn.alpha_m, or tag the run with alpha_m"
        )
    cols = [
        "specimen",
        alpha_column,
        "peak_load_N",
        "k_ic_Pa_sqrt_m",
        "k_ic_normalised",
        "n_cracks",
        *[f"n_{t}" for t in CRACK_TYPES],
        "inter_share",
        "n_intra_quartz",
        "n_intra_quartz_weakened",
        "crack_initiation_threshold",
        "main_crack_tortuosity",
    ]
    out = (
        runs[[c for c in cols if c in runs.columns]]
        .copy()
        .rename(columns={alpha_column: "alpha_m"})
    )
    dup = out.duplicated(["specimen", "alpha_m"])
    if dup.any():
        raise ValueError(
            f"alpha sweep: duplicate (specimen, alpha_m) rows {out.loc[dup, ['specimen', 'alpha_m']].values.tolist()}"
        )
    out = out.sort_values(["specimen", "alpha_m"]).reset_index(drop=True)
    ref = out.loc[out.groupby("specimen")["alpha_m"].idxmax(), ["specimen", "k_ic_Pa_sqrt_m"]]
    ref = ref.rename(columns={"k_ic_Pa_sqrt_m": "_ref"})
    out = out.merge(ref, on="specimen")
    out["k_ic_change_pct"] = 100.0 * (out["k_ic_Pa_sqrt_m"] - out["_ref"]) / out["_ref"]
    return out.drop(columns="_ref")


# --- cracking-pattern types ---------------------------------------------------------------------


def pattern_type(k_norm: float, cit: float, *, k_cut: float, cit_cut: float) -> int:
    """Type 1 high/high, 2 high K / low CIT, 3 low K / high CIT, 4 low/low; 'high' means >= cut."""
    high_k = k_norm >= k_cut
    high_c = cit >= cit_cut
    return {(True, True): 1, (True, False): 2, (False, True): 3, (False, False): 4}[
        (high_k, high_c)
    ]


def natural_split(values, rule: str = "jenks") -> float:
    """A cut-off between two groups of 1-D ``values``.

    ``jenks``: the exact 1-D two-means (Jenks natural breaks with two classes): the split of
    the sorted values that minimises the summed within-group squared deviations;
    ``largest_gap``: the widest gap between neighbouring sorted values; ``median``: the median.
    The natural-split rules return the midpoint of the gap they choose, so every value lies
    clearly on one side ("high" means >= the cut).
    """
    x = np.sort(np.asarray(values, float))
    x = x[np.isfinite(x)]
    if rule == "median":
        return float(np.median(x)) if len(x) else math.nan
    if rule not in ("jenks", "largest_gap"):
        raise ValueError(f"natural_split: rule must be one of {CUTOFF_RULES[:3]}, got {rule!r}")
    if len(x) < 2 or x[0] == x[-1]:
        return float(x[0]) if len(x) else math.nan
    if rule == "largest_gap":
        k = int(np.argmax(np.diff(x))) + 1
    else:
        # within-group sum of squares of every split point k (x[:k] | x[k:]), from prefix sums
        c1, c2 = np.cumsum(x), np.cumsum(x * x)
        n = len(x)
        k_all = np.arange(1, n)
        left = c2[k_all - 1] - c1[k_all - 1] ** 2 / k_all
        right = (c2[-1] - c2[k_all - 1]) - (c1[-1] - c1[k_all - 1]) ** 2 / (n - k_all)
        distinct = x[k_all] > x[k_all - 1]  # only split between different values
        sse = np.where(distinct, left + right, np.inf)
        k = int(k_all[np.argmin(sse)])
    return float(0.5 * (x[k - 1] + x[k]))


def cutoffs(
    frame: pd.DataFrame,
    *,
    k_cut: float | None = None,
    cit_cut: float | None = None,
    rule: str = "median",
) -> dict:
    """Cut-offs on normalised K_IC and CIT: given numbers (``fixed``), else ``rule`` applied to
    each axis (:func:`natural_split`: ``jenks``, ``largest_gap`` or ``median``)."""
    if rule not in CUTOFF_RULES:
        raise ValueError(f"classification: cut-off rule must be one of {CUTOFF_RULES}, got {rule!r}")
    data_rule = "median" if rule == "fixed" else rule
    return {
        "k_cut": natural_split(frame["k_ic_normalised"], data_rule) if k_cut is None
        else float(k_cut),
        "cit_cut": natural_split(frame["crack_initiation_threshold"], data_rule)
        if cit_cut is None
        else float(cit_cut),
        "k_rule": data_rule if k_cut is None else "fixed",
        "cit_rule": data_rule if cit_cut is None else "fixed",
    }


def _paper_number(specimen: str) -> int | None:
    m = re.fullmatch(r"(?i)\s*egbm[-_ ]?0*(\d+)\s*", str(specimen))
    return int(m.group(1)) if m else None


def _prepare_classification(runs: pd.DataFrame, kind: str | None, lab_k_ic: float) -> pd.DataFrame:
    frame = runs if kind is None else runs[runs["kind"] == kind]
    frame = frame.copy()
    if frame.empty:
        raise ValueError(f"classification: no runs of kind {kind!r}")
    frame["k_ic_normalised"] = frame["k_ic_Pa_sqrt_m"] / lab_k_ic
    bad = frame.loc[frame["crack_initiation_threshold"].isna(), "specimen"].tolist()
    if bad:
        raise ValueError(
            f"classification: run(s) {bad} have no crack initiation threshold (no crack)"
        )
    _check_unique(frame, "classification")
    return frame


def classify_patterns(
    runs: pd.DataFrame,
    *,
    k_cut: float | None = None,
    cit_cut: float | None = None,
    kind: str | None = "image",
    lab_k_ic: float = LAB_K_IC,
    rule: str = "median",
) -> tuple[pd.DataFrame, dict]:
    """Classify runs into the four cracking-pattern types of paper section 5.4.

    Parameters
    ----------
    runs : DataFrame
        :func:`runs_table` rows (one per specimen).
    k_cut, cit_cut : float, optional
        Cut-offs on K_IC / lab_k_ic and on the CIT; default ``rule`` on each axis.
    rule : str
        ``jenks``, ``largest_gap``, ``median`` (:func:`natural_split`) or ``fixed``.
    kind : str or None
        Restrict to one specimen kind (default EGBMs, ``image``).
    lab_k_ic : float
        Normalising toughness [Pa m^0.5] (paper 1.279 MPa m^0.5).

    Returns
    -------
    table : DataFrame
        ``specimen``, ``k_ic_normalised``, ``crack_initiation_threshold``, ``type``, ``type_name``,
        ``paper_type`` (where the id reads EGBM-n).
    cuts : dict
        The cut-offs used and their rule, and how many specimens with a paper type
        (``n_with_paper_type``) got the same type (``n_agree_with_paper``).
    """
    frame = _prepare_classification(runs, kind, lab_k_ic)
    cuts = cutoffs(frame, k_cut=k_cut, cit_cut=cit_cut, rule=rule)
    types = [
        pattern_type(k, c, k_cut=cuts["k_cut"], cit_cut=cuts["cit_cut"])
        for k, c in zip(frame["k_ic_normalised"], frame["crack_initiation_threshold"])
    ]
    out = frame[["specimen", "k_ic_normalised", "crack_initiation_threshold"]].copy()
    out["type"] = types
    out["type_name"] = out["type"].map(TYPE_NAMES)
    out["paper_type"] = [PAPER_TYPES.get(_paper_number(s)) for s in out["specimen"]]
    out["paper_type"] = out["paper_type"].astype("Int64")
    known = out["paper_type"].notna()
    cuts["n_with_paper_type"] = int(known.sum())
    cuts["n_agree_with_paper"] = int((out.loc[known, "type"] == out.loc[known, "paper_type"]).sum())
    return out.reset_index(drop=True), cuts


def classification_sensitivity(
    runs: pd.DataFrame,
    *,
    k_cut: float | None = None,
    cit_cut: float | None = None,
    kind: str | None = "image",
    lab_k_ic: float = LAB_K_IC,
    factors=(0.9, 1.1),
    rule: str = "median",
) -> pd.DataFrame:
    """How the types change when each cut-off moves by the given factors (default +-10 %).

    Returns one row per scenario (``base``, then each axis x factor): the cut-offs, the count of
    each type, ``n_changed`` versus the base and ``changes`` ("specimen:old->new; ...").
    """
    base, cuts = classify_patterns(runs, k_cut=k_cut, cit_cut=cit_cut, kind=kind, lab_k_ic=lab_k_ic,
                                   rule=rule)
    scenarios = [("base", 1.0, cuts["k_cut"], cuts["cit_cut"])]
    for f in factors:
        scenarios.append(("k_cut", f, cuts["k_cut"] * f, cuts["cit_cut"]))
    for f in factors:
        scenarios.append(("cit_cut", f, cuts["k_cut"], cuts["cit_cut"] * f))
    rows = []
    for axis, factor, kc, cc in scenarios:
        table, _ = classify_patterns(runs, k_cut=kc, cit_cut=cc, kind=kind, lab_k_ic=lab_k_ic)
        changed = [
            (s, int(a), int(b))
            for s, a, b in zip(base["specimen"], base["type"], table["type"])
            if a != b
        ]
        row = {"moved": axis, "factor": factor, "k_cut": kc, "cit_cut": cc}
        for t in (1, 2, 3, 4):
            row[f"n_type{t}"] = int((table["type"] == t).sum())
        row["n_changed"] = len(changed)
        row["changes"] = "; ".join(f"{s}:{a}->{b}" for s, a, b in changed)
        rows.append(row)
    return pd.DataFrame(rows)


def classification_stability(
    runs: pd.DataFrame,
    *,
    k_cut: float | None = None,
    cit_cut: float | None = None,
    kind: str | None = "image",
    lab_k_ic: float = LAB_K_IC,
    rule: str = "median",
    n_resamples: int = 2000,
    seed: int = 0,
) -> pd.DataFrame:
    """Per specimen, the fraction of bootstrap resamples in which its type stays.

    Each resample draws the specimens with replacement, recomputes the cut-offs by ``rule``
    on the drawn values (fixed cut-offs stay fixed) and classifies every specimen with them;
    ``stability`` is the share of resamples that give the specimen its full-data type
    (``numpy.random.default_rng(seed)``: same inputs and seed, same numbers).

    Returns ``specimen``, ``type``, ``stability``, ``n_resamples``.
    """
    base, _ = classify_patterns(runs, k_cut=k_cut, cit_cut=cit_cut, kind=kind, lab_k_ic=lab_k_ic,
                                rule=rule)
    k = base["k_ic_normalised"].to_numpy(float)
    c = base["crack_initiation_threshold"].to_numpy(float)
    data_rule = "median" if rule == "fixed" else rule
    rng = np.random.default_rng(seed)
    same = np.zeros(len(base))
    for _ in range(n_resamples):
        idx = rng.integers(0, len(base), len(base))
        kc = natural_split(k[idx], data_rule) if k_cut is None else float(k_cut)
        cc = natural_split(c[idx], data_rule) if cit_cut is None else float(cit_cut)
        types = np.array([pattern_type(a, b, k_cut=kc, cit_cut=cc) for a, b in zip(k, c)])
        same += types == base["type"].to_numpy()
    return pd.DataFrame({"specimen": base["specimen"], "type": base["type"],
                         "stability": same / n_resamples, "n_resamples": n_resamples})


# --- EGBM vs VGBM --------------------------------------------------------------------------------


def compare_groups(
    runs: pd.DataFrame,
    *,
    metrics=("k_ic_Pa_sqrt_m", "inter_share"),
    group_column: str = "kind",
    groups=("image", "voronoi"),
    n_resamples: int = 10000,
    confidence: float = 0.95,
    seed: int = 0,
) -> pd.DataFrame:
    """Group means with percentile-bootstrap CIs and a two-sided Mann-Whitney U test.

    For each metric: mean and CI of each group, the difference of means (first - second) with
    its CI (independent resampling of both groups), U, the p-value (exact for small samples) and
    the rank-biserial effect size 2U/(n1 n2) - 1. Same inputs and seed give identical numbers.
    With three VGBMs the bootstrap CI of that group is coarse (few distinct resamples); the table
    says so through ``n_second``.
    """
    first, second = groups
    rows = []
    for metric in metrics:
        if metric not in runs.columns:
            raise ValueError(f"compare_groups: no column {metric!r}")
        a = runs.loc[runs[group_column] == first, metric].dropna().to_numpy(float)
        b = runs.loc[runs[group_column] == second, metric].dropna().to_numpy(float)
        if len(a) < 2 or len(b) < 2:
            # Too few runs for a bootstrap or a rank test: report the means, say why the rest is empty.
            logger.warning("compare_groups: %s: %s=%d, %s=%d runs; need >= 2 per group for CIs and "
                           "the rank test", metric, first, len(a), second, len(b))
            nan = float("nan")
            rows.append({"metric": metric, "group_first": first, "group_second": second,
                         "n_first": len(a), "n_second": len(b),
                         "mean_first": a.mean() if len(a) else nan, "ci_low_first": nan, "ci_high_first": nan,
                         "mean_second": b.mean() if len(b) else nan, "ci_low_second": nan,
                         "ci_high_second": nan,
                         "mean_diff": (a.mean() - b.mean()) if len(a) and len(b) else nan,
                         "ci_low_diff": nan, "ci_high_diff": nan, "mannwhitney_u": nan, "p_value": nan,
                         "rank_biserial": nan, "confidence": confidence, "n_resamples": 0, "seed": seed,
                         "note": "fewer than 2 runs in a group"})
            continue
        rng = np.random.default_rng(seed)
        ci_a = _boot_ci((a,), np.mean, n_resamples, confidence, rng)
        ci_b = _boot_ci((b,), np.mean, n_resamples, confidence, rng)
        ci_d = _boot_ci(
            (a, b),
            lambda x, y, axis=-1: np.mean(x, axis=axis) - np.mean(y, axis=axis),
            n_resamples,
            confidence,
            rng,
        )
        test = stats.mannwhitneyu(a, b, alternative="two-sided")
        rows.append(
            {
                "metric": metric,
                "group_first": first,
                "group_second": second,
                "n_first": len(a),
                "n_second": len(b),
                "mean_first": a.mean(),
                "ci_low_first": ci_a[0],
                "ci_high_first": ci_a[1],
                "mean_second": b.mean(),
                "ci_low_second": ci_b[0],
                "ci_high_second": ci_b[1],
                "mean_diff": a.mean() - b.mean(),
                "ci_low_diff": ci_d[0],
                "ci_high_diff": ci_d[1],
                "mannwhitney_u": float(test.statistic),
                "p_value": float(test.pvalue),
                "rank_biserial": 2.0 * float(test.statistic) / (len(a) * len(b)) - 1.0,
                "confidence": confidence,
                "n_resamples": n_resamples,
                "seed": seed,
            }
        )
    return pd.DataFrame(rows)


def _boot_ci(samples, statistic, n_resamples, confidence, rng) -> tuple[float, float]:
    res = stats.bootstrap(
        samples,
        statistic,
        n_resamples=n_resamples,
        confidence_level=confidence,
        method="percentile",
        vectorized=True,
        paired=False,
        rng=rng,
    )
    return float(res.confidence_interval.low), float(res.confidence_interval.high)
