"""Stand-in thin-section grain maps (paper Appendix A3, Table A2) with their ground truth.

One label per crystal, as a thin section under crossed polars shows them: neighbouring crystals of
one mineral are separate grains. Crystals are cells of a capacity-constrained power diagram
(:mod:`egbm.grainmap.tessellate`) whose equivalent diameters follow a lognormal law per mineral,
generated on the section grown by a margin and then cut to the section, so crystals at the edge
are cut as a real section cuts them. The composition is repaired to the target by giving cells
that the section edge cuts to another mineral.

Default laws (median equivalent diameter, sigma of ln D), chosen for a medium- to coarse-grained
granite and below the photographs' colour regions (several mm, merged crystals): quartz 1.2 mm,
0.45; K-feldspar 1.8 mm, 0.50; plagioclase 1.4 mm, 0.45; biotite 0.8 mm, 0.40.

Truth written beside the map (``<name>.truth.json``): per mineral the generating law and the
``population`` ln statistics of the generated crystals away from the margin's outer edge (the
population a section samples), and per crystal its drawn and full equivalent diameter.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from egbm.grainmap import tessellate as T
from egbm.minerals import CODES, NAMES

#: median equivalent diameter [mm] and sigma of ln D per mineral
DEFAULT_LAWS_MM = {"quartz": (1.2, 0.45), "kfeldspar": (1.8, 0.50), "plagioclase": (1.4, 0.45),
                   "biotite": (0.8, 0.40)}


def repair_composition(cell_of: np.ndarray, point_weight: np.ndarray | float, cell_mineral: np.ndarray,
                       target_pct: np.ndarray, candidates: np.ndarray, *, tolerance_pct: float,
                       max_flips: int = 10_000) -> tuple[np.ndarray, np.ndarray]:
    """Give candidate cells of over-represented minerals to under-represented ones.

    Greedy: at each step the candidate cell of the most over-represented mineral whose area is
    nearest the smaller of the two deficits changes to the most under-represented mineral;
    stops when every mineral is within ``tolerance_pct`` or no flip helps.

    Parameters
    ----------
    cell_of : (N,) int   cell of each measuring point (-1: not counted)
    point_weight : (N,) or scalar   area of each point
    cell_mineral : (K,) int8   (changed copy returned)
    target_pct : (4,) percent for codes 1..4
    candidates : (K,) bool   cells that may change mineral

    Returns
    -------
    cell_mineral, composition_pct (4,)
    """
    cell_mineral = cell_mineral.copy()
    k = cell_mineral.size
    inside = cell_of >= 0
    w = np.broadcast_to(np.asarray(point_weight, float), cell_of.shape)[inside]
    a_cell = np.bincount(cell_of[inside], weights=w, minlength=k)
    total = a_cell.sum()
    cand = candidates.copy()

    def comp():
        return 100 * np.bincount(cell_mineral, weights=a_cell, minlength=5)[1:5] / total

    c = comp()
    for _ in range(max_flips):
        err = c - target_pct
        if np.all(np.abs(err) <= tolerance_pct):
            break
        over, under = int(np.argmax(err)) + 1, int(np.argmin(err)) + 1
        need = min(err[over - 1], -err[under - 1]) / 100 * total
        pool = np.flatnonzero(cand & (cell_mineral == over) & (a_cell > 0))
        if pool.size == 0:
            break
        best = pool[np.argmin(np.abs(a_cell[pool] - need))]
        if a_cell[best] >= 2 * need:  # would overshoot by more than it fixes
            break
        cell_mineral[best] = under
        cand[best] = False
        c = comp()
    return cell_mineral, c


def _merge_minor_pieces(cells: np.ndarray) -> np.ndarray:
    """Give every edge-connected piece of a cell other than its largest to the nearest other cell."""
    from scipy import ndimage
    from skimage.measure import label as connected

    cells = cells.copy()
    for _ in range(3):
        pieces = connected(cells + 1, connectivity=1, background=0)
        n = int(pieces.max())
        size = np.bincount(pieces.ravel(), minlength=n + 1)
        owner = np.zeros(n + 1, np.int64)
        owner[pieces.ravel()] = cells.ravel()
        largest = np.zeros(int(cells.max()) + 1, np.int64)
        order = np.argsort(size[1:], kind="stable") + 1  # ascending: the largest piece is written last
        largest[owner[order]] = order
        minor = np.ones(n + 1, bool)
        minor[largest[owner[1:]]] = False
        minor[0] = False
        drop = minor[pieces]
        if not drop.any():
            break
        _, (rows, cols) = ndimage.distance_transform_edt(drop, return_indices=True)
        cells = cells[rows, cols]
    return cells


def generate_grain_map(*, out_dir, name: str, composition_pct: dict, seed: int,
                       laws_mm: dict | None = None, width_mm: float = 45.0, height_mm: float = 25.0,
                       pixel_size_mm: float = 0.05, margin_mm: float = 4.0, passes: int = 30,
                       tolerance_pct: float = 0.2) -> dict:
    """Write one stand-in grain map (label PNG + CSV, GeoJSON, truth JSON) and return the paths.

    Parameters
    ----------
    out_dir : path
    name : str
        File stem (e.g. ``VGBM-1``).
    composition_pct : dict
        Target percent per mineral (a Table A2 row).
    seed : int
    laws_mm : dict, optional
        mineral -> (median D_e in mm, sigma of ln D); default :data:`DEFAULT_LAWS_MM`.
    width_mm, height_mm : float
        Section size (mm).
    pixel_size_mm : float
    margin_mm : float
        Generation margin around the section (mm), at least the largest crystals' size.
    tolerance_pct : float
        Composition repair tolerance (percentage points, measured on the section's pixels).
    """
    from skimage.measure import label as connected

    from egbm.grainmap.io import write_geojson, write_label_raster
    from egbm.imaging.vectorise import pixel_polygons
    from egbm.io import write_json

    laws_mm = dict(DEFAULT_LAWS_MM if laws_mm is None else laws_mm)
    rng = np.random.default_rng(seed)
    px = pixel_size_mm * 1e-3
    m = margin_mm * 1e-3
    w, h = width_mm * 1e-3, height_mm * 1e-3
    points, shape = T.raster_points(-m, w + m, -m, h + m, px)
    target = np.zeros(4)
    for mineral, pct in composition_pct.items():
        target[CODES[mineral] - 1] = float(pct)
    target = 100 * target / target.sum()
    laws = {CODES[k]: (math.log(v[0] * 1e-3), float(v[1])) for k, v in laws_mm.items()}
    domain_area = (w + 2 * m) * (h + 2 * m)
    diam, cell_mineral = T.draw_diameters(rng, laws, {c: target[c - 1] / 100 for c in range(1, 5)},
                                          domain_area, max_diameter=min(w, h) / 2)
    seeds0 = np.column_stack([rng.uniform(-m, w + m, diam.size), rng.uniform(-m, h + m, diam.size)])
    # cells seeded in the margin take the area the section's cells leave
    seeded_inside = (seeds0[:, 0] > 0) & (seeds0[:, 0] < w) & (seeds0[:, 1] > 0) & (seeds0[:, 1] < h)
    seeds, weights, cell_of = T.capacity_diagram(points, px * px, math.pi * diam**2 / 4, seeds0,
                                                 border=T.border_mask(shape), passes=passes,
                                                 lloyd_passes=passes // 2, absorb=~seeded_inside)
    k = diam.size
    grid = cell_of.reshape(shape)
    in_section = ((points[:, 0] > 0) & (points[:, 0] < w) & (points[:, 1] > 0) & (points[:, 1] < h)).reshape(shape)
    rows = np.flatnonzero(in_section.any(1))
    cols = np.flatnonzero(in_section.any(0))
    section = grid[rows[0]:rows[-1] + 1, cols[0]:cols[-1] + 1]
    section_cells = np.unique(section)
    cut = np.zeros(k, bool)
    cut[np.unique(np.concatenate([section[0], section[-1], section[:, 0], section[:, -1]]))] = True
    measuring = np.where(in_section.ravel(), cell_of, -1)
    cell_mineral, achieved = repair_composition(measuring, px * px, cell_mineral, target, cut,
                                                tolerance_pct=tolerance_pct)
    if not np.all(np.abs(achieved - target) <= tolerance_pct):
        # the cut cells ran out (a minor mineral far from its share): any cell in the section may change
        cell_mineral, achieved = repair_composition(measuring, px * px, cell_mineral, target,
                                                    np.isin(np.arange(k), section_cells),
                                                    tolerance_pct=tolerance_pct)
    if not np.all(np.abs(achieved - target) <= 0.5):
        raise ValueError(f"stand-in grain map {name}: composition {np.round(achieved, 2).tolist()} % not within "
                         f"0.5 points of {np.round(target, 2).tolist()} %; use another seed or a larger section")
    # rows of the image run downwards: flip so that y grows up in the GeoJSON and truth
    section = section[::-1]
    # a power cell is convex, but on pixels a thin end may touch the rest only at a corner: such
    # minor pieces (a few pixels) go to the neighbouring cell nearest to each of their pixels, so
    # that every crystal is one edge-connected cell
    section = _merge_minor_pieces(section)
    pieces = connected(section + 1, connectivity=1, background=0).astype(np.int32)
    piece_cell = np.zeros(int(pieces.max()) + 1, np.int64)
    piece_cell[pieces.ravel()] = section.ravel()
    piece_cell = piece_cell[1:]
    crystal_mineral = cell_mineral[piece_cell]
    # the composition as written (after the merge of minor pieces), for the truth
    pixel_mineral = crystal_mineral[pieces - 1]
    achieved = 100 * np.bincount(pixel_mineral.ravel(), minlength=5)[1:5] / pixel_mineral.size
    out_dir = Path(out_dir)
    png = out_dir / f"{name}.png"
    csv = write_label_raster(png, pieces, crystal_mineral)
    polygons = pixel_polygons(pieces)
    import shapely

    # pixel coordinates (x = column, y = row from the top) -> mm with y up
    height_px = pieces.shape[0]
    polygons_mm = shapely.transform(polygons, lambda xy: np.column_stack([xy[:, 0], height_px - xy[:, 1]])
                                    * pixel_size_mm)
    geojson = out_dir / f"{name}.geojson"
    write_geojson(geojson, polygons_mm, crystal_mineral)
    # truth: full cells in the generation domain, away from its outer edge
    full_area = np.bincount(cell_of, minlength=k) * px * px
    edge_cells = np.unique(cell_of[T.border_mask(shape)])
    population = np.ones(k, bool)
    population[edge_cells] = False
    population &= full_area > 0
    full_de = np.sqrt(4 * full_area / math.pi)
    # the section's own sample: full cells whose centroid lies in the section
    count = np.maximum(np.bincount(cell_of, minlength=k), 1)
    cx = np.bincount(cell_of, weights=points[:, 0], minlength=k) / count
    cy = np.bincount(cell_of, weights=points[:, 1], minlength=k) / count
    sampled = population & (cx > 0) & (cx < w) & (cy > 0) & (cy < h)
    truth_minerals = {}
    for code, mname in NAMES.items():
        sel = population & (cell_mineral == code)
        entry = {"generating": {"mu": laws[code][0], "sigma": laws[code][1], "median_mm": laws_mm[mname][0]}}
        if sel.sum() >= 3:
            ln = np.log(full_de[sel])
            entry["population"] = {"n": int(sel.sum()), "mu": float(ln.mean()), "sigma": float(ln.std(ddof=1))}
        sel = sampled & (cell_mineral == code)
        if sel.sum() >= 3:
            ln = np.log(full_de[sel])
            entry["section_sample"] = {"n": int(sel.sum()), "mu": float(ln.mean()), "sigma": float(ln.std(ddof=1))}
        entry["section_crystals"] = int(np.sum(crystal_mineral == code))
        truth_minerals[mname] = entry
    truth = {"name": name, "seed": int(seed), "width_mm": width_mm, "height_mm": height_mm,
             "pixel_size_mm": pixel_size_mm, "margin_mm": margin_mm, "target_pct": dict(zip(NAMES.values(),
                                                                                             target.tolist())),
             "composition_pct": dict(zip(NAMES.values(), achieved.tolist())),
             "n_crystals": int(pieces.max()), "n_cells_in_section": int(section_cells.size),
             "minerals": truth_minerals,
             "crystals": {"label": list(range(1, int(pieces.max()) + 1)),
                          "mineral": [NAMES[int(c)] for c in crystal_mineral],
                          "cell": piece_cell.tolist(),
                          "drawn_de_mm": (1e3 * diam[piece_cell]).round(5).tolist(),
                          "full_de_mm": (1e3 * full_de[piece_cell]).round(5).tolist(),
                          "cut_by_section_edge": cut[piece_cell].tolist()},
             "note": "population: ln statistics of the generated crystals (full areas) that do not touch "
                     "the generation domain's outer edge; section_sample: those of them whose centroid "
                     "lies in the section (what an ideal edge rule recovers from this section)"}
    truth_path = out_dir / f"{name}.truth.json"
    write_json(truth_path, truth)
    return {"png": png, "csv": csv, "geojson": geojson, "truth": truth_path}
