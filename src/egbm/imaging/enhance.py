"""Image enhancement after segmentation (paper section 2.3): speck removal, grey levels."""

from __future__ import annotations

import numpy as np
from skimage.measure import label as connected_components

from egbm.minerals import BIOTITE, KFELDSPAR, OUTSIDE, PLAGIOCLASE, QUARTZ

#: one grey level per mineral in the enhanced grayscale image (dark to light like the minerals)
GREY_LEVELS: dict[int, int] = {OUTSIDE: 0, BIOTITE: 30, QUARTZ: 110, KFELDSPAR: 185, PLAGIOCLASE: 240}

#: pixel connectivity of a grain (1: edge neighbours only, see docs/decisions/imaging.md)
CONNECTIVITY = 1


def neighbour_pairs(ids: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """All edge-adjacent pixel pairs (both orders) whose ids differ.

    Parameters
    ----------
    ids : (H, W) integer ndarray

    Returns
    -------
    src, dst : (M,) ndarrays
        Each shared pixel edge appears twice, once from each side.
    """
    a = np.concatenate([ids[:, :-1].ravel(), ids[:-1, :].ravel()])
    b = np.concatenate([ids[:, 1:].ravel(), ids[1:, :].ravel()])
    differ = a != b
    a, b = a[differ], b[differ]
    return np.concatenate([a, b]), np.concatenate([b, a])


def remove_specks(labels: np.ndarray, min_area_px: int, *, max_passes: int = 50) -> np.ndarray:
    """Reassign every connected region smaller than ``min_area_px`` to its dominant neighbour.

    A speck takes the mineral that shares the most pixel edges with it, counting only
    neighbours that are not specks themselves (so two touching specks never swap minerals);
    regions are recomputed and the step repeated until no speck with a non-speck neighbour is
    left. Ties go to the lowest mineral code, so the result is deterministic.

    Parameters
    ----------
    labels : (H, W) uint8 ndarray
        Mineral codes 1..4.
    min_area_px : int
        Regions with fewer pixels than this are specks (0 or 1: nothing is removed).

    Returns
    -------
    (H, W) uint8 ndarray
    """
    min_area_px = int(min_area_px)
    if min_area_px < 0:
        raise ValueError(f"min speck area: {min_area_px}; expected an integer >= 0 (px)")
    labels = np.array(labels, dtype=np.uint8, copy=True)
    if min_area_px <= 1:
        return labels
    for _ in range(max_passes):
        regions = connected_components(labels, connectivity=CONNECTIVITY, background=OUTSIDE)
        n = int(regions.max())
        area = np.bincount(regions.ravel(), minlength=n + 1)
        speck = area < min_area_px
        speck[0] = False
        if n <= 1 or not speck.any():
            break
        mineral = np.zeros(n + 1, dtype=np.uint8)
        mineral[regions.ravel()] = labels.ravel()
        src, dst = neighbour_pairs(regions)
        keep = speck[src] & ~speck[dst] & (dst != 0)
        votes = np.bincount(src[keep] * 5 + mineral[dst[keep]], minlength=(n + 1) * 5).reshape(n + 1, 5)
        has_vote = votes.max(axis=1) > 0
        reassign = speck & has_vote
        if not reassign.any():
            break
        mineral[reassign] = votes[reassign].argmax(axis=1)
        labels = mineral[regions]
    return labels


def grey_image(labels: np.ndarray) -> np.ndarray:
    """The enhanced grayscale image: one grey level per mineral (:data:`GREY_LEVELS`).

    Parameters
    ----------
    labels : (H, W) uint8 ndarray

    Returns
    -------
    (H, W) uint8 ndarray
    """
    lut = np.zeros(256, dtype=np.uint8)
    for code, level in GREY_LEVELS.items():
        lut[code] = level
    return lut[labels]
