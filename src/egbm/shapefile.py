"""Shapefile access shared by the trace and grain-map readers, through pyshp.

:mod:`egbm.thinsection.shapefile` reads polylines (traces) and :mod:`egbm.imaging.shapefile`
reads polygons (grain maps). pyshp parses the .shp and the dBASE table; this module opens the
files the same way for both readers and turns pyshp's failures into one-line errors that name
the file and what was expected. What a record means (which shape types are accepted, how a
ring becomes a polygon) stays with each reader.
"""

from __future__ import annotations

import struct
from contextlib import ExitStack
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import shapefile  # pyshp

FILE_CODE = 9994
HEADER_BYTES = 100


@dataclass(frozen=True)
class ShpRecord:
    """One record of a .shp file: its 1-based ``number``, ``shape_type`` and ``parts``.

    ``parts`` holds one ``(n, 2)`` float64 array of X/Y points per part (line or ring), in the
    file's coordinates; Z and M values are dropped. A null shape has no parts.
    """

    number: int
    shape_type: int
    parts: list[np.ndarray]


def _check_header(path: Path) -> None:
    """Refuse a file that is not a shapefile: pyshp reads any 100 bytes as a header."""
    with open(path, "rb") as fh:
        head = fh.read(HEADER_BYTES)
    code = struct.unpack(">i", head[:4])[0] if len(head) >= 4 else None
    if len(head) < HEADER_BYTES or code != FILE_CODE:
        raise ValueError(
            f"{path}: not an ESRI shapefile (bad header: file code {code}, "
            f"{path.stat().st_size} bytes); expected file code {FILE_CODE} and a "
            f"{HEADER_BYTES}-byte header"
        )


def _parts(shape) -> list[np.ndarray]:
    points = np.asarray(shape.points, dtype=np.float64).reshape(-1, 2)
    bounds = [*shape.parts, len(points)]
    return [points[bounds[k]:bounds[k + 1]].copy() for k in range(len(shape.parts))]


def read_shp_records(path) -> tuple[int, list[ShpRecord]]:
    """The file's shape type and its records, in file order.

    Raises ``ValueError`` naming the file for a bad header or a file shorter than its header
    declares, and the record for one that cannot be read.
    """
    path = Path(path)
    _check_header(path)
    with open(path, "rb") as shp:
        try:
            reader = shapefile.Reader(shp=shp)
        except shapefile.ShapefileException as exc:
            raise ValueError(f"{path}: truncated shapefile ({exc}); expected the length its "
                             "header declares") from exc
        records = []
        for k, shape in enumerate(_iter_shapes(reader, path)):
            records.append(ShpRecord(k + 1, int(shape.shapeType), _parts(shape)))
        return int(reader.shapeType), records


def _iter_shapes(reader, path: Path):
    """The shapes one by one; a record cut short (pyshp's struct or value error) is named."""
    it = reader.iterShapes()
    number = 0
    while True:
        number += 1
        try:
            shape = next(it)
        except StopIteration:
            return
        except (struct.error, ValueError, shapefile.ShapefileException) as exc:
            raise ValueError(f"{path}: record {number} unreadable ({exc})") from exc
        yield shape


def read_dbf_records(path, *, default_encoding: str = "utf-8") -> list[dict | None]:
    """Each record of a dBASE table as a dict of field -> value, None where it is deleted.

    pyshp types the values: numbers (N, F) as int or float (None if blank or unreadable),
    text (C) stripped, dates (D) as ``datetime.date``, logicals (L) as bool. The text encoding
    is the .cpg file's beside the table, else ``default_encoding``; undecodable bytes become
    U+FFFD. Raises ``ValueError`` naming the file for a truncated header or record area (pyshp
    compares the file's length with the one its header declares).
    """
    path = Path(path)
    if path.stat().st_size < 32:
        raise ValueError(f"{path}: truncated dBASE header; expected at least 32 bytes")
    cpg = path.with_suffix(".cpg")
    with ExitStack() as files:
        kwargs = {"dbf": files.enter_context(open(path, "rb")), "encodingErrors": "replace"}
        if cpg.is_file():
            kwargs["cpg"] = files.enter_context(open(cpg, "rb"))
        else:
            kwargs["encoding"] = default_encoding
        try:
            reader = shapefile.Reader(**kwargs)
        except shapefile.ShapefileException as exc:
            raise ValueError(f"{path}: truncated dBASE table ({exc})") from exc
        names = [f.name for f in reader.fields[1:]]  # fields[0] is pyshp's deletion flag
        out: list[dict | None] = []
        for k in range(reader.numRecords):
            try:
                rec = reader.record(k)
            except (struct.error, shapefile.ShapefileException) as exc:
                raise ValueError(f"{path}: dBASE record {k + 1} unreadable ({exc})") from exc
            out.append(None if rec is None else dict(zip(names, list(rec), strict=True)))
        return out
