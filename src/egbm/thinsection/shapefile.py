"""A minimal reader of ESRI polyline shapefiles (.shp + .dbf), enough for trace files.

Only what traces need: PolyLine (3), PolyLineZ (13) and PolyLineM (23) records, X/Y only, and
the dBASE attribute table. It avoids a dependency for one optional input format; anything
else (points, polygons, compressed or encrypted variants) is refused with a clear message.
Layout: ESRI Shapefile Technical Description (1998).
"""

from __future__ import annotations

import struct
from pathlib import Path

import numpy as np

from egbm.thinsection.traces import MINERAL_PROPERTIES, Problem, _rows_to_table

POLYLINE_TYPES = {3: "PolyLine", 13: "PolyLineZ", 23: "PolyLineM"}


def read_dbf(path) -> list[dict]:
    """Records of a dBASE III table as dicts of stripped strings / numbers (deleted skipped)."""
    raw = Path(path).read_bytes()
    n_records, header_len, record_len = struct.unpack("<IHH", raw[4:12])
    fields = []
    pos = 32
    while raw[pos] != 0x0D:
        name = raw[pos:pos + 11].split(b"\0")[0].decode("ascii", "replace")
        fields.append((name, chr(raw[pos + 11]), raw[pos + 16]))
        pos += 32
    records = []
    for i in range(n_records):
        start = header_len + i * record_len
        chunk = raw[start:start + record_len]
        if chunk[:1] == b"*":
            records.append(None)
            continue
        offset, rec = 1, {}
        for name, ftype, length in fields:
            text = chunk[offset:offset + length].decode("utf-8", "replace").strip()
            offset += length
            if ftype in "NF" and text:
                try:
                    rec[name] = float(text) if any(c in text for c in ".eE") else int(text)
                except ValueError:
                    rec[name] = None
            else:
                rec[name] = text or None
        records.append(rec)
    return records


def read_polylines(path) -> list[list[np.ndarray] | None]:
    """Parts of each record of a polyline .shp (None for null shapes)."""
    raw = Path(path).read_bytes()
    code, = struct.unpack(">i", raw[0:4])
    if code != 9994:
        raise ValueError(f"{path}: not an ESRI shapefile (file code {code}, expected 9994)")
    shape_type, = struct.unpack("<i", raw[32:36])
    if shape_type not in POLYLINE_TYPES:
        raise ValueError(f"{path}: shape type {shape_type}; traces need a polyline shapefile "
                         f"(types {sorted(POLYLINE_TYPES)})")
    pos, shapes = 100, []
    while pos + 8 <= len(raw):
        _, content_words = struct.unpack(">ii", raw[pos:pos + 8])
        body = raw[pos + 8:pos + 8 + 2 * content_words]
        pos += 8 + 2 * content_words
        rtype, = struct.unpack("<i", body[:4])
        if rtype == 0:
            shapes.append(None)
            continue
        n_parts, n_points = struct.unpack("<ii", body[36:44])
        parts = np.frombuffer(body, "<i4", n_parts, 44)
        points = np.frombuffer(body, "<f8", 2 * n_points, 44 + 4 * n_parts).reshape(-1, 2)
        bounds = list(parts) + [n_points]
        shapes.append([points[bounds[k]:bounds[k + 1]].copy() for k in range(n_parts)])
    return shapes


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
        name = next((rec[f] for f in fields if rec.get(f) not in (None, "")), None)
        for part in parts:
            if part.shape[0] < 2 or not np.all(np.isfinite(part)):
                problems.append(Problem(path.name, index, "parse",
                                        "need >= 2 finite points", "feature"))
                continue
            rows.append({"source": path.name, "record": index, "record_name": "feature",
                         "section": str(rec.get("section") or section or path.stem),
                         "mineral": name if name is not None else mineral,
                         "coords_m": part * scale_m})
    return _rows_to_table(rows, problems, polyline)
