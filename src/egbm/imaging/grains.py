"""Grains (connected regions of one mineral) and their statistics (paper Appendix A3)."""

from __future__ import annotations

import math

import numpy as np
from scipy import stats
from skimage.measure import label as connected_components

from egbm.imaging.enhance import CONNECTIVITY
from egbm.minerals import NAMES, OUTSIDE


def label_grains(labels: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Number the grains: each edge-connected region of one mineral is one grain.

    Parameters
    ----------
    labels : (H, W) uint8 ndarray
        Mineral codes 1..4.

    Returns
    -------
    grains : (H, W) int32 ndarray
        Grain id per pixel, 1..n, numbered in raster order of each grain's first pixel.
    grain_mineral : (n + 1,) uint8 ndarray
        Mineral code of each grain id (index 0 unused, 0).
    """
    grains = connected_components(labels, connectivity=CONNECTIVITY, background=OUTSIDE).astype(np.int32)
    return grains, grain_minerals(grains, labels)


def split_by_colour(labels: np.ndarray, lab: np.ndarray, delta_e: float) -> tuple[np.ndarray, np.ndarray]:
    """Grains that also split one mineral where its colour jumps (touching crystals of one mineral).

    Two edge-neighbouring pixels belong to the same grain when they carry the same mineral code
    and their colours differ by less than ``delta_e`` (CIE76 Delta E on ``lab``); grains are the
    connected components of that relation. With ``delta_e = inf`` this equals
    :func:`label_grains`.

    Parameters
    ----------
    labels : (H, W) uint8 ndarray
        Mineral codes.
    lab : (H, W, 3) float ndarray
        L*a*b* used for the colour test (e.g. the median-filtered channels).
    delta_e : float
        Colour jump (Delta E units) that separates two grains; > 0.

    Returns
    -------
    grains, grain_mineral
        As :func:`label_grains`, ids in raster order of each grain's first pixel.
    """
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components as graph_components

    if not delta_e > 0:
        raise ValueError(f"split colour difference: {delta_e!r}; expected a number > 0 (Delta E)")
    h, w = labels.shape
    index = np.arange(h * w, dtype=np.int64).reshape(h, w)
    lab = np.asarray(lab, dtype=np.float32)
    src, dst = [], []
    for sl_a, sl_b in (((slice(None), slice(None, -1)), (slice(None), slice(1, None))),
                       ((slice(None, -1), slice(None)), (slice(1, None), slice(None)))):
        same = labels[sl_a] == labels[sl_b]
        close = np.sum((lab[sl_a] - lab[sl_b]) ** 2, axis=-1) < delta_e**2
        link = same & close
        src.append(index[sl_a][link])
        dst.append(index[sl_b][link])
    src, dst = np.concatenate(src), np.concatenate(dst)
    graph = coo_matrix((np.ones(src.size, dtype=np.int8), (src, dst)), shape=(h * w, h * w))
    _, comp = graph_components(graph, directed=False)
    # renumber in raster order of first appearance so ids do not depend on the graph library
    _, first = np.unique(comp, return_index=True)
    order = np.argsort(first)
    rank = np.empty_like(order)
    rank[order] = np.arange(order.size)
    grains = (rank[comp] + 1).reshape(h, w).astype(np.int32)
    return grains, grain_minerals(grains, labels)


def merge_small_grains(grains: np.ndarray, labels: np.ndarray, min_area_px: int, *, max_passes: int = 50
                       ) -> tuple[np.ndarray, np.ndarray]:
    """Merge every grain smaller than ``min_area_px`` into the neighbouring grain it shares the
    most pixel edges with (taking that grain's mineral), counting only neighbours that are not
    small themselves; repeated until no small grain with a large neighbour is left.

    Returns
    -------
    grains, labels
        Renumbered grain ids (1..n, raster order) and the updated mineral codes.
    """
    grains = np.asarray(grains)
    labels = np.array(labels, dtype=np.uint8, copy=True)
    if min_area_px <= 1:
        return grains, labels
    from egbm.imaging.enhance import neighbour_pairs

    for _ in range(max_passes):
        n = int(grains.max())
        area = np.bincount(grains.ravel(), minlength=n + 1)
        small = area < min_area_px
        small[0] = False
        if not small.any():
            break
        src, dst = neighbour_pairs(grains)
        keep = small[src] & ~small[dst] & (dst > 0)
        if not keep.any():
            break
        pair = src[keep].astype(np.int64) * (n + 1) + dst[keep]
        uniq, count = np.unique(pair, return_counts=True)
        a, b = uniq // (n + 1), uniq % (n + 1)
        # for each small grain the neighbour with the largest count (ties: lowest id)
        order = np.lexsort((b, -count, a))
        a, b = a[order], b[order]
        first = np.ones(a.size, dtype=bool)
        first[1:] = a[1:] != a[:-1]
        target = np.arange(n + 1)
        target[a[first]] = b[first]
        mineral = grain_minerals(grains, labels)
        grains = target[grains]
        labels = mineral[grains].astype(np.uint8)
    _, first_pixel, inverse = np.unique(grains.ravel(), return_index=True, return_inverse=True)
    rank = np.empty(first_pixel.size, dtype=np.int64)
    rank[np.argsort(first_pixel)] = np.arange(first_pixel.size)
    grains = (rank[inverse.ravel()] + 1).reshape(grains.shape).astype(np.int32)
    return grains, labels


def grain_minerals(grains: np.ndarray, labels: np.ndarray) -> np.ndarray:
    """Mineral code per grain id (index 0: 0)."""
    mineral = np.zeros(int(grains.max()) + 1, dtype=np.uint8)
    mineral[grains.ravel()] = labels.ravel()
    mineral[0] = OUTSIDE
    return mineral


def grain_table(grains: np.ndarray, grain_mineral: np.ndarray, pixel_size_m: float) -> dict[str, np.ndarray]:
    """Per-grain area, equivalent diameter (equation A1) and centroid.

    Parameters
    ----------
    grains : (H, W) int32 ndarray
        Grain ids 1..n.
    grain_mineral : (n + 1,) uint8 ndarray
    pixel_size_m : float
        Side of a pixel in metres.

    Returns
    -------
    dict of (n,) ndarrays
        ``grain_id``, ``mineral`` (code), ``area_px``, ``area_m2``, ``equivalent_diameter_m``
        (``sqrt(4 A / pi)``), ``centroid_x_px``, ``centroid_y_px`` (pixel coordinates, x = column,
        y = row, pixel centres at +0.5).
    """
    n = int(grains.max())
    flat = grains.ravel()
    area = np.bincount(flat, minlength=n + 1)[1:].astype(np.int64)
    rows, cols = np.indices(grains.shape)
    sum_x = np.bincount(flat, weights=cols.ravel() + 0.5, minlength=n + 1)[1:]
    sum_y = np.bincount(flat, weights=rows.ravel() + 0.5, minlength=n + 1)[1:]
    area_m2 = area * pixel_size_m**2
    with np.errstate(invalid="ignore", divide="ignore"):
        cx, cy = sum_x / area, sum_y / area
    return {"grain_id": np.arange(1, n + 1, dtype=np.int32), "mineral": grain_mineral[1:].copy(),
            "area_px": area, "area_m2": area_m2, "equivalent_diameter_m": np.sqrt(4 * area_m2 / math.pi),
            "centroid_x_px": cx, "centroid_y_px": cy}


def composition(labels: np.ndarray) -> dict[str, float]:
    """Mineral composition (equation A2): area of each mineral over the area of all minerals.

    Returns
    -------
    dict
        mineral name -> fraction (0-1), every mineral of :data:`egbm.minerals.NAMES` present.
    """
    counts = np.bincount(labels.ravel(), minlength=max(NAMES) + 1)
    total = counts[list(NAMES)].sum()
    return {name: (float(counts[code]) / total if total else 0.0) for code, name in NAMES.items()}


def _fit_summary(dist, params, data) -> dict:
    loglik = float(np.sum(dist.logpdf(data, *params)))
    ks = stats.kstest(data, dist.cdf, args=params)
    return {"params": [float(p) for p in params], "loglik": loglik, "aic": 2 * len(params) - 2 * loglik,
            "ks_statistic": float(ks.statistic), "ks_pvalue": float(ks.pvalue)}


def size_statistics(table: dict[str, np.ndarray]) -> dict[str, dict]:
    """Equivalent-diameter statistics and distribution fits per mineral (Figure A2).

    Fits by maximum likelihood with location fixed at 0: lognormal (reported as ``mu`` and
    ``sigma`` of ln D in ln metres), gamma and Weibull, each with log-likelihood, AIC and the
    Kolmogorov-Smirnov statistic. Minerals with fewer than 3 grains get counts only.

    Parameters
    ----------
    table : dict
        Output of :func:`grain_table`.

    Returns
    -------
    dict
        mineral name (and ``"all"``) -> statistics in metres.
    """
    out = {}
    groups = {name: table["mineral"] == code for code, name in NAMES.items()}
    groups["all"] = np.ones(table["mineral"].shape, dtype=bool)
    for name, sel in groups.items():
        d = table["equivalent_diameter_m"][sel]
        entry: dict = {"n_grains": int(d.size)}
        if d.size:
            entry.update({"mean_m": float(d.mean()), "median_m": float(np.median(d)),
                          "std_m": float(d.std(ddof=1)) if d.size > 1 else 0.0,
                          "min_m": float(d.min()), "max_m": float(d.max()),
                          "area_weighted_mean_m": float(np.average(d, weights=d**2))})
        if d.size >= 3 and np.ptp(d) > 0:
            fits = {}
            shape, _, scale = stats.lognorm.fit(d, floc=0)
            fits["lognormal"] = _fit_summary(stats.lognorm, (shape, 0.0, scale), d)
            fits["lognormal"].update({"mu_ln_m": math.log(scale), "sigma_ln": float(shape)})
            a, _, scale_g = stats.gamma.fit(d, floc=0)
            fits["gamma"] = _fit_summary(stats.gamma, (a, 0.0, scale_g), d)
            c, _, scale_w = stats.weibull_min.fit(d, floc=0)
            fits["weibull"] = _fit_summary(stats.weibull_min, (c, 0.0, scale_w), d)
            entry["fits"] = fits
            entry["best_fit"] = min(fits, key=lambda k: fits[k]["aic"])
        out[name] = entry
    return out
