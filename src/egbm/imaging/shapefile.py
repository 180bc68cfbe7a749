"""A small reader for polygon shapefiles (.shp + .dbf), enough for grain maps such as polylx's.

Only shape types 5 (Polygon), 15 (PolygonZ) and 25 (PolygonM) are read; Z and M values are
ignored. Attributes come from the dBASE table beside the .shp file.
"""

from __future__ import annotations

import os
import struct
from pathlib import Path

import numpy as np
import shapely

_POLYGON_TYPES = {5, 15, 25}


def _read_dbf(path: Path) -> list[dict]:
    data = path.read_bytes()
    if len(data) < 32:
        raise ValueError(f"{path}: truncated dBASE header; expected at least 32 bytes")
    n_records, header_len, record_len = struct.unpack("<IHH", data[4:12])
    fields = []
    pos = 32
    while pos < header_len - 1 and data[pos] != 0x0D:
        desc = data[pos:pos + 32]
        name = desc[:11].split(b"\x00", 1)[0].decode("ascii", "replace")
        fields.append((name, chr(desc[11]), desc[16], desc[17]))
        pos += 32
    if header_len + n_records * record_len > len(data):
        raise ValueError(f"{path}: truncated dBASE records; expected {n_records} records of {record_len} bytes")
    cpg = path.with_suffix(".cpg")
    encoding = cpg.read_text().strip() if cpg.is_file() else "latin-1"
    records = []
    for k in range(n_records):
        rec = data[header_len + k * record_len: header_len + (k + 1) * record_len]
        if rec[:1] == b"*":
            continue
        off, row = 1, {}
        for name, ftype, length, decimals in fields:
            raw = rec[off:off + length].decode(encoding, "replace").strip()
            off += length
            if ftype in "NF":
                row[name] = (float(raw) if decimals or "." in raw else int(raw)) if raw else None
            else:
                row[name] = raw
        records.append(row)
    return records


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
    data = shp.read_bytes()
    if len(data) < 100 or struct.unpack(">i", data[:4])[0] != 9994:
        raise ValueError(f"{shp}: not a shapefile (bad header); expected file code 9994")
    shape_type = struct.unpack("<i", data[32:36])[0]
    if shape_type not in _POLYGON_TYPES:
        raise ValueError(f"{shp}: shape type {shape_type}; expected a polygon shapefile (5, 15 or 25)")
    geometries = []
    pos = 100
    while pos + 8 <= len(data):
        number, length_words = struct.unpack(">ii", data[pos:pos + 8])
        content = data[pos + 8: pos + 8 + 2 * length_words]
        pos += 8 + 2 * length_words
        if len(content) < 2 * length_words:
            raise ValueError(f"{shp}: record {number} truncated")
        rtype = struct.unpack("<i", content[:4])[0]
        if rtype == 0:
            geometries.append(shapely.Polygon())
            continue
        if rtype not in _POLYGON_TYPES:
            raise ValueError(f"{shp}: record {number} has shape type {rtype}; expected a polygon")
        n_parts, n_points = struct.unpack("<ii", content[36:44])
        parts = list(struct.unpack(f"<{n_parts}i", content[44:44 + 4 * n_parts])) + [n_points]
        start = 44 + 4 * n_parts
        pts = np.frombuffer(content, dtype="<f8", count=2 * n_points, offset=start).reshape(-1, 2)
        rings = [pts[parts[i]:parts[i + 1]] for i in range(n_parts)]
        geometries.append(_assemble(rings, f"{shp} record {number}"))
    dbf = shp.with_suffix(".dbf")
    records = _read_dbf(dbf) if dbf.is_file() else [{} for _ in geometries]
    if len(records) != len(geometries):
        raise ValueError(f"{shp}: {len(geometries)} shapes but {len(records)} attribute records in {dbf}")
    return geometries, records
