"""Labelled grain maps (one label per crystal, a mineral per label) in three interchange forms.

1. **Label raster + table**: a PNG or TIFF whose pixel values are crystal labels (8- or 16-bit
   integers, 0 = outside the section), and a CSV with columns ``label`` and ``mineral`` (names
   as in :func:`egbm.minerals.code_of`: quartz/qtz, kfeldspar/ksp, plagioclase/pl, biotite/bt).
   The pixel size comes from the config (``pixel_size_mm``).
2. **GeoJSON polygons**: a FeatureCollection of Polygon/MultiPolygon features, one per
   crystal, with the mineral in a property (``mineral``, ``phase`` or ``name``). Coordinates
   in file units; ``unit_mm`` says how many mm one unit is.
3. **Shapefile polygons** (.shp + .dbf, e.g. polylx): read with
   :func:`egbm.imaging.shapefile.read_polygon_shapefile`, mineral from the same attributes.

Every form becomes a :class:`GrainMap`: a label raster (for the edge rule and the figures), the
section window (pixels inside the section) and per-crystal mineral and area. Polygon maps keep
their exact polygon areas; the raster only decides which crystals the section edge cuts.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from egbm.minerals import NAMES, code_of

MINERAL_FIELDS = ("mineral", "phase", "name")
RASTER_SUFFIXES = (".png", ".tif", ".tiff")
VECTOR_SUFFIXES = (".geojson", ".json", ".shp")


@dataclass
class GrainMap:
    """A labelled thin-section grain map in SI units.

    Attributes
    ----------
    labels : (H, W) int32 ndarray
        Crystal index per pixel, 1..n; 0 outside the section.
    pixel_size_m : float
        Side of a raster pixel [m].
    mineral : (n,) int8 ndarray
        Mineral code of crystal k + 1.
    area_m2 : (n,) float ndarray
        Area of crystal k + 1 [m^2] (pixel count or exact polygon area).
    source : str
        The file it was read from (for messages).
    """

    labels: np.ndarray
    pixel_size_m: float
    mineral: np.ndarray
    area_m2: np.ndarray
    source: str

    @property
    def window(self) -> np.ndarray:
        """Pixels inside the section."""
        return self.labels > 0


def read_grain_map(path, *, pixel_size_mm: float | None = None, minerals_csv=None, unit_mm: float = 1.0,
                   mineral_field: str | None = None, raster_px: int = 2000) -> GrainMap:
    """Read a grain map in any of the documented forms (chosen by the file's suffix).

    Parameters
    ----------
    path : path-like
        .png/.tif/.tiff label raster, .geojson/.json or .shp polygons.
    pixel_size_mm : float
        Raster maps: mm per pixel (required). Polygon maps: pixel size of the edge-rule raster
        in mm (default: the longer side of the map over ``raster_px``).
    minerals_csv : path-like, optional
        Raster maps: the label -> mineral table (default ``<stem>.minerals.csv`` beside it).
    unit_mm : float
        Polygon maps: mm per file unit.
    mineral_field : str, optional
        Polygon maps: the attribute holding the mineral (default the first of mineral, phase, name).
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"grain map {path}: no such file")
    suffix = path.suffix.lower()
    if suffix in RASTER_SUFFIXES:
        if pixel_size_mm is None or not pixel_size_mm > 0:
            raise ValueError(f"grain map {path}: pixel_size_mm {pixel_size_mm!r}; expected a number > 0 (mm)")
        csv = Path(minerals_csv) if minerals_csv else path.with_name(path.stem + ".minerals.csv")
        return read_label_raster(path, csv, pixel_size_m=pixel_size_mm * 1e-3)
    if suffix in VECTOR_SUFFIXES:
        if not unit_mm > 0:
            raise ValueError(f"grain map {path}: unit_mm {unit_mm!r}; expected a number > 0 (mm per file unit)")
        if suffix == ".shp":
            from egbm.imaging.shapefile import read_polygon_shapefile

            polygons, records = read_polygon_shapefile(path)
        else:
            polygons, records = _read_geojson(path)
        return polygons_to_map(polygons, records, unit_m=unit_mm * 1e-3, source=str(path),
                               mineral_field=mineral_field,
                               pixel_size_m=None if pixel_size_mm is None else pixel_size_mm * 1e-3,
                               raster_px=raster_px)
    raise ValueError(f"grain map {path}: suffix {path.suffix!r}; expected one of "
                     f"{', '.join(RASTER_SUFFIXES + VECTOR_SUFFIXES)}")


def read_label_raster(path, minerals_csv, *, pixel_size_m: float) -> GrainMap:
    """A label PNG/TIFF and its label -> mineral CSV."""
    import pandas as pd

    path, minerals_csv = Path(path), Path(minerals_csv)
    if path.suffix.lower() == ".png":
        from PIL import Image

        with Image.open(path) as im:
            raw = np.asarray(im)
    else:
        import tifffile

        raw = tifffile.imread(path)
    if raw.ndim != 2 or not np.issubdtype(raw.dtype, np.integer):
        raise ValueError(f"grain map {path}: pixels of shape {raw.shape[2:] or '()'} and type {raw.dtype}; "
                         "expected one integer label per pixel (8/16-bit grey)")
    if not minerals_csv.is_file():
        raise FileNotFoundError(f"grain map {path}: label table {minerals_csv}: no such file")
    table = pd.read_csv(minerals_csv)
    missing = {"label", "mineral"} - set(table.columns)
    if missing:
        raise ValueError(f"{minerals_csv}: columns {sorted(table.columns)}; expected label and mineral")
    mineral_of = {}
    for row, (lab, name) in enumerate(zip(table["label"], table["mineral"], strict=True), start=2):
        if not float(lab).is_integer() or int(lab) < 1:
            raise ValueError(f"{minerals_csv} line {row}: label {lab!r}; expected an integer >= 1")
        mineral_of[int(lab)] = code_of(name, where=f"{minerals_csv} line {row} field mineral")
    present = np.unique(raw)
    present = present[present > 0]
    unknown = [int(v) for v in present if int(v) not in mineral_of]
    if unknown:
        raise ValueError(f"{minerals_csv}: labels {unknown[:5]} of {path} have no mineral row")
    # renumber to 1..n in label order
    lookup = np.zeros(int(raw.max()) + 1, np.int32)
    lookup[present] = np.arange(1, present.size + 1)
    labels = lookup[raw]
    area = np.bincount(labels.ravel(), minlength=present.size + 1)[1:] * pixel_size_m**2
    mineral = np.array([mineral_of[int(v)] for v in present], np.int8)
    return GrainMap(labels, float(pixel_size_m), mineral, area.astype(float), str(path))


def _read_geojson(path: Path) -> tuple[list, list[dict]]:
    import shapely

    try:
        data = json.loads(path.read_text())
    except json.JSONDecodeError as exc:
        raise ValueError(f"grain map {path}: not JSON ({exc})") from None
    if not isinstance(data, dict) or data.get("type") != "FeatureCollection":
        raise ValueError(f"grain map {path}: expected a GeoJSON FeatureCollection of grain polygons")
    polygons, records = [], []
    for k, feature in enumerate(data.get("features", [])):
        geometry = feature.get("geometry") if isinstance(feature, dict) else None
        if not geometry or geometry.get("type") not in ("Polygon", "MultiPolygon"):
            raise ValueError(f"grain map {path}: feature {k} has geometry "
                             f"{(geometry or {}).get('type')!r}; expected Polygon or MultiPolygon")
        polygons.append(shapely.geometry.shape(geometry))
        records.append(feature.get("properties") or {})
    return polygons, records


def polygons_to_map(polygons: list, records: list[dict], *, unit_m: float, source: str,
                    mineral_field: str | None = None, pixel_size_m: float | None = None,
                    raster_px: int = 2000) -> GrainMap:
    """Crystal polygons and their attributes -> :class:`GrainMap` (exact areas, rasterised labels)."""
    import shapely

    fields = (mineral_field,) if mineral_field else MINERAL_FIELDS
    keep, mineral = [], []
    for k, (poly, rec) in enumerate(zip(polygons, records, strict=True)):
        if poly is None or poly.is_empty:
            continue
        field = next((f for f in fields if f in rec and rec[f] not in (None, "")), None)
        if field is None:
            raise ValueError(f"grain map {source}: feature {k} has none of the fields {list(fields)}; "
                             "expected the crystal's mineral there")
        mineral.append(code_of(rec[field], where=f"grain map {source} feature {k} field {field}"))
        keep.append(poly)
    if not keep:
        raise ValueError(f"grain map {source}: no grain polygons")
    geoms = shapely.transform(np.array(keep, dtype=object), lambda xy: xy * unit_m)
    area = shapely.area(geoms).astype(float)
    x0, y0, x1, y1 = shapely.total_bounds(geoms)
    if pixel_size_m is None:
        pixel_size_m = max(x1 - x0, y1 - y0) / raster_px
    nx, ny = int(math.ceil((x1 - x0) / pixel_size_m)), int(math.ceil((y1 - y0) / pixel_size_m))
    labels = np.zeros((ny, nx), np.int32)  # row 0 at the top (max y), as an image
    for index, geom in enumerate(geoms, start=1):
        gx0, gy0, gx1, gy1 = geom.bounds
        c0, c1 = int((gx0 - x0) / pixel_size_m), int(math.ceil((gx1 - x0) / pixel_size_m))
        r0, r1 = int((y1 - gy1) / pixel_size_m), int(math.ceil((y1 - gy0) / pixel_size_m))
        cols = np.arange(c0, min(c1, nx))
        rows = np.arange(r0, min(r1, ny))
        cx, cy = np.meshgrid(x0 + (cols + 0.5) * pixel_size_m, y1 - (rows + 0.5) * pixel_size_m)
        inside = shapely.intersects_xy(geom, cx, cy)  # centres on a shared edge go to one side, not none
        block = labels[r0:r0 + rows.size, c0:c0 + cols.size]
        block[inside] = index
    return GrainMap(labels, float(pixel_size_m), np.array(mineral, np.int8), area, source)


def write_label_raster(path, labels: np.ndarray, mineral: np.ndarray) -> Path:
    """Write crystal labels as a 16-bit (or 8-bit) PNG and ``<stem>.minerals.csv`` beside it, atomically.

    ``mineral[k]`` is the code of label k + 1. Returns the CSV path.
    """
    import pandas as pd
    from PIL import Image

    from egbm.io import atomic_path, write_csv

    path = Path(path)
    n = int(labels.max())
    if n >= 2**16:
        raise ValueError(f"{path}: {n} crystals; a 16-bit PNG holds at most 65535")
    dtype = np.uint8 if n < 256 else np.uint16
    with atomic_path(path) as tmp:
        Image.fromarray(labels.astype(dtype)).save(tmp, format="PNG")
    csv = path.with_name(path.stem + ".minerals.csv")
    write_csv(csv, pd.DataFrame({"label": np.arange(1, n + 1),
                                 "mineral": [NAMES[int(c)] for c in mineral[:n]]}))
    return csv


def write_geojson(path, polygons, mineral: np.ndarray, *, extra: dict | None = None) -> None:
    """Crystal polygons as a GeoJSON FeatureCollection (properties ``label``, ``mineral``), atomically."""
    import shapely

    from egbm.io import write_text

    features = []
    for k, geom in enumerate(polygons):
        props = {"label": k + 1, "mineral": NAMES[int(mineral[k])]}
        if extra:
            props.update({key: values[k] for key, values in extra.items()})
        features.append({"type": "Feature", "properties": props,
                         "geometry": json.loads(shapely.to_geojson(geom, indent=None))})
    write_text(path, json.dumps({"type": "FeatureCollection", "features": features}) + "\n")
