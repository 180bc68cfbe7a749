"""Grain polygons forming an exact partition of the image, and grain-boundary segments
(paper section 2.4, "optimise paths").

Coordinates are pixel coordinates: x = column, y = row, pixel (r, c) covers
[c, c + 1] x [r, r + 1], so the image domain is [0, W] x [0, H].
"""

from __future__ import annotations

import numpy as np
import shapely


def _runs(key: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Maximal runs of equal non-negative ``key`` along the last axis of a 2-D array.

    Returns (line index, start, stop) with stop exclusive."""
    rows, cols = key.shape
    padded = np.full((rows, cols + 1), -1, dtype=key.dtype)
    padded[:, :cols] = key
    prev = np.concatenate([np.full((rows, 1), -1, dtype=key.dtype), padded[:, :-1]], axis=1)
    start_mask = (padded != prev) & (padded >= 0)
    end_mask = (padded != prev) & (prev >= 0)
    line_s, start = np.nonzero(start_mask)
    _, stop = np.nonzero(end_mask)
    return line_s, start, stop


def boundary_runs(grains: np.ndarray) -> dict[str, np.ndarray]:
    """Straight runs of pixel edges with a constant pair of grains on their two sides.

    Parameters
    ----------
    grains : (H, W) integer ndarray
        Grain ids >= 1 (0 is reserved for outside the image).

    Returns
    -------
    dict of (M,) ndarrays
        ``x1, y1, x2, y2`` (pixel-corner coordinates) and ``grain_a, grain_b``: the grains on the
        two sides (0 outside the image). For horizontal runs ``grain_a`` is above, for vertical
        runs it is left.
    """
    grains = np.asarray(grains, dtype=np.int64)
    h, w = grains.shape
    n1 = int(grains.max()) + 1
    padded = np.zeros((h + 2, w + 2), dtype=np.int64)
    padded[1:-1, 1:-1] = grains
    above, below = padded[:-1, 1:-1], padded[1:, 1:-1]  # (H+1, W): edge at y=i between x=j, j+1
    key_h = np.where(above != below, above * n1 + below, -1)
    yi, xs, xe = _runs(key_h)
    left, right = padded[1:-1, :-1], padded[1:-1, 1:]  # (H, W+1): edge at x=j between y=i, i+1
    key_v = np.where(left != right, left * n1 + right, -1).T
    xj, ys, ye = _runs(key_v)
    kh, kv = key_h[yi, xs], key_v[xj, ys]
    return {
        "x1": np.concatenate([xs, xj]).astype(np.float64), "y1": np.concatenate([yi, ys]).astype(np.float64),
        "x2": np.concatenate([xe, xj]).astype(np.float64), "y2": np.concatenate([yi, ye]).astype(np.float64),
        "grain_a": np.concatenate([kh // n1, kv // n1]), "grain_b": np.concatenate([kh % n1, kv % n1]),
    }


def pixel_polygons(grains: np.ndarray) -> np.ndarray:
    """The exact outline of every grain along pixel edges.

    Parameters
    ----------
    grains : (H, W) integer ndarray
        Grain ids 1..n, each id one edge-connected region.

    Returns
    -------
    (n,) ndarray of shapely Polygons
        Element k is grain k + 1; holes where other grains lie inside it.
    """
    runs = boundary_runs(grains)
    n = int(np.max(grains))
    segments = shapely.linestrings(
        np.stack([np.stack([runs["x1"], runs["y1"]], -1), np.stack([runs["x2"], runs["y2"]], -1)], 1))
    owner = np.concatenate([runs["grain_a"], runs["grain_b"]])
    lines = np.concatenate([segments, segments])
    keep = owner > 0
    owner, lines = owner[keep], lines[keep]
    order = np.argsort(owner, kind="stable")
    owner, lines = owner[order], lines[order]
    present, index = np.unique(owner, return_inverse=True)
    if present.size != n or present[0] != 1:
        raise ValueError(f"grain ids must be 1..{n} with every id present")
    multis = shapely.multilinestrings(lines, indices=index)
    polygons = shapely.build_area(multis)
    bad = ~np.isin(shapely.get_type_id(polygons), [3])  # 3: Polygon
    if bad.any():
        first = int(np.nonzero(bad)[0][0]) + 1
        raise ValueError(f"grain {first} is not one edge-connected region; relabel the grains first")
    return polygons


def simplify_coverage(polygons: np.ndarray, tolerance_px: float) -> np.ndarray:
    """Simplify shared edges once each, keeping the image border and junctions fixed.

    Uses GEOS coverage simplification (Visvalingam-Whyatt on each edge between junctions), so
    neighbouring polygons keep identical shared edges and the result stays a valid coverage.

    Parameters
    ----------
    polygons : (n,) ndarray of shapely Polygons
        A valid coverage (e.g. from :func:`pixel_polygons`).
    tolerance_px : float
        Roughly the square root of the largest triangle area removed, in pixels (0: none).

    Returns
    -------
    (n,) ndarray of shapely Polygons
    """
    if tolerance_px < 0:
        raise ValueError(f"simplify tolerance: {tolerance_px}; expected >= 0 px")
    if tolerance_px == 0:
        return polygons.copy()
    return shapely.coverage_simplify(polygons, tolerance_px, simplify_boundary=False)


def check_coverage(polygons: np.ndarray, shape: tuple[int, int], *, rel_tol: float = 1e-9) -> None:
    """Raise ValueError unless ``polygons`` tile the image domain ``[0, W] x [0, H]`` exactly.

    Checks that every polygon is valid, that GEOS finds no invalid coverage edge (overlaps or
    mismatched shared edges) and that the polygon areas add up to the domain area (no gaps).
    """
    h, w = shape
    if not np.all(shapely.is_valid(polygons)):
        bad = int(np.nonzero(~shapely.is_valid(polygons))[0][0]) + 1
        raise ValueError(f"fabric: grain polygon {bad} is invalid: {shapely.is_valid_reason(polygons[bad - 1])}")
    if not shapely.coverage_is_valid(polygons):
        raise ValueError("fabric: grain polygons overlap or have mismatched shared edges")
    total = float(np.sum(shapely.area(polygons)))
    if abs(total - h * w) > rel_tol * h * w:
        raise ValueError(f"fabric: polygon areas sum to {total} px^2, image domain is {h * w} px^2")


def boundary_segments(polygons: np.ndarray, grain_ids: np.ndarray, grain_mineral: np.ndarray
                      ) -> dict[str, np.ndarray]:
    """Straight grain-boundary segments of a coverage, each with the grains on both sides.

    Parameters
    ----------
    polygons : (n,) ndarray of shapely Polygons
        Valid coverage in pixel coordinates.
    grain_ids : (n,) integer ndarray
        Grain id of each polygon.
    grain_mineral : (max id + 1,) uint8 ndarray
        Mineral code per grain id.

    Returns
    -------
    dict of (M,) ndarrays
        ``x1, y1, x2, y2`` (px), ``grain_left, grain_right`` (lower id first), ``mineral_left,
        mineral_right`` (codes), ``length_px`` and ``angle_deg``: direction in [0, 180) degrees
        counter-clockwise from +x as seen in the image (y axis pointing up on screen).
        Only interior segments are listed (those on the image border have one side only).
    """
    rings, ring_owner = shapely.get_rings(polygons, return_index=True)
    coords, ring_index = shapely.get_coordinates(rings, return_index=True)
    same_ring = ring_index[1:] == ring_index[:-1]
    p, q = coords[:-1][same_ring], coords[1:][same_ring]
    owner = np.asarray(grain_ids)[ring_owner[ring_index[:-1][same_ring]]]
    swap = (p[:, 0] > q[:, 0]) | ((p[:, 0] == q[:, 0]) & (p[:, 1] > q[:, 1]))
    a = np.where(swap[:, None], q, p)
    b = np.where(swap[:, None], p, q)
    keys = np.round(np.concatenate([a, b], axis=1), 9)
    uniq, inverse, counts = np.unique(keys, axis=0, return_inverse=True, return_counts=True)
    inverse = inverse.ravel()
    if np.any(counts > 2):
        raise ValueError("fabric: a boundary segment is shared by more than two grains")
    order = np.argsort(inverse, kind="stable")
    inv_sorted, own_sorted = inverse[order], owner[order]
    first = np.ones(inv_sorted.size, dtype=bool)
    first[1:] = inv_sorted[1:] != inv_sorted[:-1]
    starts = np.nonzero(first)[0]
    shared = counts[inv_sorted[starts]] == 2
    seg = uniq[inv_sorted[starts[shared]]]
    g1, g2 = own_sorted[starts[shared]], own_sorted[starts[shared] + 1]
    left, right = np.minimum(g1, g2), np.maximum(g1, g2)
    dx, dy = seg[:, 2] - seg[:, 0], seg[:, 3] - seg[:, 1]
    angle = np.degrees(np.arctan2(-dy, dx)) % 180.0
    return {"x1": seg[:, 0], "y1": seg[:, 1], "x2": seg[:, 2], "y2": seg[:, 3],
            "grain_left": left.astype(np.int32), "grain_right": right.astype(np.int32),
            "mineral_left": grain_mineral[left], "mineral_right": grain_mineral[right],
            "length_px": np.hypot(dx, dy), "angle_deg": np.where(np.isclose(angle, 180.0), 0.0, angle)}
