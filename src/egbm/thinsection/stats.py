"""Microcrack statistics of thin sections (paper section 3.2): the ``egbm stats`` step.

:func:`compute_statistics` turns checked traces and mineral areas into the ``stats.json``
document (counts and percentages of Table 2, P21 of equation 1, length fits of equation 2,
orientation fits of equation 3). :func:`microcrack_statistics` is the stage function: it reads,
checks, computes, draws, and only then writes every output.
"""

from __future__ import annotations

import logging
import math
from pathlib import Path

import numpy as np
import pandas as pd

from egbm import io, minerals
from egbm.diagnostics import check_pixel_size_plausible, warn
from egbm.settings import ThinsectionSettings
from egbm.thinsection.areas import AreaTable, areas_from_raster, read_areas_csv, read_areas_geojson
from egbm.thinsection.fits import fit_lengths
from egbm.thinsection.orientation import orientation_statistics
from egbm.thinsection.traces import (
    TraceTable,
    check_traces,
    raise_or_skip,
    read_traces,
    unit_scale,
)

logger = logging.getLogger(__name__)

STATS_FORMAT = "egbm.thinsection.stats"
STATS_VERSION = 1
#: minerals with fewer traces get counts and P21 but no distribution fits
MIN_FIT_COUNT = ThinsectionSettings.min_fit_count


def _density_block(count: int, length_m: float, area_m2: float) -> dict:
    p21 = length_m / area_m2 if area_m2 > 0 else None
    return {"count": int(count), "total_length_mm": length_m * 1e3, "total_length_m": length_m,
            "area_mm2": area_m2 * 1e6, "area_m2": area_m2,
            "p21_per_mm": None if p21 is None else p21 * 1e-3, "p21_per_m": p21}


def compute_statistics(traces: TraceTable, areas: AreaTable, *, n_bootstrap: int = 200,
                       seed: int = 0, min_fit_count: int = MIN_FIT_COUNT) -> dict:
    """Per-mineral counts, P21 and distribution fits of checked traces.

    Parameters
    ----------
    traces : TraceTable
        Output of :func:`egbm.thinsection.traces.check_traces` (usable traces only).
    areas : AreaTable
        Mineral areas [m^2] per section.
    n_bootstrap : int
        Bootstrap resamples of each length fit.
    seed : int
        Bootstrap seed; each mineral uses ``seed + mineral code``.
    min_fit_count : int
        Minerals with fewer traces get ``length``/``orientation`` = null.

    Returns
    -------
    dict
        The ``minerals``, ``total`` and ``sections`` blocks of ``stats.json``
        (docs/stats-format.md).

    Raises
    ------
    ValueError
        If a section or mineral holding traces has no area.
    """
    frame = traces.frame
    area_frame = areas.frame
    area_sections = set(area_frame["section"])
    errors = []
    for (section, mineral), group in frame.groupby(["section", "mineral"]):
        if section not in area_sections:
            errors.append(f"{len(group)} traces in section {section!r}, which the areas input "
                          f"lacks (sections there: {sorted(area_sections)})")
        else:
            have = area_frame[(area_frame["section"] == section)
                              & (area_frame["mineral"] == mineral)]["area_m2"].sum()
            if not have > 0:
                errors.append(f"{len(group)} traces in {mineral} of section {section!r}, but "
                              f"the areas input gives it no {mineral} area")
    if errors:
        raise ValueError("areas do not cover the traces:\n" + "\n".join(errors))

    total_count = len(frame)
    out_minerals = {}
    for code, name in minerals.NAMES.items():
        sub = frame[frame["mineral"] == name]
        lengths = sub["length_m"].to_numpy(dtype=float)
        block = _density_block(len(sub), float(lengths.sum()), areas.area_of(name))
        block["percent"] = 100.0 * len(sub) / total_count if total_count else 0.0
        block["mean_length_mm"] = float(lengths.mean() * 1e3) if len(sub) else None
        if len(sub) >= min_fit_count:
            block["length"] = fit_lengths(lengths, n_bootstrap=n_bootstrap, seed=seed + code)
            block["orientation"] = orientation_statistics(sub["orientation_deg"].to_numpy())
        else:
            block["length"] = None
            block["orientation"] = None
            block["fit_skipped"] = f"{len(sub)} traces, fits need at least {min_fit_count}"
        out_minerals[name] = block

    total = _density_block(total_count, float(frame["length_m"].sum()),
                           float(area_frame["area_m2"].sum()))
    total["mean_length_mm"] = float(frame["length_m"].mean() * 1e3) if total_count else None
    sections = {}
    for section in sorted(area_sections | set(frame["section"])):
        sections[section] = {}
        for name in minerals.NAMES.values():
            sel = frame[(frame["section"] == section) & (frame["mineral"] == name)]
            area = float(area_frame[(area_frame["section"] == section)
                                    & (area_frame["mineral"] == name)]["area_m2"].sum())
            sections[section][name] = _density_block(len(sel), float(sel["length_m"].sum()), area)
    return {"minerals": out_minerals, "total": total, "sections": sections}


def table2(stats: dict) -> pd.DataFrame:
    """Paper Table 2 (counts and percentages per mineral) with length, area and P21 columns."""
    rows = []
    for name, block in stats["minerals"].items():
        rows.append({"mineral": name, "label": minerals.LABELS[name], "count": block["count"],
                     "percent": round(block["percent"], 2),
                     "total_length_mm": block["total_length_mm"], "area_mm2": block["area_mm2"],
                     "p21_per_mm": block["p21_per_mm"]})
    t = stats["total"]
    rows.append({"mineral": "total", "label": "Total", "count": t["count"], "percent": 100.0
                 if t["count"] else 0.0, "total_length_mm": t["total_length_mm"],
                 "area_mm2": t["area_mm2"], "p21_per_mm": t["p21_per_mm"]})
    return pd.DataFrame(rows)


def trace_table(traces: TraceTable) -> pd.DataFrame:
    """The traces used, one row each, in mm (for the DFN stage and for checking)."""
    f = traces.frame
    start = np.array([c[0] for c in f["coords_m"]]).reshape(-1, 2) * 1e3
    end = np.array([c[-1] for c in f["coords_m"]]).reshape(-1, 2) * 1e3
    return pd.DataFrame({"source": f["source"], "record": f["record"], "section": f["section"],
                         "mineral": f["mineral"], "length_mm": f["length_m"] * 1e3,
                         "orientation_deg": f["orientation_deg"], "x_start_mm": start[:, 0],
                         "y_start_mm": start[:, 1], "x_end_mm": end[:, 0],
                         "y_end_mm": end[:, 1]})


#: P21 [1/mm] of thin-section microcracks outside which a unit is probably wrong (the paper's
#: quartz: 1.52 /mm; a traces unit off by 1000 moves P21 by 1000)
PLAUSIBLE_P21_PER_MM = (0.01, 100.0)
#: the traces of a section may spread over at most this many diagonals of its area's square
MAX_EXTENT_DIAGONALS = 10.0


def plausibility_warnings(traces: TraceTable, areas: AreaTable, stats: dict, *, unit: str,
                          collected: list[str], where: str) -> None:
    """Warn (stderr and ``collected``) when traces and areas do not fit each other.

    Per section with an area A but no boundary (a boundary clips the traces already): a trace
    longer than the diagonal sqrt(2 A) of a square of that area, or traces spread over more
    than :data:`MAX_EXTENT_DIAGONALS` such diagonals. Per mineral: P21 outside
    :data:`PLAUSIBLE_P21_PER_MM`. Both point at a traces or areas unit that is off.
    """
    frame = traces.frame
    section_area = areas.frame.groupby("section")["area_m2"].sum()
    hint = f"check --unit (traces read in {unit}) and the areas' unit"
    for section, group in frame.groupby("section"):
        area = float(section_area.get(section, 0.0))
        if not area > 0 or section in areas.boundaries:
            continue
        diagonal = math.sqrt(2.0 * area)
        longest = float(group["length_m"].max())
        nodes = np.concatenate(list(group["coords_m"]))
        extent = float(np.hypot(*(nodes.max(axis=0) - nodes.min(axis=0))))
        if longest > diagonal:
            warn(f"{where}: section {section!r}: a trace of {longest * 1e3:.4g} mm is longer "
                 f"than the diagonal of its area ({area * 1e6:.4g} mm2, {diagonal * 1e3:.4g} mm); "
                 f"{hint}", collected)
        elif extent > MAX_EXTENT_DIAGONALS * diagonal:
            warn(f"{where}: section {section!r}: traces spread over {extent * 1e3:.4g} mm, more "
                 f"than {MAX_EXTENT_DIAGONALS:g} diagonals of its area ({area * 1e6:.4g} mm2); "
                 f"{hint}", collected)
    low, high = PLAUSIBLE_P21_PER_MM
    for name, block in stats["minerals"].items():
        p21 = block["p21_per_mm"]
        if block["count"] and p21 is not None and not low <= p21 <= high:
            warn(f"{where}: {name} P21 = {p21:.4g} /mm is outside what thin sections show "
                 f"({low:g} to {high:g} /mm); {hint}", collected)


def read_areas(*, areas_path=None, areas_raster_path=None, pixel_size: float | None = None,
               unit: str = "mm", mineral: str | None = None,
               section: str | None = None) -> AreaTable:
    """Read areas from a CSV, a GeoJSON of polygons or a label raster (exactly one)."""
    if (areas_path is None) == (areas_raster_path is None):
        raise ValueError("give exactly one of --areas FILE (CSV or GeoJSON) or --areas-raster PNG")
    if areas_raster_path is not None:
        return areas_from_raster(areas_raster_path, pixel_size_m=pixel_size, section=section)
    path = Path(areas_path)
    if path.suffix.lower() in (".geojson", ".json"):
        if not path.exists():
            raise FileNotFoundError(f"areas file not found: {path}")
        return read_areas_geojson(path, scale_m=unit_scale(unit, pixel_size), mineral=mineral,
                                  section=section)
    return read_areas_csv(path, unit=unit if unit in ("m", "mm", "um") else "mm")


def microcrack_statistics(*, traces_path, out_dir, areas_path=None, areas_raster_path=None,
                          pixel_size: float | None = None, trace_format: str | None = None,
                          unit: str = ThinsectionSettings.traces_unit,
                          mineral: str | None = None, section: str | None = None,
                          skip_bad_records: bool = False, polyline: str = "trace",
                          n_bootstrap: int = ThinsectionSettings.bootstrap_samples, seed: int = 0,
                          min_fit_count: int = MIN_FIT_COUNT, figures: bool = True,
                          mineral_map: dict[str, str] | None = None) -> dict:
    """Thin-section microcrack statistics: read, check, fit, draw, then write everything.

    Parameters
    ----------
    traces_path : path-like
        Traces (CSV, FracPaQ node file, GeoJSON or polyline shapefile).
    out_dir : path-like
        Receives ``stats.json``, ``table2.csv``, ``traces.csv``, ``figure7_<mineral>.png``,
        ``rose_<mineral>.png`` and ``provenance.json``.
    areas_path, areas_raster_path : path-like
        Exactly one: an areas CSV / GeoJSON of polygons, or a mineral-code label raster.
    pixel_size : float, optional
        Pixel side [m] of the raster, and of the traces when ``unit == "px"``.
    trace_format : {"csv", "fracpaq", "geojson", "shapefile"}, optional
        Guessed from the suffix when None.
    unit : {"m", "mm", "um", "px"}
        Unit of trace coordinates (and of polygon coordinates / a plain ``area`` column).
    mineral, section : str, optional
        Assigned where the input has no mineral / section of its own.
    skip_bad_records : bool
        Skip unusable lines/features (counted in ``stats.json`` ``input.skipped``) instead of
        raising an error that lists them.
    polyline : {"trace", "segments"}
        A polyline is one trace with its polyline length, or one trace per segment.
    n_bootstrap, seed : int
        Bootstrap resamples and their seed.
    min_fit_count : int
        Minimum traces for a mineral's distribution fits.
    figures : bool
        Draw Figure 7 and the rose diagram for each fitted mineral.
    mineral_map : dict of str -> str, optional
        Renames trace labels to minerals before checking (e.g. ``{"intra-q": "quartz"}``);
        unmapped labels that are not mineral names are reported as unknown minerals.

    Returns
    -------
    dict
        The ``stats.json`` document.
    """
    out_dir = Path(out_dir)
    scale_m = unit_scale(unit, pixel_size)
    areas = read_areas(areas_path=areas_path, areas_raster_path=areas_raster_path,
                       pixel_size=pixel_size, unit=unit, mineral=mineral, section=section)
    raw = read_traces(traces_path, format=trace_format, scale_m=scale_m, mineral=mineral,
                      section=section, polyline=polyline)
    if mineral_map:
        raw.frame["mineral"] = [mineral_map.get(m, m) for m in raw.frame["mineral"]]
    n_read = len(raw.frame) + len({(p.record, p.file) for p in raw.problems})
    pairing = None
    trace_sections = set(raw.frame["section"])
    area_sections = set(areas.frame["section"]) | set(areas.boundaries)
    if len(trace_sections) == 1 and len(area_sections) == 1 and trace_sections != area_sections:
        # one traced section and one areas section under different names (e.g. two file stems)
        pairing = {next(iter(trace_sections)): next(iter(area_sections))}
        raw.frame["section"] = next(iter(area_sections))
        logger.info("pairing trace section %s with areas section %s", *next(iter(pairing.items())))
    checked = check_traces(raw, boundaries=areas.boundaries or None)
    skipped = raise_or_skip(checked.problems, skip=skip_bad_records)
    if skipped["total"]:
        logger.warning("skipped %d unusable trace records: %s", skipped["total"],
                       {k: v for k, v in skipped.items() if k != "total"})
    if checked.frame.empty:
        raise ValueError(f"{traces_path}: no usable traces left")

    result = compute_statistics(checked, areas, n_bootstrap=n_bootstrap, seed=seed,
                                min_fit_count=min_fit_count)
    warnings: list[str] = []
    if pixel_size is not None:
        check_pixel_size_plausible(pixel_size, what=str(areas_raster_path or traces_path),
                                   collected=warnings)
    plausibility_warnings(checked, areas, result, unit=unit, collected=warnings,
                          where=Path(traces_path).name)
    stats_doc = {
        "format": STATS_FORMAT,
        "version": STATS_VERSION,
        "conventions": {
            "length_lognormal": "mu, sigma of ln(length / 1 m) (paper equation 2)",
            "orientation": "degrees counter-clockwise from +x, axial on [0, 180)",
            "p21": "total trace length / mineral area (equation 1)",
        },
        "input": {"traces": str(traces_path), "format": trace_format, "unit": unit,
                  "areas": str(areas_path or areas_raster_path), "polyline": polyline,
                  "records_read": int(n_read), "traces_used": int(len(checked.frame)),
                  "clipped_to_boundary": int(checked.clipped), "skipped": skipped,
                  "section_pairing": pairing,
                  "pixel_counts": areas.pixel_counts or None,
                  "pixel_size_m": pixel_size},
        **result,
        "warnings": warnings,
    }
    drawn = {}
    if figures:
        from egbm.thinsection import figures as figs

        frame = checked.frame
        for name, block in result["minerals"].items():
            if block["length"] is None:
                continue
            sub = frame[frame["mineral"] == name]
            drawn[f"figure7_{name}.png"] = figs.figure7(
                sub["length_m"].to_numpy(), sub["orientation_deg"].to_numpy(), block, name)
            drawn[f"rose_{name}.png"] = figs.rose_diagram(
                sub["orientation_deg"].to_numpy(), sub["length_m"].to_numpy(), block, name)

    out_dir.mkdir(parents=True, exist_ok=True)
    # everything is computed; a rerun over a finished folder drops the old completion marker
    # before the first write, so that a job killed among the writes leaves no stats.json
    # beside a mix of old and new files
    (out_dir / "stats.json").unlink(missing_ok=True)
    io.write_csv(out_dir / "table2.csv", table2(result))
    io.write_csv(out_dir / "traces.csv", trace_table(checked))
    for file_name, fig in drawn.items():
        io.save_figure(out_dir / file_name, fig)
    io.write_provenance(out_dir, {k: (str(v) if isinstance(v, Path) else v) for k, v in dict(
        traces_path=traces_path, areas_path=areas_path, areas_raster_path=areas_raster_path,
        pixel_size=pixel_size, trace_format=trace_format, unit=unit, mineral=mineral,
        section=section, skip_bad_records=skip_bad_records, polyline=polyline,
        n_bootstrap=n_bootstrap, min_fit_count=min_fit_count,
        mineral_map=mineral_map).items()}, seed=seed)
    io.write_json(out_dir / "stats.json", _finite(stats_doc))  # last: its presence means done
    return stats_doc


def _finite(obj):
    """Replace NaN/inf by None so stats.json is strict JSON."""
    if isinstance(obj, dict):
        return {k: _finite(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_finite(v) for v in obj]
    if isinstance(obj, (float, np.floating)) and not math.isfinite(obj):
        return None
    return obj
