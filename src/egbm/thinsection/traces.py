"""Readers of microcrack traces and the checks every trace passes before statistics.

All readers return a :class:`TraceTable`: one row per trace with its polyline in metres, and a
list of :class:`Problem` records for input that could not be used. Nothing is dropped silently:
:func:`raise_or_skip` turns the problems into one error listing every bad line or feature, or,
when the caller asks to skip them, into a count per kind that goes into ``stats.json``.

Coordinates are read as given (x to the right, y up); orientations are measured
counter-clockwise from +x and reduced to [0, 180) degrees. Image coordinates (y down) give the
mirror image, ``180 - angle``; convert before if that matters.
"""

from __future__ import annotations

import json
import math
import re
from collections import defaultdict
from pathlib import Path

import numpy as np
import pandas as pd

from egbm import minerals
from egbm.tables import read_table, read_text
from egbm.thinsection.trace_rows import (
    MINERAL_PROPERTIES,
    Problem,
    TraceTable,
    canonical_mineral,
    feature_rows,
    polyline_geometry,
    rows_to_table,
)

#: metres per unit of trace coordinates; ``px`` needs a pixel size
UNIT_TO_M = {"m": 1.0, "mm": 1e-3, "um": 1e-6}
FORMATS = ("csv", "fracpaq", "geojson", "shapefile")
CSV_COLUMNS = ("section", "mineral", "x1", "y1", "x2", "y2")

#: what each kind of problem expected, used in the error text
EXPECTED = {
    "parse": "a trace record",
    "zero_length": "a trace of positive length",
    "outside": "a trace at least partly inside its section boundary",
    "unknown_mineral": f"a mineral name, one of {sorted(minerals.CODES)}",
    "unknown_section": "a section that has a boundary",
}


class TraceInputError(ValueError):
    """Bad trace input; ``problems`` holds every bad record."""

    def __init__(self, message: str, problems: list[Problem]):
        super().__init__(message)
        self.problems = problems


def unit_scale(unit: str, pixel_size_m: float | None = None) -> float:
    """Metres per coordinate unit (``m``, ``mm``, ``um`` or ``px`` with ``pixel_size_m``)."""
    if unit == "px":
        if not pixel_size_m or pixel_size_m <= 0:
            raise ValueError("unit 'px' needs a positive pixel size (--pixel-size-mm)")
        return float(pixel_size_m)
    if unit not in UNIT_TO_M:
        raise ValueError(f"unknown unit {unit!r}; expected one of {sorted(UNIT_TO_M) + ['px']}")
    return UNIT_TO_M[unit]


_SPLIT = re.compile(r"[,\t ;]+")


def read_fracpaq(path, *, scale_m: float, mineral: str | None = None,
                 section: str | None = None, polyline: str = "trace") -> TraceTable:
    """Read a FracPaQ node file: one trace per line, ``x1 y1 x2 y2 [x3 y3 ...]``.

    Parameters
    ----------
    path : path-like
        Comma-, tab- or space-separated text; blank lines are ignored, a trailing separator is
        allowed.
    scale_m : float
        Metres per coordinate unit.
    mineral, section : str, optional
        Assigned to every trace (the format has neither); section defaults to the file stem.
    polyline : {"trace", "segments"}
        Keep a polyline as one trace with its polyline length, or split it into segments.

    A line that is not an even count (>= 4) of numbers is a ``parse`` problem.
    """
    path = Path(path)
    rows, problems = [], []
    # a byte-order mark is dropped (spreadsheet "CSV UTF-8"); bytes that are not UTF-8 become
    # U+FFFD and so a parse problem on their line
    content = path.read_bytes().decode("utf-8-sig", errors="replace")
    lines = content.replace("\r\n", "\n").replace("\r", "\n").split("\n")
    for lineno, line in enumerate(lines, start=1):
        text = line.strip()
        if not text:
            continue
        parts = [p for p in _SPLIT.split(text) if p]
        try:
            values = [float(p) for p in parts]
        except ValueError:
            problems.append(Problem(path.name, lineno, "parse",
                                    f"not a number in {text[:40]!r}"))
            continue
        if len(values) < 4 or len(values) % 2:
            problems.append(Problem(path.name, lineno, "parse",
                                    f"{len(values)} numbers, need an even count >= 4"))
            continue
        if not all(math.isfinite(v) for v in values):
            problems.append(Problem(path.name, lineno, "parse", "non-finite coordinate"))
            continue
        coords = np.asarray(values).reshape(-1, 2) * scale_m
        rows.append({"source": path.name, "record": lineno, "record_name": "line",
                     "section": section or path.stem, "mineral": mineral, "coords_m": coords})
    return rows_to_table(rows, problems, polyline)


def read_traces_csv(path, *, scale_m: float, mineral: str | None = None,
                    section: str | None = None) -> TraceTable:
    """Read a CSV with columns ``section, mineral, x1, y1, x2, y2`` (one straight trace a row).

    ``section``/``mineral`` columns may be missing when the arguments give them. Extra columns
    are ignored. Line numbers count the header as line 1.
    """
    path = Path(path)
    frame = read_table(path, what="traces CSV (section, mineral, x1, y1, x2, y2)", dtype=str,
                       keep_default_na=False)
    frame.columns = [c.strip().lower() for c in frame.columns]
    header = list(frame.columns)
    need = [c for c in CSV_COLUMNS if c not in header
            and not (c == "section" and section) and not (c == "mineral" and mineral)]
    if need:
        raise ValueError(f"{path}: missing column(s) {need}; expected columns "
                         f"{list(CSV_COLUMNS)} (got {header})")
    rows, problems = [], []
    for lineno, record in zip(frame.index, frame.to_dict("records"), strict=True):
        # a row shorter than the header has NaN in the missing fields: treat them as empty
        rec = {k: (v.strip() if isinstance(v, str) else None) for k, v in record.items()}
        try:
            xy = [float(rec[c]) for c in ("x1", "y1", "x2", "y2")]
            if not all(math.isfinite(v) for v in xy):
                raise ValueError
        except (TypeError, ValueError):
            problems.append(Problem(path.name, int(lineno), "parse",
                                    "x1, y1, x2, y2 must be finite numbers"))
            continue
        rows.append({"source": path.name, "record": int(lineno), "record_name": "line",
                     "section": rec.get("section") or section or path.stem,
                     "mineral": rec.get("mineral") or mineral,
                     "coords_m": np.asarray(xy).reshape(2, 2) * scale_m})
    return rows_to_table(rows, problems, "trace")


def read_traces_geojson(path, *, scale_m: float, mineral: str | None = None,
                        section: str | None = None, polyline: str = "trace",
                        mineral_property: str | None = None) -> TraceTable:
    """Read GeoJSON LineString / MultiLineString features (feature numbers are 0-based).

    The mineral comes from ``mineral_property`` (default: the first present of
    ``mineral, phase, name``; a null value falls back to ``mineral``), the section from a
    ``section`` property or ``section``/the file stem. Each part of a MultiLineString is a trace.
    """
    path = Path(path)
    try:
        data = json.loads(read_text(path, what="GeoJSON file"))
    except json.JSONDecodeError as exc:
        raise ValueError(f"{path}: not valid JSON ({exc})") from exc
    features = data.get("features") if isinstance(data, dict) else None
    if features is None:
        raise ValueError(f"{path}: expected a GeoJSON FeatureCollection with 'features'")
    rows, problems = [], []
    props_to_try = (mineral_property,) if mineral_property else MINERAL_PROPERTIES
    for index, feature in enumerate(features):
        geometry = (feature or {}).get("geometry") or {}
        props = (feature or {}).get("properties") or {}
        gtype = geometry.get("type")
        if gtype == "LineString":
            parts = [geometry.get("coordinates")]
        elif gtype == "MultiLineString":
            parts = geometry.get("coordinates") or []
        else:
            problems.append(Problem(path.name, index, "parse",
                                    f"geometry {gtype!r}, need LineString/MultiLineString",
                                    "feature"))
            continue
        new_rows, new_problems = feature_rows(
            path, index, parts, props, names_to_try=props_to_try, mineral=mineral,
            section=section, scale_m=scale_m, bad_part="need >= 2 finite [x, y] positions")
        rows += new_rows
        problems += new_problems
    return rows_to_table(rows, problems, polyline)


def read_traces(path, *, format: str | None = None, scale_m: float, mineral: str | None = None,
                section: str | None = None, polyline: str = "trace") -> TraceTable:
    """Read traces in any supported format (guessed from the suffix when ``format`` is None:
    ``.csv`` csv, ``.geojson``/``.json`` geojson, ``.shp`` shapefile, else fracpaq)."""
    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"traces file not found: {path}")
    if format is None:
        format = {".csv": "csv", ".geojson": "geojson", ".json": "geojson",
                  ".shp": "shapefile"}.get(path.suffix.lower(), "fracpaq")
    if format == "csv":
        return read_traces_csv(path, scale_m=scale_m, mineral=mineral, section=section)
    if format == "fracpaq":
        return read_fracpaq(path, scale_m=scale_m, mineral=mineral, section=section,
                            polyline=polyline)
    if format == "geojson":
        return read_traces_geojson(path, scale_m=scale_m, mineral=mineral, section=section,
                                   polyline=polyline)
    if format == "shapefile":
        from egbm.thinsection.shapefile import read_traces_shapefile

        return read_traces_shapefile(path, scale_m=scale_m, mineral=mineral, section=section,
                                     polyline=polyline)
    raise ValueError(f"unknown traces format {format!r}; expected one of {FORMATS}")


def check_traces(table: TraceTable, *, boundaries: dict | None = None) -> TraceTable:
    """Flag unknown minerals and zero-length traces; clip to section boundaries.

    Parameters
    ----------
    table : TraceTable
        As read.
    boundaries : dict of str -> shapely geometry, optional
        Section name -> boundary polygon in metres. A trace partly outside is clipped to it
        (each inside piece becomes a trace, as fractopo truncates); a trace wholly outside, or
        in a section without a boundary while others have one, is a problem.

    Returns
    -------
    TraceTable
        Only the usable traces (mineral canonical), with all problems so far and the count of
        clipped traces.
    """
    frame = table.frame
    problems = list(table.problems)
    keep_rows = []
    clipped = 0
    if boundaries:
        from shapely.geometry import LineString
        from shapely.prepared import prep

        prepared = {name: prep(g) for name, g in boundaries.items()}
    for row in frame.itertuples(index=False):
        where = dict(file=row.source, record=row.record, record_name=row.record_name)
        name = canonical_mineral(row.mineral)
        if name is None:
            detail = "no mineral given" if row.mineral in (None, "") else f"got {row.mineral!r}"
            problems.append(Problem(kind="unknown_mineral", detail=detail, **where))
            continue
        if not row.length_m > 0:
            problems.append(Problem(kind="zero_length", detail="all nodes coincide", **where))
            continue
        pieces = [row.coords_m]
        if boundaries:
            if row.section not in boundaries:
                problems.append(Problem(kind="unknown_section", detail=f"section {row.section!r}"
                                        f" not among {sorted(boundaries)}", **where))
                continue
            line = LineString(row.coords_m)
            if not prepared[row.section].contains(line):
                inside = line.intersection(boundaries[row.section])
                pieces = [np.asarray(g.coords) for g in getattr(inside, "geoms", [inside])
                          if g.geom_type == "LineString" and not g.is_empty and g.length > 0]
                if not pieces:
                    problems.append(Problem(kind="outside", detail=f"no part inside section "
                                            f"{row.section!r}", **where))
                    continue
                clipped += 1
        for piece in pieces:
            length, angle = polyline_geometry(piece)
            keep_rows.append({**row._asdict(), "mineral": name, "coords_m": piece,
                              "length_m": length, "orientation_deg": angle})
    out = pd.DataFrame(keep_rows, columns=frame.columns)
    return TraceTable(out, problems, table.clipped + clipped)


def _format_records(numbers: list[int], limit: int = 60) -> str:
    shown = ", ".join(str(n) for n in numbers[:limit])
    return shown + (f", ... and {len(numbers) - limit} more" if len(numbers) > limit else "")


def describe_problems(problems: list[Problem]) -> str:
    """One paragraph per (file, kind): how many, what was expected, which lines/features."""
    groups: dict[tuple, list[Problem]] = defaultdict(list)
    for p in problems:
        groups[(p.file, p.kind, p.record_name)].append(p)
    lines = []
    for (file, kind, record_name), items in groups.items():
        numbers = sorted({p.record for p in items})
        details = sorted({p.detail for p in items if p.detail})
        example = f" (e.g. {details[0]})" if details else ""
        label = "features" if record_name == "feature" else "lines"
        lines.append(f"{file}: {len(numbers)} {label} with {kind.replace('_', ' ')}, expected "
                     f"{EXPECTED.get(kind, kind)}{example}: {label} {_format_records(numbers)}")
    return "\n".join(lines)


def raise_or_skip(problems: list[Problem], *, skip: bool) -> dict:
    """Raise :class:`TraceInputError` listing every problem, or count the skipped ones.

    Returns ``{"total": n, "<kind>": n, ...}`` (empty counts when there are no problems).
    """
    counts: dict[str, int] = defaultdict(int)
    for p in problems:
        counts[p.kind] += 1
    if problems and not skip:
        raise TraceInputError(describe_problems(problems)
                              + "\n(pass --skip-bad-lines / skip_bad_records=True to skip them)",
                              problems)
    return {"total": len(problems), **dict(counts)}
