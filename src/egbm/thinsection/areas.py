"""Mineral areas of thin sections: from a table, a mineral raster (equation 1) or polygons.

Every reader returns :class:`AreaTable`: a frame with ``section``, ``mineral``, ``area_m2`` and,
where the input defines one, the section boundary (shapely geometry in metres) against which
traces are clipped.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from egbm import minerals
from egbm.tables import read_table, read_text
from egbm.thinsection.traces import UNIT_TO_M, canonical_mineral


@dataclass
class AreaTable:
    """``frame``: section, mineral, area_m2 (one row per pair); ``boundaries``: section ->
    shapely geometry [m]; ``pixel_counts``: section -> {mineral: pixels} for rasters."""

    frame: pd.DataFrame
    boundaries: dict = field(default_factory=dict)
    pixel_counts: dict = field(default_factory=dict)

    def area_of(self, mineral: str) -> float:
        """Total area of ``mineral`` over all sections [m^2]."""
        return float(self.frame.loc[self.frame["mineral"] == mineral, "area_m2"].sum())


AREA_COLUMNS = {"area_m2": 1.0, "area_mm2": 1e-6, "area_um2": 1e-12}


def read_areas_csv(path, *, unit: str = "mm") -> AreaTable:
    """Read a CSV with columns ``section, mineral`` and an area column.

    The area column is ``area_m2``, ``area_mm2`` or ``area_um2``, or ``area`` in ``unit``^2.
    Repeated (section, mineral) rows are summed. Unknown minerals or non-positive/non-numeric
    areas raise ``ValueError`` listing the lines.
    """
    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"areas file not found: {path}")
    frame = read_table(path, what="areas CSV (section, mineral, area_mm2)", dtype=str,
                       skipinitialspace=True)
    frame.columns = [c.strip().lower() for c in frame.columns]
    area_col = next((c for c in AREA_COLUMNS if c in frame.columns), None)
    if area_col is not None:
        factor = AREA_COLUMNS[area_col]
    elif "area" in frame.columns:
        area_col, factor = "area", UNIT_TO_M[unit] ** 2
    else:
        raise ValueError(f"{path}: no area column; expected 'area_mm2', 'area_m2', 'area_um2' "
                         f"or 'area' (in {unit}^2), got {list(frame.columns)}")
    if "mineral" not in frame.columns:
        raise ValueError(f"{path}: missing column 'mineral'; expected section, mineral, area")
    if "section" not in frame.columns:
        frame["section"] = path.stem
    bad_mineral, bad_area, rows = [], [], []
    for i, rec in zip(frame.index, frame.itertuples(index=False), strict=True):
        name = canonical_mineral(rec.mineral)
        try:
            area = float(getattr(rec, area_col)) * factor
        except (TypeError, ValueError):
            area = math.nan
        if name is None:
            bad_mineral.append(i)
        elif not (math.isfinite(area) and area >= 0):
            bad_area.append(i)
        else:
            rows.append({"section": str(rec.section), "mineral": name, "area_m2": area})
    errors = []
    if bad_mineral:
        errors.append(f"{path.name}: unknown mineral on lines {bad_mineral}; expected one of "
                      f"{sorted(minerals.CODES)}")
    if bad_area:
        errors.append(f"{path.name}: column {area_col!r} must be a number >= 0 on lines "
                      f"{bad_area}")
    if errors:
        raise ValueError("\n".join(errors))
    out = pd.DataFrame(rows, columns=["section", "mineral", "area_m2"])
    out = out.groupby(["section", "mineral"], as_index=False, sort=False)["area_m2"].sum()
    return AreaTable(out)


def areas_from_raster(path, *, pixel_size_m: float, section: str | None = None) -> AreaTable:
    """Mineral areas from a label raster (equation 1: A = a * N_pix).

    Parameters
    ----------
    path : path-like
        Single-channel PNG (or TIFF) of mineral codes (0 outside, 1 quartz, 2 K-feldspar,
        3 plagioclase, 4 biotite; :mod:`egbm.minerals`).
    pixel_size_m : float
        Side of one pixel [m]; the pixel area is its square.
    section : str, optional
        Section name; defaults to the file stem.

    The section boundary is the raster extent, ``[0, W s] x [0, H s]`` in trace coordinates.
    """
    import cv2
    from shapely.geometry import box

    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"areas raster not found: {path}")
    if not pixel_size_m or pixel_size_m <= 0:
        raise ValueError(f"{path}: a raster needs a positive pixel size (--pixel-size-mm)")
    labels = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if labels is None:
        raise ValueError(f"{path}: cannot read the raster (expected a single-channel PNG/TIFF)")
    if labels.ndim != 2:
        raise ValueError(f"{path}: expected a single-channel label raster of mineral codes, got "
                         f"shape {labels.shape}")
    codes, counts = np.unique(labels, return_counts=True)
    allowed = {minerals.OUTSIDE, *minerals.NAMES}
    unknown = {int(c): int(n) for c, n in zip(codes, counts) if int(c) not in allowed}
    if unknown:
        raise ValueError(f"{path}: pixel values {unknown} (value: pixel count) are not mineral "
                         f"codes; expected {sorted(allowed)}")
    section = section or path.stem
    pixel_area = pixel_size_m ** 2
    pixel_counts = {minerals.NAMES[int(c)]: int(n) for c, n in zip(codes, counts)
                    if int(c) in minerals.NAMES}
    rows = [{"section": section, "mineral": m, "area_m2": n * pixel_area}
            for m, n in pixel_counts.items()]
    height, width = labels.shape
    boundary = box(0.0, 0.0, width * pixel_size_m, height * pixel_size_m)
    return AreaTable(pd.DataFrame(rows, columns=["section", "mineral", "area_m2"]),
                     {section: boundary}, {section: pixel_counts})


def read_areas_geojson(path, *, scale_m: float, mineral: str | None = None,
                       section: str | None = None) -> AreaTable:
    """Mineral areas and section boundaries from GeoJSON Polygon / MultiPolygon features.

    Each feature's ``mineral`` property (or ``mineral``) names the mineral its area counts for;
    ``section`` property (or ``section``, or the file stem) the section. The union of a
    section's polygons is its boundary. A feature with no mineral only bounds the section.
    """
    from shapely.geometry import shape
    from shapely.ops import unary_union

    path = Path(path)
    data = json.loads(read_text(path, what="GeoJSON file"))
    rows, polygons, bad = [], {}, []
    for index, feature in enumerate(data.get("features", [])):
        props = feature.get("properties") or {}
        try:
            geom = shape(feature["geometry"])
        except (KeyError, TypeError, ValueError, AttributeError):
            bad.append(index)
            continue
        if geom.geom_type not in ("Polygon", "MultiPolygon") or not geom.is_valid:
            bad.append(index)
            continue
        from shapely import affinity

        geom = affinity.scale(geom, scale_m, scale_m, origin=(0, 0))
        sec = str(props.get("section") or section or path.stem)
        polygons.setdefault(sec, []).append(geom)
        raw = props.get("mineral") or mineral
        if raw is not None:
            name = canonical_mineral(raw)
            if name is None:
                raise ValueError(f"{path.name}: feature {index}: unknown mineral {raw!r}; "
                                 f"expected one of {sorted(minerals.CODES)}")
            rows.append({"section": sec, "mineral": name, "area_m2": geom.area})
    if bad:
        raise ValueError(f"{path.name}: features {bad} are not valid Polygon/MultiPolygon "
                         "geometries")
    boundaries = {sec: unary_union(geoms) for sec, geoms in polygons.items()}
    out = pd.DataFrame(rows, columns=["section", "mineral", "area_m2"])
    out = out.groupby(["section", "mineral"], as_index=False, sort=False)["area_m2"].sum()
    return AreaTable(out, boundaries)
