"""Rasterise the polylx sg2 grain map into an RGB 'photo' (test helper)."""

from __future__ import annotations

import numpy as np
import shapely
from skimage.color import lab2rgb
from skimage.draw import polygon as fill_polygon

from egbm.imaging.enhance import neighbour_pairs
from egbm.imaging.shapefile import read_polygon_shapefile
from egbm.minerals import BIOTITE, NAMES, code_of

#: phase -> base L*a*b*, inside the classes of thresholds (28, 55, 10.5); background like biotite
BASE_LAB = {"quartz": (42.0, 0.0, 2.0), "kfeldspar": (70.0, 12.0, 20.0), "plagioclase": (74.0, 1.0, 3.0)}
BACKGROUND_LAB = (12.0, 0.0, 0.0)
#: shades given to touching grains of one phase (L* offsets), so their boundary stays visible
SHADES_L = (-6.0, -3.0, 0.0, 3.0, 6.0, -4.5, 4.5, -1.5)


def rasterise_sg2(shp_path, pixel_size: float):
    """Return (rgb uint8, grain id raster int32 (0 background), grain phase names)."""
    polys, records = read_polygon_shapefile(shp_path)
    minx, miny, maxx, maxy = shapely.total_bounds(np.array(polys, dtype=object))
    cols, rows = int(np.ceil((maxx - minx) / pixel_size)), int(np.ceil((maxy - miny) / pixel_size))
    grain_ids = np.zeros((rows, cols), dtype=np.int32)
    for gid, poly in enumerate(polys, start=1):
        for part in getattr(poly, "geoms", [poly]):
            mask = np.zeros((rows, cols), dtype=bool)
            ring = np.asarray(part.exterior.coords)
            rr, cc = fill_polygon((maxy - ring[:, 1]) / pixel_size - 0.5, (ring[:, 0] - minx) / pixel_size - 0.5,
                                  shape=(rows, cols))
            mask[rr, cc] = True
            for hole in part.interiors:
                h = np.asarray(hole.coords)
                rr, cc = fill_polygon((maxy - h[:, 1]) / pixel_size - 0.5, (h[:, 0] - minx) / pixel_size - 0.5,
                                      shape=(rows, cols))
                mask[rr, cc] = False
            grain_ids[mask] = gid
    phases = ["background"] + [NAMES[code_of(r["name"], where=f"{shp_path} name")] for r in records]
    # greedy colouring of the same-phase adjacency so touching grains of one phase differ
    src, dst = neighbour_pairs(grain_ids)
    shade = np.full(len(polys) + 1, -1)
    neighbours = {}
    for a, b in zip(src.tolist(), dst.tolist(), strict=True):
        if a and b and phases[a] == phases[b]:
            neighbours.setdefault(a, set()).add(b)
    for g in range(1, len(polys) + 1):
        used = {shade[n] for n in neighbours.get(g, ())}
        shade[g] = next(k for k in range(len(SHADES_L)) if k not in used)
    grain_lab = np.zeros((len(polys) + 1, 3))
    grain_lab[0] = BACKGROUND_LAB
    for g in range(1, len(polys) + 1):
        base = np.array(BASE_LAB[phases[g]])
        grain_lab[g] = base + (SHADES_L[shade[g]], 0.0, 0.0)
    rgb = np.clip(np.round(lab2rgb(grain_lab[None])[0] * 255), 0, 255).astype(np.uint8)
    return rgb[grain_ids], grain_ids, phases, BIOTITE
