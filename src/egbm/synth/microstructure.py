"""Granite-like grain microstructure: clustered mineral zones, seeds, warped weighted tessellation.

The grain map is not a Voronoi tessellation. Seeds are placed by dart throwing in mineral zones
(smooth random fields, so same-mineral grains cluster); each seed carries its own size and, for
biotite, an elongation and an orientation. A pixel belongs to the seed with the smallest
anisotropic distance divided by the seed's size (a multiplicatively weighted, anisotropic
tessellation: curved boundaries, big grains swallowing small ones) measured in coordinates warped
by multi-scale noise (irregular, concave outlines). Fragments and tiny grains are merged into
their neighbours, and whole grains near mineral-cluster edges are relabelled until the modal
composition meets its target.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from scipy import ndimage
from scipy.spatial import cKDTree
from skimage.measure import label as label_components

from egbm.minerals import BIOTITE, KFELDSPAR, NAMES, PLAGIOCLASE, QUARTZ
from egbm.synth.noise import smooth_field

MINERAL_CODES = (QUARTZ, KFELDSPAR, PLAGIOCLASE, BIOTITE)


@dataclass(frozen=True)
class GrainShape:
    """Size and shape distribution of one mineral's grains.

    Attributes
    ----------
    median_diameter_m : float
        Median grain size (diameter of the equivalent circle) in metres.
    sigma_ln : float
        Standard deviation of ln(size).
    aspect_median : float
        Median long/short axis ratio (1 = equant).
    aspect_sigma_ln : float
        Standard deviation of ln(aspect).
    cluster_scale_m : float
        Correlation length of the mineral's zone field in metres (size of same-mineral clusters).
    """

    median_diameter_m: float
    sigma_ln: float
    aspect_median: float
    aspect_sigma_ln: float
    cluster_scale_m: float


#: Kowloon-granite-like defaults: coarse K-feldspar, medium quartz and plagioclase, small
#: elongated biotite flakes in small clusters.
DEFAULT_GRAIN_SHAPES: dict[str, GrainShape] = {
    "quartz": GrainShape(3.0e-3, 0.40, 1.3, 0.2, 6e-3),
    "kfeldspar": GrainShape(6.0e-3, 0.30, 1.5, 0.15, 9e-3),
    "plagioclase": GrainShape(3.6e-3, 0.30, 1.6, 0.2, 5e-3),
    "biotite": GrainShape(1.7e-3, 0.30, 2.8, 0.25, 3.5e-3),
}


@dataclass
class Microstructure:
    """A grain map with mineral labels.

    Attributes
    ----------
    grains : (rows, cols) int32 ndarray
        Grain id per pixel, 1..n_grains (0 is never used).
    grain_mineral : (n_grains + 1,) uint8 ndarray
        Mineral code per grain id (index 0 unused, set 0).
    grain_orientation : (n_grains + 1,) float64 ndarray
        Long-axis direction of each grain's seed metric, radians counterclockwise from +x (image
        columns), used for cleavage and twin directions.
    """

    grains: np.ndarray
    grain_mineral: np.ndarray
    grain_orientation: np.ndarray

    @property
    def labels(self) -> np.ndarray:
        """(rows, cols) uint8 mineral codes."""
        return self.grain_mineral[self.grains]

    @property
    def n_grains(self) -> int:
        return int(self.grain_mineral.shape[0] - 1)


def composition_of(labels: np.ndarray) -> dict[str, float]:
    """Area fraction of each mineral in a label raster (codes 1-4)."""
    counts = np.bincount(labels.ravel(), minlength=5)[1:5].astype(float)
    total = counts.sum()
    return {NAMES[c]: counts[c - 1] / total for c in MINERAL_CODES}


def _zone_map(rng, shape, fractions, shapes, pixel_size_m, cell):
    """Mineral zones on a coarse grid: argmax of per-mineral smooth fields plus tuned biases."""
    coarse = (int(np.ceil(shape[0] / cell)) + 1, int(np.ceil(shape[1] / cell)) + 1)
    fields = np.stack([
        smooth_field(rng, coarse, shapes[NAMES[c]].cluster_scale_m / pixel_size_m / cell)
        for c in MINERAL_CODES])
    target = np.array([fractions[NAMES[c]] for c in MINERAL_CODES])
    bias = np.zeros(4)
    for _ in range(200):
        zone = np.argmax(fields + bias[:, None, None], axis=0)
        frac = np.bincount(zone.ravel(), minlength=4) / zone.size
        err = target - frac
        if np.abs(err).max() < 0.002:
            break
        bias += 1.5 * err
    return np.asarray(MINERAL_CODES, dtype=np.uint8)[zone]


def _place_seeds(rng, shape, zones, cell, shapes, pixel_size_m, spacing_factor):
    """Dart throwing, largest grains first, with a hard core proportional to both sizes."""
    rows, cols = shape
    margin = 0.05 * max(rows, cols)
    expected = 0.0
    for code in MINERAL_CODES:
        d = shapes[NAMES[code]].median_diameter_m / pixel_size_m
        expected += np.mean(zones == code) * rows * cols / (0.6 * d * d)
    n_cand = int(5 * expected) + 200
    y = rng.uniform(-margin, rows + margin, n_cand)
    x = rng.uniform(-margin, cols + margin, n_cand)
    zy = np.clip((y / cell).astype(int), 0, zones.shape[0] - 1)
    zx = np.clip((x / cell).astype(int), 0, zones.shape[1] - 1)
    mineral = zones[zy, zx]
    med = np.array([0] + [shapes[NAMES[c]].median_diameter_m / pixel_size_m for c in MINERAL_CODES])
    sig = np.array([0] + [shapes[NAMES[c]].sigma_ln for c in MINERAL_CODES])
    amed = np.array([1] + [shapes[NAMES[c]].aspect_median for c in MINERAL_CODES])
    asig = np.array([0] + [shapes[NAMES[c]].aspect_sigma_ln for c in MINERAL_CODES])
    radius = 0.5 * med[mineral] * np.exp(sig[mineral] * rng.standard_normal(n_cand))
    aspect = np.maximum(1.0, amed[mineral] * np.exp(asig[mineral] * rng.standard_normal(n_cand)))
    angle = rng.uniform(0, np.pi, n_cand)

    order = np.argsort(-radius, kind="stable")
    hash_cell = 2 * spacing_factor * radius.max()
    buckets: dict[tuple[int, int], list[int]] = {}
    accepted: list[int] = []
    for i in order:
        xi, yi, ri = x[i], y[i], radius[i]
        bx, by = int(xi // hash_cell), int(yi // hash_cell)
        if not _conflicts(buckets, bx, by, x, y, radius, xi, yi, ri, spacing_factor):
            buckets.setdefault((bx, by), []).append(i)
            accepted.append(i)
    idx = np.asarray(accepted, dtype=np.int64)
    return x[idx], y[idx], radius[idx], aspect[idx], angle[idx], mineral[idx]


def _conflicts(buckets, bx, by, x, y, radius, xi, yi, ri, spacing_factor) -> bool:
    for gx in (bx - 1, bx, bx + 1):
        for gy in (by - 1, by, by + 1):
            for j in buckets.get((gx, gy), ()):
                dx, dy = x[j] - xi, y[j] - yi
                lim = spacing_factor * (radius[j] + ri)
                if dx * dx + dy * dy < lim * lim:
                    return True
    return False


def _tessellate(rng, shape, sx, sy, radius, aspect, angle, work_factor, warp_scales_px,
                warp_amps_px, roughen=True, neighbours=12, chunk=262144):
    """Assign every pixel of a ``work_factor``-coarser grid to its weighted anisotropic winner."""
    rows, cols = shape
    f = int(work_factor)
    rw, cw = -(-rows // f), -(-cols // f)
    yy, xx = np.mgrid[0:rw, 0:cw].astype(np.float32)
    px = (xx + 0.5) * f
    py = (yy + 0.5) * f
    for scale, amp in zip(warp_scales_px, warp_amps_px):
        px += amp * smooth_field(rng, (rw, cw), scale / f)
        py += amp * smooth_field(rng, (rw, cw), scale / f)
    pts = np.column_stack([px.ravel(), py.ravel()])
    tree = cKDTree(np.column_stack([sx, sy]))
    k = min(neighbours, len(sx))
    cos_a, sin_a = np.cos(angle), np.sin(angle)
    stretch = np.sqrt(aspect)
    inv_r2 = 1.0 / (radius * radius)
    out = np.empty(len(pts), dtype=np.int32)
    for start in range(0, len(pts), chunk):
        p = pts[start:start + chunk]
        _, nn = tree.query(p, k=k, workers=2)
        if k == 1:
            nn = nn[:, None]
        dx = p[:, 0, None] - sx[nn]
        dy = p[:, 1, None] - sy[nn]
        u = (dx * cos_a[nn] + dy * sin_a[nn]) / stretch[nn]
        v = (dy * cos_a[nn] - dx * sin_a[nn]) * stretch[nn]
        d2 = (u * u + v * v) * inv_r2[nn]
        out[start:start + chunk] = nn[np.arange(len(p)), np.argmin(d2, axis=1)]
    coarse = out.reshape(rw, cw)
    full = np.repeat(np.repeat(coarse, f, axis=0), f, axis=1)[:rows, :cols]
    if not roughen:
        return full
    # fine-scale boundary roughness at full resolution (breaks the work-grid staircase)
    fy, fx = np.mgrid[0:rows, 0:cols].astype(np.float32)
    map_x = fx + 1.5 * smooth_field(rng, shape, 6.0)
    map_y = fy + 1.5 * smooth_field(rng, shape, 6.0)
    rough = cv2.remap(full.astype(np.float32), map_x, map_y, interpolation=cv2.INTER_NEAREST,
                      borderMode=cv2.BORDER_REPLICATE)
    return rough.astype(np.int32)


def _merge_fragments(grains: np.ndarray, min_area_px: int) -> np.ndarray:
    """Keep each grain's largest connected piece if big enough; give the rest to the nearest grain."""
    for _ in range(3):
        comp = label_components(grains + 1, connectivity=1, background=0)
        n_comp = int(comp.max())
        comp_grain = np.zeros(n_comp + 1, dtype=np.int64)
        comp_grain[comp.ravel()] = grains.ravel()
        size = np.bincount(comp.ravel(), minlength=n_comp + 1)
        ids = np.arange(1, n_comp + 1)
        order = np.lexsort((-size[ids], comp_grain[ids]))  # by grain, largest piece first
        sorted_ids = ids[order]
        first = np.ones(len(sorted_ids), dtype=bool)
        first[1:] = comp_grain[sorted_ids[1:]] != comp_grain[sorted_ids[:-1]]
        keep = np.zeros(n_comp + 1, dtype=bool)
        keep[sorted_ids[first]] = True
        keep &= size >= min_area_px
        bad = ~keep[comp]
        if not bad.any():
            break
        _, (iy, ix) = ndimage.distance_transform_edt(bad, return_indices=True)
        grains = grains[iy, ix]
    return grains


def grain_adjacency(grains: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Pairs of grains sharing an edge (4-connectivity) and their shared boundary length in px.

    Returns
    -------
    lo, hi : (n_pairs,) int64 ndarrays, lo < hi
    length_px : (n_pairs,) int64 ndarray
    """
    a = np.concatenate([grains[:, :-1].ravel(), grains[:-1, :].ravel()]).astype(np.int64)
    b = np.concatenate([grains[:, 1:].ravel(), grains[1:, :].ravel()]).astype(np.int64)
    m = a != b
    lo, hi = np.minimum(a[m], b[m]), np.maximum(a[m], b[m])
    base = int(grains.max()) + 1
    keys, counts = np.unique(lo * base + hi, return_counts=True)
    return keys // base, keys % base, counts


def _fix_composition(grains, grain_mineral, target, tolerance, max_steps=5000):
    """Relabel whole grains beside clusters of the missing mineral until every fraction is close."""
    area = np.bincount(grains.ravel(), minlength=len(grain_mineral)).astype(float)
    total = area.sum()
    lo, hi, _ = grain_adjacency(grains)
    tgt = np.array([target[NAMES[c]] for c in MINERAL_CODES])
    mineral = grain_mineral.copy()
    best, best_err = mineral.copy(), np.inf
    for _ in range(max_steps):
        frac = np.array([area[mineral == c].sum() for c in MINERAL_CODES]) / total
        err = frac - tgt
        worst = np.abs(err).max()
        if worst < best_err - 1e-12:
            best, best_err = mineral.copy(), worst
        if worst <= tolerance:
            break
        over = MINERAL_CODES[int(np.argmax(err))]
        under = MINERAL_CODES[int(np.argmin(err))]
        want = min(err.max(), -err.min()) * total
        beside = np.zeros(len(mineral), dtype=bool)
        beside[lo[(mineral[lo] == over) & (mineral[hi] == under)]] = True
        beside[hi[(mineral[hi] == over) & (mineral[lo] == under)]] = True
        # a relabelled grain should not be much bigger than the grains of its new mineral
        cap = 2.0 * np.median(area[(mineral == under) & (area > 0)]) if (mineral == under).any() else total
        cand = np.flatnonzero(beside & (area <= cap))
        if cand.size == 0:
            cand = np.flatnonzero(beside)
        if cand.size == 0:
            cand = np.flatnonzero((mineral == over) & (area > 0))
        pick = cand[np.argmin(np.abs(area[cand] - want))]
        mineral[pick] = under
    # few big grains (a thin section) cannot always reach the tolerance: keep the closest state
    return best


def make_microstructure(*, shape: tuple[int, int], pixel_size_m: float,
                        composition: dict[str, float], seed: int,
                        grain_shapes: dict[str, GrainShape] | None = None,
                        spacing_factor: float = 0.8, work_factor: int = 2,
                        min_grain_area_m2: float = 0.5e-6,
                        composition_tolerance: float = 0.002) -> Microstructure:
    """Generate a granite-like grain map with a given modal composition.

    Parameters
    ----------
    shape : (rows, cols)
        Raster size in pixels.
    pixel_size_m : float
        Pixel edge length in metres.
    composition : dict
        Target area fraction per mineral name (quartz, kfeldspar, plagioclase, biotite); sums to 1.
    seed : int
        Seed of the only random generator used.
    grain_shapes : dict, optional
        Per-mineral :class:`GrainShape`; defaults to :data:`DEFAULT_GRAIN_SHAPES`.
    spacing_factor : float
        Hard-core distance between seeds as a fraction of the sum of their radii.
    work_factor : int
        The tessellation is computed on a grid this many times coarser, then roughened at full size.
    min_grain_area_m2 : float
        Grains smaller than this (m^2) are merged into their neighbours.
    composition_tolerance : float
        Largest allowed |achieved - target| area fraction per mineral.

    Returns
    -------
    Microstructure
    """
    shapes = dict(DEFAULT_GRAIN_SHAPES if grain_shapes is None else grain_shapes)
    _check_composition(composition)
    if pixel_size_m <= 0:
        raise ValueError(f"pixel_size_m must be positive, got {pixel_size_m}")
    # zone fractions are calibrated on a coarse preview because small-grained minerals lose
    # area to their big-grained neighbours at zone edges
    zone_fractions = dict(composition)
    for _ in range(2):
        raw, mineral, _ = _layout(seed, shape, zone_fractions, shapes, pixel_size_m,
                                  spacing_factor, work_factor=10)
        got = np.bincount(mineral[raw].ravel(), minlength=5)[1:5] / raw.size
        for code in MINERAL_CODES:
            name = NAMES[code]
            zone_fractions[name] *= float(np.clip(composition[name] / max(got[code - 1], 1e-6),
                                                  0.5, 2.0))
        norm = sum(zone_fractions.values())
        zone_fractions = {k: v / norm for k, v in zone_fractions.items()}
    raw, mineral, angle = _layout(seed, shape, zone_fractions, shapes, pixel_size_m,
                                  spacing_factor, work_factor=work_factor)
    min_area_px = max(1, int(round(min_grain_area_m2 / pixel_size_m**2)))
    merged = _merge_fragments(raw, min_area_px)
    present = np.flatnonzero(np.bincount(merged.ravel()))
    lut = np.zeros(int(merged.max()) + 1, dtype=np.int32)
    lut[present] = np.arange(1, len(present) + 1, dtype=np.int32)
    grains = lut[merged]
    grain_mineral = np.concatenate([[0], mineral[present]]).astype(np.uint8)
    grain_orientation = np.concatenate([[0.0], angle[present]])
    grain_mineral = _fix_composition(grains, grain_mineral, composition, composition_tolerance)
    grain_mineral[0] = 0
    return Microstructure(grains=grains, grain_mineral=grain_mineral,
                          grain_orientation=grain_orientation)


def _layout(seed, shape, zone_fractions, shapes, pixel_size_m, spacing_factor, work_factor):
    rng = np.random.default_rng(seed)
    cell = 8
    zones = _zone_map(rng, shape, zone_fractions, shapes, pixel_size_m, cell)
    sx, sy, radius, aspect, angle, mineral = _place_seeds(rng, shape, zones, cell, shapes,
                                                          pixel_size_m, spacing_factor)
    typical = np.median(radius)
    warp_scales = (5.0 * typical, 1.8 * typical)
    warp_amps = (0.6 * typical, 0.22 * typical)
    raw = _tessellate(rng, shape, sx, sy, radius, aspect, angle, work_factor, warp_scales,
                      warp_amps, roughen=work_factor <= 2)
    return raw, mineral, angle


def _check_composition(composition: dict[str, float]) -> None:
    names = set(NAMES.values())
    if set(composition) != names:
        raise ValueError(f"composition must give exactly the minerals {sorted(names)}, "
                         f"got {sorted(composition)}")
    vals = np.array(list(composition.values()), dtype=float)
    if np.any(vals <= 0) or abs(vals.sum() - 1.0) > 1e-6:
        raise ValueError(f"composition fractions must be positive and sum to 1, got {composition}")
