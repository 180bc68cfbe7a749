"""A minimal reader of ESRI polyline shapefiles (.shp + .dbf), enough for trace files.

Only what traces need: PolyLine (3), PolyLineZ (13) and PolyLineM (23) records, X/Y only, and
the dBASE attribute table. It avoids a dependency for one optional input format; anything
else (points, polygons, compressed or encrypted variants) is refused with a clear message.
Layout: ESRI Shapefile Technical Description (1998).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from egbm.shapefile import read_dbf_rows, read_shp_records, record_parts
from egbm.thinsection.traces import MINERAL_PROPERTIES, Problem, _feature_rows, _rows_to_table

POLYLINE_TYPES = {3: "PolyLine", 13: "PolyLineZ", 23: "PolyLineM"}


def _dbf_value(ftype: str, text: str):
    """A numeric field as int or float (None if unreadable), any other as text; blank is None."""
    if ftype in "NF" and text:
        try:
            return float(text) if any(c in text for c in ".eE") else int(text)
        except ValueError:
            return None
    return text or None


def read_dbf(path) -> list[dict]:
    """Records of a dBASE III table as dicts of stripped strings / numbers (deleted ones None)."""
    fields, rows = read_dbf_rows(path, encoding="utf-8")
    return [
        None if texts is None
        else {f.name: _dbf_value(f.type, text) for f, text in zip(fields, texts)}
        for texts in rows
    ]


def read_polylines(path) -> list[list[np.ndarray] | None]:
    """Parts of each record of a polyline .shp (None for null shapes)."""
    shape_type, records = read_shp_records(path)
    if shape_type not in POLYLINE_TYPES:
        raise ValueError(f"{path}: shape type {shape_type}; traces need a polyline shapefile "
                         f"(types {sorted(POLYLINE_TYPES)})")
    return [None if r.shape_type == 0 else record_parts(r.content) for r in records]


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
        new_rows, new_problems = _feature_rows(
            path, index, parts, rec, names_to_try=fields, mineral=mineral, section=section,
            scale_m=scale_m, bad_part="need >= 2 finite points")
        rows += new_rows
        problems += new_problems
    return _rows_to_table(rows, problems, polyline)
