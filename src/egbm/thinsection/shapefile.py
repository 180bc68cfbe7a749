"""Traces from ESRI polyline shapefiles (.shp + .dbf).

pyshp reads the files (:mod:`egbm.shapefile`); traces accept PolyLine (3), PolyLineZ (13) and
PolyLineM (23) records, X/Y only, and the dBASE attribute table (text in the .cpg's encoding,
else UTF-8). Any other shape type (points, polygons) is refused with a clear message.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from egbm.shapefile import read_dbf_records, read_shp_records
from egbm.thinsection.trace_rows import MINERAL_PROPERTIES, Problem, feature_rows, rows_to_table

POLYLINE_TYPES = {3: "PolyLine", 13: "PolyLineZ", 23: "PolyLineM"}


def read_dbf(path) -> list[dict]:
    """Records of a dBASE III table as dicts of stripped strings / numbers (deleted ones None).

    Blank text is None, as a blank number is.
    """
    return [
        None if rec is None else {k: (None if v == "" else v) for k, v in rec.items()}
        for rec in read_dbf_records(path, default_encoding="utf-8")
    ]


def read_polylines(path) -> list[list[np.ndarray] | None]:
    """Parts of each record of a polyline .shp (None for null shapes)."""
    shape_type, records = read_shp_records(path)
    if shape_type not in POLYLINE_TYPES:
        raise ValueError(f"{path}: shape type {shape_type}; traces need a polyline shapefile "
                         f"(types {sorted(POLYLINE_TYPES)})")
    return [None if r.shape_type == 0 else r.parts for r in records]


def read_traces_shapefile(path, *, scale_m: float, mineral: str | None = None,
                          section: str | None = None, polyline: str = "trace",
                          mineral_field: str | None = None):
    """Traces from a polyline shapefile and its .dbf (records numbered from 0 as features).

    The mineral comes from ``mineral_field`` (default: the first of ``mineral, phase, name``
    present), falling back to ``mineral``.
    """
    path = Path(path)
    shapes = read_polylines(path)
    dbf = path.with_suffix(".dbf")
    attrs = read_dbf(dbf) if dbf.exists() else [{}] * len(shapes)
    if len(attrs) != len(shapes):
        raise ValueError(f"{path}: {len(shapes)} shapes but {len(attrs)} rows in {dbf.name}")
    rows, problems = [], []
    fields = (mineral_field,) if mineral_field else MINERAL_PROPERTIES
    for index, (parts, rec) in enumerate(zip(shapes, attrs)):
        if parts is None or rec is None:
            problems.append(Problem(path.name, index, "parse", "null or deleted record",
                                    "feature"))
            continue
        new_rows, new_problems = feature_rows(
            path, index, parts, rec, names_to_try=fields, mineral=mineral, section=section,
            scale_m=scale_m, bad_part="need >= 2 finite points")
        rows += new_rows
        problems += new_problems
    return rows_to_table(rows, problems, polyline)
