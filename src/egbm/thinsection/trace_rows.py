"""Trace rows shared by every trace reader (CSV, FracPaQ, GeoJSON, shapefile): the
:class:`Problem` and :class:`TraceTable` records, a polyline's length and orientation, mineral
names, and the rows of one feature. It sits below :mod:`egbm.thinsection.traces` and
:mod:`egbm.thinsection.shapefile`, so neither imports the other's internals.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from egbm import minerals

#: how a polyline becomes rows: one trace, or one row per segment
POLYLINE_MODES = ("trace", "segments")


@dataclass(frozen=True)
class Problem:
    """One unusable record: ``file``, ``record`` (1-based line, or 0-based feature index),
    ``kind`` (a key of :data:`EXPECTED`) and a short ``detail``."""

    file: str
    record: int
    kind: str
    detail: str = ""
    record_name: str = "line"


@dataclass
class TraceTable:
    """Traces read from one file.

    ``frame`` columns: ``source`` (file name), ``record`` (line number or feature index),
    ``record_name`` ("line" or "feature"), ``section``, ``mineral`` (a canonical name or the
    raw text when unknown), ``coords_m`` ((K, 2) ndarray, K >= 2, metres), ``length_m`` [m] and
    ``orientation_deg`` [deg, [0, 180)].
    """

    frame: pd.DataFrame
    problems: list[Problem] = field(default_factory=list)
    clipped: int = 0


def polyline_geometry(coords: np.ndarray) -> tuple[float, float]:
    """Length [same unit as coords] and axial orientation [deg] of a polyline.

    The orientation is the length-weighted axial mean of the segment directions (doubled
    angles), so a gently curved trace keeps its overall direction (paper Appendix A1, rule 1).
    """
    d = np.diff(coords, axis=0)
    seg = np.hypot(d[:, 0], d[:, 1])
    length = float(seg.sum())
    if length <= 0:
        return 0.0, math.nan
    doubled = 2.0 * np.arctan2(d[:, 1], d[:, 0])
    c, s = np.sum(seg * np.cos(doubled)), np.sum(seg * np.sin(doubled))
    if math.hypot(c, s) <= 1e-12 * length:  # e.g. a closed loop: fall back to the chord
        chord = coords[-1] - coords[0]
        return length, float(np.mod(math.degrees(math.atan2(chord[1], chord[0])), 180.0))
    return length, float(np.mod(math.degrees(math.atan2(s, c)) / 2.0, 180.0))


def canonical_mineral(name) -> str | None:
    """Canonical mineral name, or None when ``name`` is not a known mineral."""
    if name is None or (isinstance(name, float) and math.isnan(name)) or str(name).strip() == "":
        return None
    try:
        return minerals.NAMES[minerals.code_of(str(name))]
    except ValueError:
        return None


def rows_to_table(rows: list[dict], problems: list[Problem], polyline: str) -> TraceTable:
    """Build the frame; split polylines into segments when asked."""
    if polyline not in POLYLINE_MODES:
        raise ValueError(f"polyline mode {polyline!r}; expected one of {POLYLINE_MODES}")
    out = []
    for row in rows:
        pieces = [row["coords_m"]]
        if polyline == "segments" and len(row["coords_m"]) > 2:
            c = row["coords_m"]
            pieces = [c[i:i + 2] for i in range(len(c) - 1)]
        for piece in pieces:
            length, angle = polyline_geometry(piece)
            out.append({**row, "coords_m": piece, "length_m": length, "orientation_deg": angle})
    columns = ["source", "record", "record_name", "section", "mineral", "coords_m", "length_m",
               "orientation_deg"]
    return TraceTable(pd.DataFrame(out, columns=columns), problems)


MINERAL_PROPERTIES = ("mineral", "Mineral", "MINERAL", "phase", "name")


def feature_rows(path: Path, index: int, parts, props: dict, *, names_to_try, mineral,
                  section, scale_m: float, bad_part: str) -> tuple[list[dict], list[Problem]]:
    """Trace rows of one feature (GeoJSON feature or shapefile record), one per part.

    The mineral is the first of ``names_to_try`` set in ``props`` (else ``mineral``), the section
    ``props['section']`` (else ``section``, else the file stem). A part with fewer than two
    finite [x, y] positions becomes a problem described by ``bad_part``.
    """
    name = next((props[p] for p in names_to_try if props.get(p) not in (None, "")), None)
    rows, problems = [], []
    for part in parts:
        try:
            coords = np.asarray(part, dtype=float)[:, :2]
            if coords.shape[0] < 2 or not np.all(np.isfinite(coords)):
                raise ValueError
        except (TypeError, ValueError, IndexError):
            problems.append(Problem(path.name, index, "parse", bad_part, "feature"))
            continue
        rows.append({"source": path.name, "record": index, "record_name": "feature",
                     "section": str(props.get("section") or section or path.stem),
                     "mineral": name if name is not None else mineral,
                     "coords_m": coords * scale_m})
    return rows, problems
