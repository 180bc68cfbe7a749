"""Appendix A3 analysis of a grain map: composition (A2) and per-mineral equivalent diameters (A1).

Edge rule (``miles_lantuejoul``, the default). A crystal cut by the section edge has lost part of
its area, and large crystals are cut more often than small ones, so neither keeping the cut
crystals nor simply dropping them estimates the crystal population. A crystal counts when its
bounding box, grown by one pixel, lies inside the section (for a rectangular section: it touches
no edge), and each counted crystal is weighted by 1 / A_i, where A_i is the area of the positions
at which its box would also lie inside the section (Miles 1974; Lantuejoul 1978). For a
stationary population this weighting is unbiased for any section outline. The two simpler rules
(``all``: every crystal with its cut area; ``excluded``: counted crystals unweighted) are
computed beside it, and on the stand-in maps all three are compared with the generating truth.

The lognormal fit is the weighted maximum-likelihood estimate of (mu, sigma) of ln(D_e / m)
(sigma with the effective-sample-size correction), with a seeded percentile bootstrap CI over
the counted crystals. Composition counts every crystal, cut or not (equation A2 is an area ratio).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from egbm.grainmap.io import GrainMap
from egbm.minerals import NAMES
from egbm.settings import VoronoiSettings

EDGE_RULES = ("miles_lantuejoul", "excluded", "all")


def crystal_boxes(labels: np.ndarray, n: int) -> np.ndarray:
    """(n, 4) int array of row0, row1, col0, col1 (inclusive) of crystals 1..n (-1 where absent)."""
    from scipy import ndimage

    boxes = np.full((n, 4), -1, np.int64)
    for k, sl in enumerate(ndimage.find_objects(labels, max_label=n)):
        if sl is not None:
            boxes[k] = (sl[0].start, sl[0].stop - 1, sl[1].start, sl[1].stop - 1)
    return boxes


def edge_rule_terms(labels: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray]:
    """Which crystals count, and the area of positions A_i [pixels] for each counted one.

    A crystal counts when the (h + 2) x (w + 2) box around it (its bounding box grown by one
    pixel) holds no pixel outside the section; pixels beyond the raster are outside, unlabelled
    pixels enclosed by the section are inside.
    """
    from scipy import ndimage

    # gaps enclosed by crystals (digitising slivers) belong to the section, not to its outside
    inside = ndimage.binary_fill_holes(labels > 0)
    outside = np.pad(~inside, 1, constant_values=True).astype(np.int64)
    integral = np.zeros((outside.shape[0] + 1, outside.shape[1] + 1), np.int64)
    integral[1:, 1:] = outside.cumsum(0).cumsum(1)
    boxes = crystal_boxes(labels, n)
    present = boxes[:, 0] >= 0
    # box grown by one pixel, in padded coordinates: rows r0 .. r1 + 2, cols c0 .. c1 + 2
    r0, r1, c0, c1 = boxes[:, 0], boxes[:, 1] + 3, boxes[:, 2], boxes[:, 3] + 3
    out_in_box = integral[r1, c1] - integral[r0, c1] - integral[r1, c0] + integral[r0, c0]
    counted = present & (out_in_box == 0)
    positions = np.zeros(n)
    h, w = r1 - r0, c1 - c0
    sizes = np.unique(np.column_stack([h[counted], w[counted]]), axis=0)
    big_h, big_w = integral.shape[0] - 1, integral.shape[1] - 1
    fits = _empty_box_counts(integral, sizes.astype(np.int64), big_h, big_w)
    for (bh, bw), count in zip(sizes, fits):
        if count >= 0:
            positions[counted & (h == bh) & (w == bw)] = count
    return counted, positions


@njit(cache=True)
def _empty_box_counts(integral, sizes, big_h, big_w):
    """Per (h, w) in ``sizes``: positions of an h x w box holding no outside pixel, from the
    summed-area table ``integral``; -1 where the box is larger than the raster."""
    out = np.full(sizes.shape[0], -1, np.int64)
    for k in range(sizes.shape[0]):
        bh = sizes[k, 0]
        bw = sizes[k, 1]
        if bh > big_h or bw > big_w:
            continue
        count = 0
        for i in range(integral.shape[0] - bh):
            for j in range(integral.shape[1] - bw):
                if integral[i + bh, j + bw] - integral[i, j + bw] - integral[i + bh, j] + integral[i, j] == 0:
                    count += 1
        out[k] = count
    return out


def weighted_lognormal(d: np.ndarray, w: np.ndarray) -> tuple[float, float]:
    """Weighted ML (mu, sigma) of ln d; sigma corrected by n_eff / (n_eff - 1), n_eff = (sum w)^2 / sum w^2."""
    ln = np.log(d)
    w = w / w.sum()
    mu = float(np.sum(w * ln))
    n_eff = 1.0 / float(np.sum(w * w))
    var = float(np.sum(w * (ln - mu) ** 2))
    var *= n_eff / (n_eff - 1) if n_eff > 1 else 1.0
    return mu, math.sqrt(var)


def analyse_grain_map(gm: GrainMap, *, edge_rule: str = VoronoiSettings.edge_rule,
                      bootstrap: int = VoronoiSettings.bootstrap_samples,
                      seed: int = 0, reference_pct: dict | None = None, tolerance_pct: float = VoronoiSettings.composition_tolerance_pct,
                      truth: dict | None = None) -> tuple[dict, dict]:
    """Composition, grain counts and lognormal equivalent-diameter fits per mineral.

    Parameters
    ----------
    gm : GrainMap
    edge_rule : str
        One of :data:`EDGE_RULES`; the rule whose fit is reported as ``lognormal``.
    bootstrap : int
        Resamples for the CI (0: none).
    seed : int
        Seeds the bootstrap.
    reference_pct : dict, optional
        Composition to check against (Table A2 row, percent per mineral).
    tolerance_pct : float
        Allowed |measured - reference| in percentage points.
    truth : dict, optional
        Stand-in ground truth (``minerals.<name>.population`` / ``generating`` with mu, sigma):
        the result then holds the error of every edge rule against it.

    Returns
    -------
    summary : dict (JSON-ready; per mineral ``lognormal.mu/sigma`` in ln m for the VGBMs)
    crystals : dict of (n,) arrays: label, mineral (code), area_m2, equivalent_diameter_m,
        counted (edge rule), weight (1 / A_i in 1/m^2, 0 when not counted)
    """
    if edge_rule not in EDGE_RULES:
        raise ValueError(f"edge rule {edge_rule!r}; expected one of {EDGE_RULES}")
    n = gm.mineral.size
    de = np.sqrt(4 * gm.area_m2 / math.pi)  # equation A1
    counted, positions = edge_rule_terms(gm.labels, n)
    counted &= positions > 0
    weight = np.zeros(n)
    weight[counted] = 1.0 / (positions[counted] * gm.pixel_size_m**2)
    total = float(gm.area_m2.sum())
    rng = np.random.default_rng(seed)
    minerals, comp = {}, {}
    for code, name in NAMES.items():
        sel = gm.mineral == code
        comp[name] = 100.0 * float(gm.area_m2[sel].sum()) / total  # equation A2
        entry: dict = {"n_grains": int(sel.sum()), "n_counted": int((sel & counted).sum()),
                       "composition_pct": comp[name]}
        rules = {}
        for rule in EDGE_RULES:
            pick = sel & (de > 0) if rule == "all" else sel & counted
            if pick.sum() < 3:
                continue
            w = weight[pick] if rule == "miles_lantuejoul" else np.ones(int(pick.sum()))
            mu, sigma = weighted_lognormal(de[pick], w)
            rules[rule] = {"n": int(pick.sum()), "mu": mu, "sigma": sigma}
        entry["by_edge_rule"] = rules
        if edge_rule in rules:
            pick = sel & (de > 0) if edge_rule == "all" else sel & counted
            d = de[pick]
            w = weight[pick] if edge_rule == "miles_lantuejoul" else np.ones(d.size)
            mu, sigma = rules[edge_rule]["mu"], rules[edge_rule]["sigma"]
            fit = {"mu": mu, "sigma": sigma, "median_mm": 1e3 * math.exp(mu), "edge_rule": edge_rule}
            if bootstrap > 0:
                boot = np.empty((bootstrap, 2))
                for b in range(bootstrap):
                    idx = rng.integers(0, d.size, d.size)
                    boot[b] = weighted_lognormal(d[idx], w[idx])
                fit["mu_ci95"] = np.percentile(boot[:, 0], [2.5, 97.5]).tolist()
                fit["sigma_ci95"] = np.percentile(boot[:, 1], [2.5, 97.5]).tolist()
                fit["bootstrap_samples"] = int(bootstrap)
            entry["lognormal"] = fit
        minerals[name] = entry
    summary: dict = {"source": gm.source, "pixel_size_m": gm.pixel_size_m, "raster_shape": list(gm.labels.shape),
                     "n_grains": int(n), "n_counted": int(counted.sum()), "edge_rule": edge_rule,
                     "composition_pct": comp, "minerals": minerals, "seed": int(seed)}
    if reference_pct is not None:
        summary["table_a2_check"] = composition_check(comp, reference_pct, tolerance_pct)
    if truth is not None:
        summary["edge_rule_check"] = edge_rule_check(minerals, truth)
    crystals = {"label": np.arange(1, n + 1), "mineral": gm.mineral.astype(np.int8), "area_m2": gm.area_m2,
                "equivalent_diameter_m": de, "counted": counted, "weight": weight}
    return summary, crystals


def composition_check(measured_pct: dict, reference_pct: dict, tolerance_pct: float) -> dict:
    """Per mineral measured against reference percent; ``passed`` when every |difference| <= tolerance."""
    rows = {}
    for name in NAMES.values():
        ref = float(reference_pct.get(name, 0.0))
        rows[name] = {"measured_pct": float(measured_pct[name]), "reference_pct": ref,
                      "difference_pct": float(measured_pct[name]) - ref}
    worst = max(abs(r["difference_pct"]) for r in rows.values())
    return {"minerals": rows, "tolerance_pct": float(tolerance_pct), "max_abs_difference_pct": worst,
            "passed": bool(worst <= tolerance_pct)}


def edge_rule_check(minerals: dict, truth: dict) -> dict:
    """Error of each edge rule's (mu, sigma) against the stand-in's truth, per mineral.

    ``truth["minerals"][name]``: ``section_sample`` (the uncut crystals whose centroid lies in the
    section: what an ideal rule recovers from this section), else ``population``.
    """
    out = {}
    for name, entry in minerals.items():
        tm = truth.get("minerals", {}).get(name, {})
        ref = tm.get("section_sample") or tm.get("population")
        if not ref:
            continue
        out[name] = {rule: {"mu_error": r["mu"] - ref["mu"], "sigma_error": r["sigma"] - ref["sigma"]}
                     for rule, r in entry["by_edge_rule"].items()}
    summary = {}
    for rule in EDGE_RULES:
        errs = [(v[rule]["mu_error"], v[rule]["sigma_error"]) for v in out.values() if rule in v]
        if errs:
            e = np.abs(np.array(errs))
            summary[rule] = {"max_abs_mu_error": float(e[:, 0].max()), "max_abs_sigma_error": float(e[:, 1].max()),
                             "mean_abs_mu_error": float(e[:, 0].mean()),
                             "mean_abs_sigma_error": float(e[:, 1].mean())}
    return {"per_mineral": out, "summary": summary}


def summary_rows(section: str, summary: dict) -> list[dict]:
    """One table row per mineral of an analysis summary (units: mm, percent)."""
    rows = []
    check = summary.get("table_a2_check", {}).get("minerals", {})
    for name, e in summary["minerals"].items():
        fit = e.get("lognormal", {})
        row = {"section": section, "mineral": name, "n_grains": e["n_grains"], "n_counted": e["n_counted"],
               "composition_pct": round(e["composition_pct"], 3),
               "table_a2_pct": check.get(name, {}).get("reference_pct"),
               "difference_pct": (round(check[name]["difference_pct"], 3) if name in check else None),
               "ln_mu_m": fit.get("mu"), "ln_sigma": fit.get("sigma"), "median_de_mm": fit.get("median_mm")}
        for key in ("mu_ci95", "sigma_ci95"):
            ci = fit.get(key)
            row[f"{key}_low"], row[f"{key}_high"] = (ci if ci else (None, None))
        rows.append(row)
    return rows
