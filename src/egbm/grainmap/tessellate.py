"""Capacity-constrained power diagrams: cells whose areas follow drawn equivalent diameters.

Shared by the stand-in thin-section grain maps (:mod:`egbm.synth.grainmap`) and the VGBMs
(:mod:`egbm.specimen.vgbm`), so that both put the same law into their cells.

A power diagram (Laguerre tessellation) of seeds s_k with weights w_k gives x to
argmin_k |x - s_k|^2 - w_k. Lifting each seed to (s_k, sqrt(W - w_k)) with W = max w turns
that into a plain nearest-neighbour query of (x, 0) in 3-D, answered by a k-d tree.
"""

from __future__ import annotations

import numpy as np
from numba import njit
from scipy.spatial import cKDTree


def power_assign(points: np.ndarray, seeds: np.ndarray, weights: np.ndarray) -> np.ndarray:
    """Index of the power cell containing each point (exact; ties to either cell).

    A walk on the regular triangulation (:func:`power_neighbours`): each point starts in the
    previous point's cell and moves to the neighbour with the smallest power distance until no
    neighbour is smaller. A power cell is the intersection of the half-planes of its
    triangulation neighbours, so where the walk stops is the cell. On a raster (row order) a
    point is mostly found in its first cell: about 10x faster than the lifted k-d tree
    (:func:`power_assign_kdtree`), which remains the fallback for degenerate seed sets.

    Parameters
    ----------
    points : (N, 2) ndarray [m];  seeds : (K, 2) ndarray [m];  weights : (K,) ndarray [m^2]
    """
    points = np.ascontiguousarray(points, dtype=float)
    seeds = np.ascontiguousarray(seeds, dtype=float)
    weights = np.ascontiguousarray(weights, dtype=float)
    graph = power_neighbours(seeds, weights)
    if graph is None:
        return power_assign_kdtree(points, seeds, weights)
    ptr, nbr, start = graph
    return _walk_assign(points, seeds, weights, ptr, nbr, start)


def power_assign_kdtree(points: np.ndarray, seeds: np.ndarray, weights: np.ndarray) -> np.ndarray:
    """:func:`power_assign` by a k-d tree: each seed lifted to (s_k, sqrt(W - w_k)), W = max w,
    turns the power distance into a plain 3-D nearest-neighbour query of (x, 0)."""
    weights = np.asarray(weights, dtype=float)
    lift = np.sqrt(np.maximum(weights.max() - weights, 0.0))
    tree = cKDTree(np.column_stack([seeds, lift]))
    query = np.column_stack([points, np.zeros(points.shape[0])])
    return tree.query(query, workers=1)[1].astype(np.int64)


def power_neighbours(seeds: np.ndarray, weights: np.ndarray):
    """The regular triangulation of weighted seeds as a CSR neighbour graph.

    The lower convex hull of the lifted points (s_k, |s_k|^2 - w_k) (Qhull, on coordinates
    centred and scaled to a unit box) is the regular triangulation; seeds not on it have empty
    cells. Returns (ptr (K+1,), neighbours, a non-empty start seed), or None when the hull is
    degenerate (fewer than 4 seeds, all collinear...).
    """
    from scipy.spatial import ConvexHull, QhullError

    k = seeds.shape[0]
    if k < 4:
        return None
    centre = seeds.mean(axis=0)
    scale = float(np.ptp(seeds, axis=0).max()) or 1.0
    xy = (seeds - centre) / scale
    lifted = np.column_stack([xy, (xy**2).sum(axis=1) - weights / scale**2])
    try:
        hull = ConvexHull(lifted, qhull_options="Qt")
    except (QhullError, ValueError):
        return None
    lower = hull.simplices[hull.equations[:, 2] < 0]
    if lower.size == 0:
        return None
    a = lower[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2).astype(np.int64)
    key = np.unique(np.concatenate([a[:, 0] * k + a[:, 1], a[:, 1] * k + a[:, 0]]))
    src, dst = key // k, key % k  # sorted by source, then neighbour
    ptr = np.zeros(k + 1, np.int64)
    np.add.at(ptr, src + 1, 1)
    return np.cumsum(ptr), dst, int(lower[0, 0])


@njit(cache=True)
def _walk_assign(points, seeds, weights, ptr, nbr, start):
    n = points.shape[0]
    out = np.empty(n, np.int64)
    cur = start
    for p in range(n):
        x = points[p, 0]
        y = points[p, 1]
        dx = x - seeds[cur, 0]
        dy = y - seeds[cur, 1]
        best = dx * dx + dy * dy - weights[cur]
        while True:
            nxt = cur
            for q in range(ptr[cur], ptr[cur + 1]):
                j = nbr[q]
                dx = x - seeds[j, 0]
                dy = y - seeds[j, 1]
                d = dx * dx + dy * dy - weights[j]
                if d < best:
                    best = d
                    nxt = j
            if nxt == cur:
                break
            cur = nxt
        out[p] = cur
    return out


def standard_lognormal_draw(rng: np.random.Generator, mu: float, sigma: float, n: int) -> np.ndarray:
    """n diameters whose ln has sample mean ``mu`` and sample SD ``sigma`` exactly (n >= 2).

    Normal deviates standardised to mean 0 and SD 1 (ddof=1): a finite set of cells then carries
    the law's parameters themselves rather than a sample's, so a size check on a few dozen cells
    tests the construction and not the luck of the draw.
    """
    if n < 2:
        return np.exp(np.full(max(n, 0), float(mu)))
    z = rng.normal(size=n)
    z = (z - z.mean()) / z.std(ddof=1)
    return np.exp(mu + sigma * z)


def draw_diameters(rng: np.random.Generator, laws: dict[int, tuple[float, float]], shares: dict[int, float],
                   area: float, *, max_diameter: float) -> tuple[np.ndarray, np.ndarray]:
    """Equivalent diameters per mineral until their disc areas fill each mineral's share of ``area``.

    Parameters
    ----------
    laws : dict
        mineral code -> (mu, sigma) of ln(D / m).
    shares : dict
        mineral code -> area fraction (0-1).
    area : float
        Area to fill [m^2].
    max_diameter : float
        Cap on a drawn diameter [m].

    Returns
    -------
    diameters (K,) [m], minerals (K,) int8, shuffled together.
    """
    diam, mineral = [], []
    for code, share in shares.items():
        if share <= 0:
            continue
        mu, sigma = laws[code]
        mean_disc = np.pi / 4 * np.exp(2 * mu + 2 * sigma**2)  # E[pi D^2 / 4] of the lognormal
        n = max(2, int(round(share * area / mean_disc)))
        d = np.minimum(standard_lognormal_draw(rng, mu, sigma, n), max_diameter)
        diam.append(d)
        mineral.append(np.full(n, code, np.int8))
    diam, mineral = np.concatenate(diam), np.concatenate(mineral)
    order = rng.permutation(diam.size)
    return diam[order], mineral[order]


def capacity_diagram(points: np.ndarray, point_area: float, target_area: np.ndarray, seeds: np.ndarray, *,
                     border: np.ndarray | None = None, passes: int = 40, lloyd_passes: int = 25,
                     step: float = 0.5, start_weights: np.ndarray | None = None,
                     absorb: np.ndarray | None = None
                     ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Power diagram whose cells approach given areas (measured on a point raster).

    Each pass assigns the points, moves every seed to the centroid of its points (first
    ``lloyd_passes`` passes, for round cells) and raises or lowers its weight by the area it
    lacks or has in excess, divided by the area it gains per unit weight (pi/2 among equal cells).
    Cells holding a ``border`` point (the edge of the raster) keep their weight: the raster cuts
    them, so their measured area is not their own. A cell that its neighbours empty stays empty
    (restarting it inside a large neighbour, tried first, emptied others in cascades); with
    ``absorb`` its area goes to the absorbing cells.

    Parameters
    ----------
    points : (N, 2) ndarray [m]
        Pixel centres of the domain.
    point_area : float
        Area of one pixel [m^2].
    target_area : (K,) ndarray [m^2]
    seeds : (K, 2) ndarray [m]
        Start positions (changed copy returned).
    border : (N,) bool ndarray, optional
        Points on the domain's edge.
    absorb : (K,) bool ndarray, optional
        Cells whose targets are scaled together, each pass, so that all non-empty cells' targets
        sum to the domain's area (the others keep theirs exactly).

    Returns
    -------
    seeds (K, 2), weights (K,), cell_of (N,) int64.
    """
    seeds = np.array(seeds, dtype=float, copy=True)
    k = seeds.shape[0]
    domain_area = points.shape[0] * point_area
    target_area = np.asarray(target_area, dtype=float)
    weights = np.zeros(k) if start_weights is None else np.array(start_weights, dtype=float)
    # dA_k/dw_k = sum over edges of length / (2 seed distance) ~ pi r_k / (r_k + r_neighbour): pi / 2
    # among equal cells, less for a small cell among large ones (which would otherwise lag)
    r_cell = np.sqrt(np.maximum(target_area, 0) / np.pi)
    # (clipped at half of pi/2: larger steps for the smallest cells made them oscillate and vanish)
    slope = np.clip(np.pi * r_cell / (r_cell + r_cell.mean()), np.pi / 4, np.pi / 2)
    for it in range(passes):
        cell_of = power_assign(points, seeds, weights)
        count = np.bincount(cell_of, minlength=k).astype(float)
        area = count * point_area
        has = count > 0
        if it < lloyd_passes:
            cx = np.bincount(cell_of, weights=points[:, 0], minlength=k)
            cy = np.bincount(cell_of, weights=points[:, 1], minlength=k)
            seeds[has] = np.column_stack([cx[has] / count[has], cy[has] / count[has]])
        free = np.ones(k, bool)
        if border is not None:
            free[np.unique(cell_of[border])] = False
        if absorb is not None:
            # the absorbing cells take whatever area the others leave, so the fixed targets stay
            # consistent with the domain (else every cell grows or shrinks by the same factor)
            target_area = target_area.copy()
            fixed = has & ~absorb
            spare = domain_area - target_area[fixed].sum()
            flexible = has & absorb
            if spare > 0 and target_area[flexible].sum() > 0:
                target_area[flexible] *= spare / target_area[flexible].sum()
        weights[free] += step * (target_area[free] - area[free]) / slope[free]
    cell_of = power_assign(points, seeds, weights)
    return seeds, weights, cell_of


def raster_points(x0: float, x1: float, y0: float, y1: float, pixel: float) -> tuple[np.ndarray, tuple[int, int]]:
    """Pixel centres of the box [x0, x1] x [y0, y1] at pixel size ``pixel`` [m], row-major from y0.

    Returns the (H * W, 2) points and the raster shape (H, W).
    """
    nx = max(1, int(round((x1 - x0) / pixel)))
    ny = max(1, int(round((y1 - y0) / pixel)))
    xs = x0 + (np.arange(nx) + 0.5) * pixel
    ys = y0 + (np.arange(ny) + 0.5) * pixel
    gx, gy = np.meshgrid(xs, ys)
    return np.column_stack([gx.ravel(), gy.ravel()]), (ny, nx)


def border_mask(shape: tuple[int, int]) -> np.ndarray:
    """Flat mask of the pixels on the edge of a raster of ``shape``."""
    m = np.zeros(shape, bool)
    m[0, :] = m[-1, :] = m[:, 0] = m[:, -1] = True
    return m.ravel()
