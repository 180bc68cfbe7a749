"""DFN of initial microcracks (paper section 4.2, step 4) and the weakening of crossed bonds.

Traces are straight segments with lognormal lengths, normally distributed orientations
(degrees counter-clockwise from the model +x axis, wrapped to [0, 180)) and uniform centres in
the specimen's bounding box grown by the largest expected trace length. Each trace is clipped
to the region of its mineral, which is the union of that mineral's particle Voronoi cells
inside the SCB outline (a point belongs to the particle whose centre is nearest). Traces are
added until the clipped length per region area reaches the target P21.
"""

from __future__ import annotations

import logging

import numpy as np
from scipy.spatial import cKDTree

from egbm.minerals import CODES, NAMES, code_of
from egbm.specimen.fabric import _split_segments, segments_intersect
from egbm.specimen.genesis import inside_scb

logger = logging.getLogger(__name__)

MODEL_PBOND = 1


def dfn_stats_for(stats: dict, mineral: str, *, where: str = "stats.json") -> dict:
    """Extract P21 [1/m], lognormal length (ln m) and normal orientation (deg) of ``mineral``."""
    try:
        block = stats["minerals"][mineral]
        return {"p21": float(block["p21_per_mm"]) * 1e3,
                "length_mu": float(block["length"]["lognormal"]["mu"]),
                "length_sigma": float(block["length"]["lognormal"]["sigma"]),
                "orientation_mu_deg": float(block["orientation"]["normal"]["mu_deg"]),
                "orientation_sigma_deg": float(block["orientation"]["normal"]["sigma_deg"])}
    except (KeyError, TypeError) as exc:
        raise ValueError(f"{where}: minerals.{mineral}: missing {exc}; expected p21_per_mm, "
                         "length.lognormal.mu/sigma and orientation.normal.mu_deg/sigma_deg") from None


class MineralRegion:
    """Membership of points in the region of a set of minerals (nearest-particle cells in the SCB)."""

    def __init__(self, pos, mineral, codes, geometry):
        self.tree = cKDTree(pos)
        self.mineral = np.asarray(mineral)
        self.codes = np.asarray(sorted(codes))
        self.geometry = geometry

    def contains(self, pts: np.ndarray) -> np.ndarray:
        g = self.geometry
        inside = inside_scb(pts, radius=g["radius_m"], notch_length=g["notch_length_m"],
                            notch_width=g["notch_width_m"], notch_tip_radius=g.get("notch_tip_radius_m"))
        out = np.zeros(pts.shape[0], bool)
        if np.any(inside):
            _, idx = self.tree.query(pts[inside])
            out[inside] = np.isin(self.mineral[idx], self.codes)
        return out

    def area(self, spacing: float) -> float:
        """Region area [m^2] counted on a square grid of the given spacing [m]."""
        r = self.geometry["radius_m"]
        xs = np.arange(-r + spacing / 2, r, spacing)
        ys = np.arange(spacing / 2, r, spacing)
        gx, gy = np.meshgrid(xs, ys)
        pts = np.column_stack([gx.ravel(), gy.ravel()])
        return float(self.contains(pts).sum()) * spacing * spacing


def _default_area_spacing(pos):
    d, _ = cKDTree(pos).query(pos, k=2)
    return float(d[:, 1].min()) / 6  # a third of the smallest radius, from the closest pair


def _draw(rng, n, st, box):
    length = np.exp(rng.normal(st["length_mu"], st["length_sigma"], n))
    theta = np.deg2rad(np.mod(rng.normal(st["orientation_mu_deg"], st["orientation_sigma_deg"], n), 180.0))
    cx = rng.uniform(box[0], box[1], n)
    cy = rng.uniform(box[2], box[3], n)
    dx, dy = 0.5 * length * np.cos(theta), 0.5 * length * np.sin(theta)
    return np.column_stack([cx - dx, cy - dy, cx + dx, cy + dy])


def _clip(traces, region, spacing):
    """Clipped length of each trace and the inside pieces (runs of inside samples)."""
    pieces, owner = _split_segments(traces, spacing)
    p0, p1 = pieces[:, :2], pieces[:, 2:]
    inside = region.contains(0.5 * (p0 + p1))
    length = np.hypot(traces[:, 2] - traces[:, 0], traces[:, 3] - traces[:, 1])
    pieces_per_trace = np.bincount(owner, minlength=traces.shape[0])
    piece_len = (length / pieces_per_trace)[owner]
    clipped = np.bincount(owner, weights=piece_len * inside, minlength=traces.shape[0])
    return clipped, owner, p0, p1, inside


def generate_dfn(*, pos, mineral, geometry, stats: dict, minerals=("quartz",), seed: int,
                 spacing: float | None = None, area_spacing: float | None = None,
                 max_traces: int = 2_000_000) -> dict:
    """Draw DFN traces per mineral until the clipped P21 reaches the target.

    Parameters
    ----------
    pos : (N, 2) ndarray [m];  mineral : (N,) int codes
    geometry : dict
        SCB geometry (``radius_m``, ``notch_length_m``, ``notch_width_m``[, ``notch_tip_radius_m``]).
    stats : dict
        Thin-section statistics (``minerals.<name>.p21_per_mm`` etc.).
    minerals : sequence of str
        Minerals that receive a DFN (paper: quartz only).
    seed : int
    spacing : float, optional
        Sampling step [m] along the traces for the clipping; default 1/50 of the median trace
        length, at most 20 um.
    area_spacing : float, optional
        Grid step [m] for the region area; default a third of the smallest particle radius.

    Returns
    -------
    dict with ``pieces`` (K, 4) clipped trace pieces [m], ``piece_mineral`` (K,),
    ``per_mineral`` {name: {target_p21_per_m, achieved_p21_per_m, region_area_m2,
    clipped_length_m, n_traces}}.
    """
    rng = np.random.default_rng(seed)
    r = geometry["radius_m"]
    pieces, piece_mineral, report = [], [], {}
    for name in minerals:
        code = code_of(name, where="dfn minerals")
        name = NAMES[code]
        st = dfn_stats_for(stats, name)
        if st["p21"] <= 0:
            report[name] = {"target_p21_per_m": 0.0, "achieved_p21_per_m": 0.0, "n_traces": 0}
            continue
        median = np.exp(st["length_mu"])
        h = spacing if spacing is not None else min(20e-6, median / 50)
        region = MineralRegion(pos, mineral, [code], geometry)
        area = region.area(area_spacing if area_spacing is not None else _default_area_spacing(pos))
        target_len = st["p21"] * area
        l_max = float(min(np.exp(st["length_mu"] + 3.09 * st["length_sigma"]), 2 * r))
        box = (-r - l_max, r + l_max, -l_max, r + l_max)
        if area <= 0:
            logger.warning("DFN %s: the specimen has no %s particle; its DFN is empty (target "
                           "P21 %.4g /mm not applied)", name, name, st["p21"] / 1e3)
            report[name] = {"target_p21_per_m": st["p21"], "achieved_p21_per_m": 0.0,
                            "region_area_m2": 0.0, "clipped_length_m": 0.0, "n_traces": 0}
            continue
        kept, total, n_drawn = [], 0.0, 0
        while total < target_len:
            mean_len = np.exp(st["length_mu"] + st["length_sigma"] ** 2 / 2)
            frac = area / ((box[1] - box[0]) * (box[3] - box[2]))
            n_batch = int(np.clip(1.2 * (target_len - total) / max(mean_len * frac, 1e-30), 64, 200_000))
            batch = _draw(rng, n_batch, st, box)
            clipped, *_ = _clip(batch, region, h)
            hit = clipped > 0
            batch, clipped = batch[hit], clipped[hit]
            cum = total + np.cumsum(clipped)
            stop = np.searchsorted(cum, target_len)
            if stop < cum.size:
                # take the trace that brings the total closest to the target
                take = stop + 1 if stop == 0 or abs(cum[stop] - target_len) <= abs(cum[stop - 1] - target_len) else stop
                if take == 0:
                    take = 1
                kept.append(batch[:take])
                total = float(cum[take - 1])
                break
            kept.append(batch)
            total = float(cum[-1]) if cum.size else total
            n_drawn += n_batch
            if n_drawn > max_traces:
                raise ValueError(f"DFN {name}: target P21 {st['p21'] / 1e3:g}/mm not reached after "
                                 f"{max_traces} traces")
        traces = np.concatenate(kept) if kept else np.zeros((0, 4))
        clipped, owner, p0, p1, inside = _clip(traces, region, h)
        runs = _runs(owner, p0, p1, inside)
        pieces.append(runs)
        piece_mineral.append(np.full(runs.shape[0], code, np.int8))
        report[name] = {"target_p21_per_m": st["p21"], "achieved_p21_per_m": float(clipped.sum() / area),
                        "region_area_m2": area, "clipped_length_m": float(clipped.sum()),
                        "n_traces": int(traces.shape[0]), "n_pieces": int(runs.shape[0]),
                        "sampling_step_m": h}
    pieces_arr = np.concatenate(pieces) if pieces else np.zeros((0, 4))
    mins = np.concatenate(piece_mineral) if piece_mineral else np.zeros(0, np.int8)
    return {"pieces": pieces_arr, "piece_mineral": mins, "per_mineral": report}


def _runs(owner, p0, p1, inside):
    """Merge consecutive inside samples of the same trace into pieces (x1, y1, x2, y2)."""
    if not np.any(inside):
        return np.zeros((0, 4))
    idx = np.flatnonzero(inside)
    brk = np.flatnonzero((np.diff(idx) != 1) | (np.diff(owner[idx]) != 0))
    starts = np.concatenate([[idx[0]], idx[brk + 1]])
    ends = np.concatenate([idx[brk], [idx[-1]]])
    return np.column_stack([p0[starts], p1[ends]])


def weaken_bonds(*, pos, contact_i, contact_j, contact_model, mineral, pieces, piece_mineral) -> np.ndarray:
    """Parallel bonds whose centre-to-centre segment crosses a DFN piece of the bond's mineral.

    Returns
    -------
    (C,) bool mask of the contacts to weaken.
    """
    c = contact_i.size
    weakened = np.zeros(c, bool)
    if pieces.shape[0] == 0 or c == 0:
        return weakened
    ci, cj = contact_i.astype(np.int64), contact_j.astype(np.int64)
    pb = (contact_model == MODEL_PBOND) & (mineral[ci] == mineral[cj])
    cand = np.flatnonzero(pb & np.isin(mineral[ci], np.unique(piece_mineral)))
    if cand.size == 0:
        return weakened
    a0, a1 = pos[ci[cand]], pos[cj[cand]]
    half_bond = 0.5 * np.hypot(*(a1 - a0).T).max()
    from egbm.specimen.fabric import _split_segments
    split, parent = _split_segments(pieces, max(half_bond, 1e-12))
    mids = 0.5 * (split[:, :2] + split[:, 2:])
    cmid = 0.5 * (a0 + a1)
    plen = 0.5 * np.hypot(split[:, 2] - split[:, 0], split[:, 3] - split[:, 1]).max()
    pairs = cKDTree(cmid).query_ball_tree(cKDTree(mids), r=half_bond + plen + 1e-12)
    rows = np.repeat(np.arange(cand.size), [len(p) for p in pairs])
    cols = np.fromiter((q for p in pairs for q in p), dtype=np.int64, count=rows.size)
    if rows.size == 0:
        return weakened
    same_min = piece_mineral[parent[cols]] == mineral[ci[cand[rows]]]
    hit = same_min & segments_intersect(a0[rows], a1[rows], split[cols, :2], split[cols, 2:])
    weakened[cand[np.unique(rows[hit])]] = True
    return weakened


__all__ = ["generate_dfn", "weaken_bonds", "dfn_stats_for", "MineralRegion", "CODES"]
