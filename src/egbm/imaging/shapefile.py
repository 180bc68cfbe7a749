"""Polygon shapefiles (.shp + .dbf) as shapely geometries, for grain maps such as polylx's.

pyshp reads the files (:mod:`egbm.shapefile`); this module accepts shape types 5 (Polygon),
15 (PolygonZ) and 25 (PolygonM) only, ignores Z and M values, and assembles each record's
rings into a Polygon or MultiPolygon. Attributes come from the dBASE table beside the .shp file
(text in the .cpg's encoding, else latin-1).
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import shapely

from egbm.shapefile import read_dbf_records, read_shp_records

_POLYGON_TYPES = {5, 15, 25}


def _read_dbf(path: Path) -> list[dict]:
    """Live records of the dBASE table (deleted ones left out), text in the .cpg's encoding."""
    return [rec for rec in read_dbf_records(path, default_encoding="latin-1") if rec is not None]


def _assemble(rings: list[np.ndarray], where: str):
    """Shapefile rings -> Polygon/MultiPolygon: shells clockwise (y up), holes counter-clockwise."""
    shells, holes = [], []
    for ring in rings:
        if len(ring) < 4:
            continue
        x, y = ring[:, 0], ring[:, 1]
        signed = 0.5 * np.sum(x[:-1] * y[1:] - x[1:] * y[:-1])
        (shells if signed < 0 else holes).append(ring)
    if not shells:  # some writers ignore the orientation rule: treat every ring as a shell
        shells, holes = holes, []
    shell_polys = [shapely.Polygon(s) for s in shells]
    hole_lists: list[list[np.ndarray]] = [[] for _ in shells]
    for hole in holes:
        point = shapely.Point(hole[0])
        inside = [i for i, s in enumerate(shell_polys) if s.covers(point)]
        if not inside:
            raise ValueError(f"{where}: a hole ring lies outside every outer ring")
        best = min(inside, key=lambda i: shell_polys[i].area)
        hole_lists[best].append(hole)
    polys = [shapely.Polygon(s, h) for s, h in zip(shells, hole_lists, strict=True)]
    return polys[0] if len(polys) == 1 else shapely.MultiPolygon(polys)


def read_polygon_shapefile(path: str | os.PathLike) -> tuple[list, list[dict]]:
    """Read the polygons of a shapefile and their attribute records.

    Parameters
    ----------
    path : path-like
        The .shp file (or its stem); the .dbf must lie beside it.

    Returns
    -------
    geometries : list of shapely Polygon or MultiPolygon
        In file order, in the file's coordinates.
    records : list of dict
        One attribute dict per geometry (empty dicts if there is no .dbf).
    """
    shp = Path(path)
    if shp.suffix.lower() != ".shp":
        shp = shp.with_suffix(".shp")
    if not shp.is_file():
        raise FileNotFoundError(f"shapefile {shp}: no such file")
    shape_type, shp_records = read_shp_records(shp)
    if shape_type not in _POLYGON_TYPES:
        raise ValueError(f"{shp}: shape type {shape_type}; expected a polygon shapefile (5, 15 or 25)")
    geometries = []
    for record in shp_records:
        if record.shape_type == 0:
            geometries.append(shapely.Polygon())
            continue
        if record.shape_type not in _POLYGON_TYPES:
            raise ValueError(
                f"{shp}: record {record.number} has shape type {record.shape_type}; "
                "expected a polygon"
            )
        geometries.append(_assemble(record.parts, f"{shp} record {record.number}"))
    dbf = shp.with_suffix(".dbf")
    records = _read_dbf(dbf) if dbf.is_file() else [{} for _ in geometries]
    if len(records) != len(geometries):
        raise ValueError(f"{shp}: {len(geometries)} shapes but {len(records)} attribute records in {dbf}")
    return geometries, records
