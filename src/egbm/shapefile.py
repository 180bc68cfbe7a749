"""The binary layout shared by the shapefile readers (ESRI Shapefile Technical Description, 1998).

:mod:`egbm.thinsection.shapefile` reads polylines (traces) and :mod:`egbm.imaging.shapefile`
reads polygons (grain maps); both records store their rings or lines the same way, so the file
header, the record walk, the part/point arrays and the dBASE table are read here once. What a
record means (which shape types are accepted, how attribute text becomes a value) stays with
each reader.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass
from pathlib import Path

import numpy as np

FILE_CODE = 9994
HEADER_BYTES = 100


@dataclass(frozen=True)
class ShpRecord:
    """One record of a .shp file: its 1-based ``number``, ``shape_type`` and raw ``content``."""

    number: int
    shape_type: int
    content: bytes


@dataclass(frozen=True)
class DbfField:
    """One column of a dBASE table: ``name``, ``type`` (C, N, F, D, L), ``length``, ``decimals``."""

    name: str
    type: str
    length: int
    decimals: int


def read_shp_records(path) -> tuple[int, list[ShpRecord]]:
    """The file's shape type and its records, in file order.

    Raises ``ValueError`` naming the file for a bad header and the record for a truncated one.
    """
    data = Path(path).read_bytes()
    code = struct.unpack(">i", data[:4])[0] if len(data) >= 4 else None
    if len(data) < HEADER_BYTES or code != FILE_CODE:
        raise ValueError(
            f"{path}: not an ESRI shapefile (bad header: file code {code}, "
            f"{len(data)} bytes); expected file code {FILE_CODE} and a {HEADER_BYTES}-byte header"
        )
    shape_type = struct.unpack("<i", data[32:36])[0]
    records, pos = [], HEADER_BYTES
    while pos + 8 <= len(data):
        number, length_words = struct.unpack(">ii", data[pos:pos + 8])
        content = data[pos + 8:pos + 8 + 2 * length_words]
        pos += 8 + 2 * length_words
        if len(content) < max(4, 2 * length_words):
            raise ValueError(f"{path}: record {number} truncated")
        records.append(ShpRecord(number, struct.unpack("<i", content[:4])[0], content))
    return shape_type, records


def record_parts(content: bytes) -> list[np.ndarray]:
    """X/Y points of each part (line or ring) of a PolyLine/Polygon record (Z, M ignored).

    Returns one ``(n, 2)`` float64 array per part, in the file's coordinates.
    """
    n_parts, n_points = struct.unpack("<ii", content[36:44])
    bounds = [*np.frombuffer(content, "<i4", n_parts, 44).tolist(), n_points]
    points = np.frombuffer(content, "<f8", 2 * n_points, 44 + 4 * n_parts).reshape(-1, 2)
    return [points[bounds[k]:bounds[k + 1]].copy() for k in range(n_parts)]


def read_dbf_rows(path, *, encoding: str | None = None) -> tuple[list[DbfField], list[list[str] | None]]:
    """Columns of a dBASE III table and each record's stripped field texts (None if deleted).

    ``encoding``: of the text; None reads the .cpg file beside the table, else latin-1.
    Raises ``ValueError`` naming the file for a truncated header or record area.
    """
    path = Path(path)
    data = path.read_bytes()
    if len(data) < 32:
        raise ValueError(f"{path}: truncated dBASE header; expected at least 32 bytes")
    n_records, header_len, record_len = struct.unpack("<IHH", data[4:12])
    fields, pos = [], 32
    while pos < header_len - 1 and data[pos] != 0x0D:
        desc = data[pos:pos + 32]
        name = desc[:11].split(b"\x00", 1)[0].decode("ascii", "replace")
        fields.append(DbfField(name, chr(desc[11]), desc[16], desc[17]))
        pos += 32
    if header_len + n_records * record_len > len(data):
        raise ValueError(
            f"{path}: truncated dBASE records; expected {n_records} records of {record_len} bytes"
        )
    if encoding is None:
        cpg = path.with_suffix(".cpg")
        encoding = cpg.read_text().strip() if cpg.is_file() else "latin-1"
    rows: list[list[str] | None] = []
    for k in range(n_records):
        record = data[header_len + k * record_len:header_len + (k + 1) * record_len]
        if record[:1] == b"*":
            rows.append(None)
            continue
        texts, offset = [], 1
        for field in fields:
            texts.append(record[offset:offset + field.length].decode(encoding, "replace").strip())
            offset += field.length
        rows.append(texts)
    return fields, rows
