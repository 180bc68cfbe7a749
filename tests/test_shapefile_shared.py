"""The shared shapefile access (egbm.shapefile, through pyshp) on small hand-built files."""

import struct

import numpy as np
import pytest

from egbm.imaging.shapefile import read_polygon_shapefile
from egbm.shapefile import read_dbf_records, read_shp_records
from egbm.thinsection.shapefile import read_dbf, read_polylines


def _polyline_record(number: int, parts: list[list[tuple[float, float]]], shape_type=3) -> bytes:
    points = [p for part in parts for p in part]
    starts = np.cumsum([0] + [len(part) for part in parts[:-1]]).tolist()
    body = struct.pack("<i4d", shape_type, 0, 0, 0, 0)
    body += struct.pack("<ii", len(parts), len(points))
    body += struct.pack(f"<{len(parts)}i", *starts)
    body += b"".join(struct.pack("<2d", *p) for p in points)
    return struct.pack(">ii", number, len(body) // 2) + body


def _shp(records: list[bytes], shape_type=3, file_code=9994) -> bytes:
    content = b"".join(records)
    header = struct.pack(">i", file_code) + b"\0" * 20 + struct.pack(">i", (100 + len(content)) // 2)
    header += struct.pack("<ii", 1000, shape_type) + b"\0" * 64
    return header + content


def _dbf(fields: list[tuple[str, str, int, int]], rows: list[tuple[bool, list[str]]]) -> bytes:
    record_len = 1 + sum(f[2] for f in fields)
    header_len = 32 + 32 * len(fields) + 1
    out = struct.pack("<B3BIHH", 3, 24, 1, 1, len(rows), header_len, record_len) + b"\0" * 20
    for name, ftype, length, decimals in fields:
        out += name.encode().ljust(11, b"\0") + ftype.encode() + b"\0" * 4
        out += bytes([length, decimals]) + b"\0" * 14
    out += b"\r"
    for deleted, texts in rows:
        out += b"*" if deleted else b" "
        out += b"".join(t.encode("latin-1").ljust(f[2]) for t, f in zip(texts, fields))
    return out + b"\x1a"


def test_records_and_parts_of_a_polyline_file(tmp_path):
    path = tmp_path / "lines.shp"
    two_parts = [[(0.0, 0.0), (1.0, 2.0)], [(5.0, 5.0), (6.0, 7.0), (8.0, 9.0)]]
    path.write_bytes(_shp([_polyline_record(1, two_parts), _polyline_record(2, [[(3, 4), (5, 6)]])]))
    shape_type, records = read_shp_records(path)
    assert shape_type == 3
    assert [r.number for r in records] == [1, 2]
    parts = records[0].parts
    assert [p.shape for p in parts] == [(2, 2), (3, 2)]
    np.testing.assert_array_equal(parts[1], [[5, 5], [6, 7], [8, 9]])
    assert [len(s) for s in read_polylines(path)] == [2, 1]


def test_bad_header_names_the_file_in_both_readers(tmp_path):
    path = tmp_path / "wrong.shp"
    path.write_bytes(_shp([], file_code=1234))
    with pytest.raises(ValueError, match=r"wrong\.shp.*file code 1234.*expected file code 9994"):
        read_polylines(path)
    with pytest.raises(ValueError, match=r"wrong\.shp.*file code 1234"):
        read_polygon_shapefile(path)
    short = tmp_path / "short.shp"
    short.write_bytes(b"\0\0\x27\x0a")
    with pytest.raises(ValueError, match=r"short\.shp.*100-byte header"):
        read_shp_records(short)


def test_truncated_file_names_the_file(tmp_path):
    path = tmp_path / "cut.shp"
    path.write_bytes(_shp([_polyline_record(1, [[(0, 0), (1, 1)]])])[:-8])
    with pytest.raises(ValueError, match=r"cut\.shp: truncated shapefile .*expected the length"):
        read_shp_records(path)


def test_wrong_shape_type_is_refused_by_each_reader(tmp_path):
    path = tmp_path / "lines.shp"
    path.write_bytes(_shp([_polyline_record(1, [[(0, 0), (1, 1)]])]))
    with pytest.raises(ValueError, match=r"lines\.shp: shape type 3; expected a polygon"):
        read_polygon_shapefile(path)


def test_dbf_rows_keep_deleted_places_and_read_the_cpg_encoding(tmp_path):
    path = tmp_path / "attrs.dbf"
    fields = [("mineral", "C", 10, 0), ("n", "N", 6, 0), ("w", "N", 8, 2)]
    rows = [(False, ["quartz", "3", "1.50"]), (True, ["gone", "1", "0"]), (False, ["bïotite", "", ""])]
    path.write_bytes(_dbf(fields, rows))
    records = read_dbf_records(path, default_encoding="latin-1")
    assert records == [{"mineral": "quartz", "n": 3, "w": 1.5}, None,
                       {"mineral": "bïotite", "n": None, "w": None}]
    # the trace reader keeps the deleted row in place (None), reads text as UTF-8 without a
    # .cpg and gives blank text as None
    assert read_dbf(path)[0] == {"mineral": "quartz", "n": 3, "w": 1.5}
    assert read_dbf(path)[1] is None
    assert read_dbf(path)[2]["mineral"] == "b\ufffdotite"  # latin-1 bytes read as UTF-8
    (tmp_path / "attrs.cpg").write_text("ISO-8859-1")
    assert read_dbf(path)[2] == {"mineral": "bïotite", "n": None, "w": None}


def test_truncated_dbf_names_the_file(tmp_path):
    path = tmp_path / "attrs.dbf"
    path.write_bytes(_dbf([("n", "N", 6, 0)], [(False, ["1"]), (False, ["2"])])[:-5])
    with pytest.raises(ValueError, match=r"attrs\.dbf: truncated dBASE table"):
        read_dbf_records(path)
    path.write_bytes(b"\x03" * 10)
    with pytest.raises(ValueError, match=r"attrs\.dbf: truncated dBASE header"):
        read_dbf(path)
