"""Voronoi (power-diagram) grain structure for the VGBMs (paper Appendix A3, Table A2).

Grains are cells of a power diagram (Laguerre tessellation) of seeds s_k with weights w_k: a
point x belongs to argmin_k |x - s_k|^2 - w_k. The boundary between two cells is a straight
line perpendicular to s_l - s_k, which gives every smooth joint its normal exactly.

1. Per mineral, equivalent diameters are drawn from its lognormal law until their disc areas
   reach the mineral's share of the specimen's bounding box; seeds are uniform, w_k = (D_k/2)^2.
2. A few Lloyd-type passes move each seed to the centroid of its particles and update w_k so
   that each cell's particle area approaches pi D_k^2 / 4 (capacity-constrained diagram).
3. Composition repair: the weights of every cell of a mineral are shifted together until the
   particle-area composition is within the tolerance of the target; if the continuous shift
   stalls, whole cells change mineral greedily.
"""

from __future__ import annotations

import numpy as np

from egbm.minerals import NAMES, code_of


def power_assign(points: np.ndarray, seeds: np.ndarray, weights: np.ndarray, *, chunk: int = 4096) -> np.ndarray:
    """Index of the power cell containing each point (brute force in chunks)."""
    out = np.empty(points.shape[0], np.int64)
    s2 = np.einsum("ij,ij->i", seeds, seeds) - weights
    for a in range(0, points.shape[0], chunk):
        p = points[a:a + chunk]
        d = s2[None, :] - 2 * p @ seeds.T
        out[a:a + chunk] = np.argmin(d, axis=1)
    return out


def _composition(cell_of, cell_mineral, area):
    comp = np.bincount(cell_mineral[cell_of], weights=area, minlength=5)[1:5]
    return 100 * comp / comp.sum()


def voronoi_grains(*, pos: np.ndarray, radius: np.ndarray, geometry: dict, composition: dict,
                   grain_size_stats: dict, seed: int, tolerance_pct: float = 0.5,
                   lloyd_passes: int = 8, max_repair: int = 200) -> dict:
    """Grain and mineral of every particle from a power diagram matching a composition.

    Parameters
    ----------
    pos : (N, 2) ndarray [m];  radius : (N,) ndarray [m]
    geometry : dict
        SCB geometry (``radius_m``).
    composition : dict
        Target percent per mineral name (Table A2), summing to about 100.
    grain_size_stats : dict
        Per mineral name: ``{"mu": ..., "sigma": ...}`` of ln(equivalent diameter / m).
    seed : int
    tolerance_pct : float
        Accepted deviation of each mineral's particle-area percentage (percentage points).

    Returns
    -------
    dict with ``mineral`` (N,) int8, ``grain`` (N,) int32, ``seeds`` (K, 2), ``weights`` (K,),
    ``cell_mineral`` (K,), ``report`` (target vs achieved composition and grain sizes).
    """
    rng = np.random.default_rng(seed)
    target = np.zeros(4)
    for name, pct in composition.items():
        target[code_of(name, where="composition") - 1] = float(pct)
    if abs(target.sum() - 100) > 1.0:
        raise ValueError(f"composition {composition}: percentages sum to {target.sum():.2f}; expected 100")
    target = 100 * target / target.sum()
    r = geometry["radius_m"]
    box_area = 2 * r * r
    diam, cell_min = [], []
    for code in range(1, 5):
        if target[code - 1] <= 0:
            continue
        name = NAMES[code]
        if name not in grain_size_stats:
            raise ValueError(f"grain_size_stats: no entry for {name!r} (needed by composition {composition})")
        st = grain_size_stats[name]
        want = target[code - 1] / 100 * box_area
        got = []
        acc = 0.0
        while acc < want:
            d = float(np.exp(rng.normal(float(st["mu"]), float(st["sigma"]))))
            d = min(d, r)
            got.append(d)
            acc += np.pi * d * d / 4
        diam.extend(got)
        cell_min.extend([code] * len(got))
    diam = np.asarray(diam)
    cell_mineral = np.asarray(cell_min, np.int8)
    order = rng.permutation(diam.size)
    diam, cell_mineral = diam[order], cell_mineral[order]
    k = diam.size
    seeds = np.column_stack([rng.uniform(-r, r, k), rng.uniform(0, r, k)])
    weights = (diam / 2) ** 2
    area = np.pi * radius**2
    solid = area.sum() / (np.pi * r * r / 2)
    target_cell = np.pi * diam**2 / 4 * solid  # particle area a cell of diameter D should hold
    for _ in range(lloyd_passes):
        cell_of = power_assign(pos, seeds, weights)
        a = np.bincount(cell_of, weights=area, minlength=k)
        has = a > 0
        cx = np.bincount(cell_of, weights=area * pos[:, 0], minlength=k)
        cy = np.bincount(cell_of, weights=area * pos[:, 1], minlength=k)
        seeds[has] = np.column_stack([cx[has] / a[has], cy[has] / a[has]])
        # cells inside the specimen approach their capacity; cells cut by the outline keep theirs
        weights[has] += 0.5 * (target_cell[has] - a[has]) / (np.pi * solid)
    cell_of = power_assign(pos, seeds, weights)
    comp = _composition(cell_of, cell_mineral, area)
    scale = np.mean(weights)
    repairs = 0
    for repairs in range(1, max_repair + 1):
        err = target - comp
        if np.all(np.abs(err) <= 0.5 * tolerance_pct):
            break
        if repairs % 4 == 0:
            _greedy_flip(cell_of, cell_mineral, area, target)
        else:
            for code in range(1, 5):
                weights[cell_mineral == code] += 0.5 * scale * err[code - 1] / 100.0 * 4
        cell_of = power_assign(pos, seeds, weights)
        comp = _composition(cell_of, cell_mineral, area)
    if not np.all(np.abs(target - comp) <= tolerance_pct):
        raise ValueError(f"voronoi_grains: composition {np.round(comp, 2).tolist()} % not within "
                         f"{tolerance_pct} points of {np.round(target, 2).tolist()} % after {max_repair} "
                         "repairs; use smaller grains or more particles")
    # relabel grains 0..G-1 over occupied cells
    used, grain = np.unique(cell_of, return_inverse=True)
    mineral = cell_mineral[cell_of]
    cell_area = np.bincount(grain, weights=area) / solid
    de = np.sqrt(4 * cell_area / np.pi)
    sizes = {}
    for code in range(1, 5):
        sel = cell_mineral[used] == code
        if np.any(sel):
            ln = np.log(de[sel])
            name = NAMES[code]
            sizes[name] = {"n_grains": int(sel.sum()), "achieved_mu": float(ln.mean()),
                           "achieved_sigma": float(ln.std(ddof=1)) if sel.sum() > 1 else 0.0,
                           "target_mu": float(grain_size_stats[name]["mu"]),
                           "target_sigma": float(grain_size_stats[name]["sigma"])}
    report = {"target_pct": {NAMES[c]: float(target[c - 1]) for c in range(1, 5)},
              "achieved_pct": {NAMES[c]: float(comp[c - 1]) for c in range(1, 5)},
              "tolerance_pct": float(tolerance_pct), "n_grains": int(used.size),
              "repair_iterations": int(repairs), "grain_sizes": sizes,
              "note": "equivalent diameters measured on particle areas / solid fraction; cells cut "
                      "by the specimen outline are smaller than drawn"}
    return {"mineral": mineral.astype(np.int8), "grain": grain.astype(np.int32),
            "seeds": seeds[used], "weights": weights[used], "cell_mineral": cell_mineral[used],
            "report": report}


def _greedy_flip(cell_of, cell_mineral, area, target):
    """Give one cell of the most over-represented mineral to the most under-represented one."""
    a_cell = np.bincount(cell_of, weights=area, minlength=cell_mineral.size)
    total = area.sum()
    comp = 100 * np.bincount(cell_mineral, weights=a_cell, minlength=5)[1:5] / total
    err = comp - target
    over, under = int(np.argmax(err)) + 1, int(np.argmin(err)) + 1
    need = min(err[over - 1], -err[under - 1]) / 100 * total
    cand = np.flatnonzero((cell_mineral == over) & (a_cell > 0))
    if cand.size == 0:
        return
    best = cand[np.argmin(np.abs(a_cell[cand] - need))]
    if a_cell[best] < 2 * need:
        cell_mineral[best] = under


def power_normals(seeds: np.ndarray, cell_i: np.ndarray, cell_j: np.ndarray, xi: np.ndarray,
                  xj: np.ndarray) -> np.ndarray:
    """Unit normals of the power-diagram edges between cells (oriented along xj - xi)."""
    d = seeds[cell_j] - seeds[cell_i]
    n = d / np.linalg.norm(d, axis=1)[:, None]
    flip = np.einsum("ij,ij->i", n, xj - xi) < 0
    n[flip] *= -1
    return n


def grain_size_stats_from_summary(data: dict, *, where: str = "summary.json") -> dict:
    """Per-mineral lognormal (mu, sigma of ln D_e / m) from the imaging ``summary.json``.

    Accepts the imaging stage's ``size_statistics.<mineral>.fits.lognormal.mu_ln_m/sigma_ln``
    and, for hand-written inputs, ``{mineral: {"mu": ..., "sigma": ...}}`` (optionally under
    ``minerals`` or ``equivalent_diameter.lognormal``). Entries that are not minerals
    (e.g. ``"all"``) and minerals without a lognormal fit are skipped.
    """
    block = data.get("size_statistics", data.get("minerals", data))
    if not isinstance(block, dict):
        raise ValueError(f"{where}: expected an object of per-mineral grain-size statistics")
    out = {}
    for name, entry in block.items():
        try:
            key = NAMES[code_of(name, where=where)]
        except ValueError:
            continue
        for path in (("fits", "lognormal"), ("equivalent_diameter", "lognormal"), ("lognormal",), ()):
            node = entry
            for p in path:
                node = node.get(p, {}) if isinstance(node, dict) else {}
            if not isinstance(node, dict):
                continue
            mu = node.get("mu_ln_m", node.get("mu"))
            sigma = node.get("sigma_ln", node.get("sigma"))
            if mu is not None and sigma is not None:
                out[key] = {"mu": float(mu), "sigma": float(sigma)}
                break
    if not out:
        raise ValueError(f"{where}: no per-mineral lognormal equivalent-diameter statistics found "
                         "(expected size_statistics.<mineral>.fits.lognormal.mu_ln_m / sigma_ln)")
    return out
