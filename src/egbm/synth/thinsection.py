"""Stand-in thin sections: mineral maps and traced microcracks, as a user's real data would come.

Two sections share one microscope pixel size, chosen so that their quartz adds up to the paper's
249.11 mm^2 exactly. Microcracks follow Appendix A1: straight segments, each wholly inside one
grain (transgranular cracks count as their intragranular pieces), none on a grain boundary. The
counts by mineral are Table 2's; each mineral's cracks are shared between the sections in
proportion to its area there.

Coordinates of traces are millimetres in each section's own frame: origin at the lower-left
corner of its mineral raster, x to the right (raster columns), y up (raster rows reversed).
Orientations are degrees counterclockwise from +x on [0, 180).
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass
from pathlib import Path

import cv2
import numpy as np
import pandas as pd
from scipy import ndimage

from egbm.io import atomic_path, write_csv, write_json, write_text
from egbm.minerals import CODES, NAMES
from egbm.synth.microstructure import MINERAL_CODES, composition_of, make_microstructure

#: Table 2 of the paper
TABLE2_COUNTS: dict[str, int] = {"quartz": 1050, "kfeldspar": 10, "plagioclase": 8, "biotite": 42}
#: quartz area of both sections together (paper section 3.2), m^2
QUARTZ_TOTAL_AREA_M2 = 249.11e-6


@dataclass(frozen=True)
class TraceDistribution:
    """Length and orientation distribution of one mineral's microcracks.

    Attributes
    ----------
    length_mu_ln_m, length_sigma_ln : float
        Lognormal length: mean and standard deviation of ln(length in metres).
    orientation_mean_deg, orientation_sd_deg : float or None
        Normal orientation (degrees from +x, counterclockwise), wrapped onto [0, 180). A mean of
        None means uniform on [0, 180) when ``along_grain`` is false.
    along_grain : bool
        Orient each crack along its grain's long axis (cleavage cracks) with spread
        ``orientation_sd_deg``, instead of a common mean.
    """

    length_mu_ln_m: float
    length_sigma_ln: float
    orientation_mean_deg: float | None
    orientation_sd_deg: float
    along_grain: bool = False


#: quartz from the paper (section 3.2); the others are this project's choice: feldspar cracks
#: short and of any direction (two cleavages, few cracks), biotite cracks along the cleavage
DEFAULT_TRACE_DISTRIBUTIONS: dict[str, TraceDistribution] = {
    "quartz": TraceDistribution(-8.13, 0.65, 96.37, 41.87),
    "kfeldspar": TraceDistribution(float(np.log(0.30e-3)), 0.50, None, 0.0),
    "plagioclase": TraceDistribution(float(np.log(0.25e-3)), 0.50, None, 0.0),
    "biotite": TraceDistribution(float(np.log(0.35e-3)), 0.45, None, 8.0, along_grain=True),
}

#: compositions of the two sections (area fractions); different, as two sections of one rock are
DEFAULT_SECTION_COMPOSITIONS: dict[str, dict[str, float]] = {
    "ts1": {"quartz": 0.50, "kfeldspar": 0.23, "plagioclase": 0.17, "biotite": 0.10},
    "ts2": {"quartz": 0.47, "kfeldspar": 0.26, "plagioclase": 0.18, "biotite": 0.09},
}
DEFAULT_SECTION_SHAPE_PX = (1000, 1600)


@dataclass
class ThinSection:
    """One section's mineral map: labels (rows, cols) uint8, grains (rows, cols) int32,
    grain_orientation (n + 1,) radians in raster coordinates (y down)."""

    name: str
    labels: np.ndarray
    grains: np.ndarray
    grain_orientation: np.ndarray


@dataclass
class ThinSectionSet:
    """Sections, their shared pixel size (m) and the traces table (mm, see module notes)."""

    sections: list[ThinSection]
    pixel_size_m: float
    traces: pd.DataFrame
    params: dict


def _largest_remainder(total: int, weights: np.ndarray) -> np.ndarray:
    share = total * weights / weights.sum()
    out = np.floor(share).astype(int)
    rest = total - out.sum()
    out[np.argsort(-(share - out), kind="stable")[:rest]] += 1
    return out


def _place_traces(rng, section: ThinSection, pixel_size_m: float, mineral: str, count: int,
                  dist: TraceDistribution, max_rounds: int = 400) -> list[dict]:
    """Place ``count`` straight cracks, each wholly in the interior of one grain of ``mineral``."""
    if count == 0:
        return []
    code = CODES[mineral]
    rows, cols = section.labels.shape
    boundary = np.zeros(section.grains.shape, dtype=bool)
    boundary[:, 1:] |= section.grains[:, 1:] != section.grains[:, :-1]
    boundary[:, :-1] |= section.grains[:, 1:] != section.grains[:, :-1]
    boundary[1:, :] |= section.grains[1:, :] != section.grains[:-1, :]
    boundary[:-1, :] |= section.grains[1:, :] != section.grains[:-1, :]
    # one clear pixel between a crack and any grain boundary or the section edge
    interior = ndimage.binary_erosion(~boundary, iterations=1, border_value=0)
    where = np.flatnonzero((section.labels.ravel() == code) & interior.ravel())
    if where.size == 0:
        raise ValueError(f"section {section.name}: no {mineral} interior to place cracks in")
    # lengths and free orientations are drawn once, up front, so that rejection of positions
    # cannot bias their distributions
    length_px = np.exp(dist.length_mu_ln_m + dist.length_sigma_ln * rng.standard_normal(count))
    length_px /= pixel_size_m
    if dist.along_grain:
        spread = rng.normal(0.0, dist.orientation_sd_deg, count)
    elif dist.orientation_mean_deg is None:
        free_angle = rng.uniform(0.0, 180.0, count)
    else:
        free_angle = np.mod(rng.normal(dist.orientation_mean_deg, dist.orientation_sd_deg,
                                       count), 180.0)
    placed: list[dict] = []
    todo = np.arange(count)
    for _ in range(max_rounds):
        if todo.size == 0:
            break
        pick = where[rng.integers(0, where.size, todo.size)]
        mid_r = pick // cols + rng.random(todo.size)
        mid_c = pick % cols + rng.random(todo.size)
        grain = section.grains[pick // cols, pick % cols]
        if dist.along_grain:
            # raster angle (y down) to the y-up convention of the traces
            angle = np.mod(-np.degrees(section.grain_orientation[grain]) + spread[todo], 180.0)
        else:
            angle = free_angle[todo]
        half = 0.5 * length_px[todo]
        dc = half * np.cos(np.radians(angle))
        dr = -half * np.sin(np.radians(angle))  # y up = rows decreasing
        n_s = int(np.ceil(2 * half.max())) + 2
        t = np.linspace(-1.0, 1.0, n_s)
        rr = np.floor(mid_r[:, None] + t[None, :] * dr[:, None]).astype(int)
        cc = np.floor(mid_c[:, None] + t[None, :] * dc[:, None]).astype(int)
        inside = (rr >= 0) & (rr < rows) & (cc >= 0) & (cc < cols)
        rr_c, cc_c = np.clip(rr, 0, rows - 1), np.clip(cc, 0, cols - 1)
        ok = inside.all(axis=1) & interior[rr_c, cc_c].all(axis=1) & \
            (section.grains[rr_c, cc_c] == grain[:, None]).all(axis=1)
        for k in np.flatnonzero(ok):
            i = todo[k]
            x_mid, y_mid = mid_c[k], rows - mid_r[k]
            placed.append({
                "order": int(i), "grain_id": int(grain[k]),
                "x1": x_mid - dc[k], "y1": y_mid + dr[k], "x2": x_mid + dc[k], "y2": y_mid - dr[k],
                "orientation_deg": float(angle[k]), "length_px": float(length_px[i])})
        todo = todo[~ok]
    if todo.size:
        raise RuntimeError(f"section {section.name}: could not fit {todo.size} {mineral} cracks "
                           f"(longest {length_px[todo].max() * pixel_size_m * 1e3:.2f} mm) inside "
                           "single grains; grains too small for the length distribution")
    placed.sort(key=lambda d: d["order"])
    return placed


def make_thinsections(*, seed: int,
                      counts: dict[str, int] | None = None,
                      distributions: dict[str, TraceDistribution] | None = None,
                      compositions: dict[str, dict[str, float]] | None = None,
                      shape_px: tuple[int, int] = DEFAULT_SECTION_SHAPE_PX,
                      quartz_total_area_m2: float = QUARTZ_TOTAL_AREA_M2) -> ThinSectionSet:
    """Generate the stand-in thin sections and their microcrack traces (nothing is written).

    Parameters
    ----------
    seed : int
    counts : dict, optional
        Cracks per mineral over all sections; default :data:`TABLE2_COUNTS`.
    distributions : dict, optional
        Per-mineral :class:`TraceDistribution`; default :data:`DEFAULT_TRACE_DISTRIBUTIONS`.
    compositions : dict, optional
        Section name -> area fractions by mineral; default :data:`DEFAULT_SECTION_COMPOSITIONS`.
    shape_px : (rows, cols)
        Raster size of every section.
    quartz_total_area_m2 : float
        Quartz area of all sections together; fixes the pixel size.

    Returns
    -------
    ThinSectionSet
    """
    counts = dict(TABLE2_COUNTS if counts is None else counts)
    dists = dict(DEFAULT_TRACE_DISTRIBUTIONS if distributions is None else distributions)
    comps = dict(DEFAULT_SECTION_COMPOSITIONS if compositions is None else compositions)
    for name, n in counts.items():
        CODES.get(name) or _bad_mineral(name)
        if int(n) != n or n < 0:
            raise ValueError(f"counts[{name!r}] must be a non-negative integer, got {n!r}")
        if name not in dists:
            raise ValueError(f"no trace distribution for {name!r}")
    if quartz_total_area_m2 <= 0:
        raise ValueError(f"quartz_total_area_m2 must be positive, got {quartz_total_area_m2}")
    # the grain sizes are physical; start from a nominal pixel, then rescale the pixel so the
    # quartz area is exact (the sections' rasters do not change, only their calibration)
    nominal_px = np.sqrt(quartz_total_area_m2 / (shape_px[0] * shape_px[1] *
                                                  sum(c["quartz"] for c in comps.values())))
    ss = np.random.SeedSequence(int(seed))
    seeds = ss.spawn(len(comps) + 1)
    sections = []
    for (name, comp), s in zip(comps.items(), seeds):
        micro = make_microstructure(shape=shape_px, pixel_size_m=nominal_px, composition=comp,
                                    seed=int(s.generate_state(1)[0]))
        sections.append(ThinSection(name, micro.labels, micro.grains, micro.grain_orientation))
    n_quartz = sum(int(np.count_nonzero(s.labels == CODES["quartz"])) for s in sections)
    pixel_size_m = float(np.sqrt(quartz_total_area_m2 / n_quartz))

    rng = np.random.default_rng(seeds[-1])
    rows_out = []
    for mineral in (NAMES[c] for c in MINERAL_CODES):
        n_total = int(counts.get(mineral, 0))
        areas = np.array([np.count_nonzero(s.labels == CODES[mineral]) for s in sections], float)
        per_section = _largest_remainder(n_total, areas)
        for sec, n in zip(sections, per_section):
            for tr in _place_traces(rng, sec, pixel_size_m, mineral, int(n), dists[mineral]):
                px_mm = pixel_size_m * 1e3
                rows_out.append({"section": sec.name, "mineral": mineral,
                                 "x1": tr["x1"] * px_mm, "y1": tr["y1"] * px_mm,
                                 "x2": tr["x2"] * px_mm, "y2": tr["y2"] * px_mm,
                                 "grain_id": tr["grain_id"],
                                 "length_mm": tr["length_px"] * px_mm,
                                 "orientation_deg": tr["orientation_deg"]})
    traces = pd.DataFrame(rows_out)
    quartz = traces[traces.mineral == "quartz"]
    q_len = float(quartz.length_mm.sum())
    q_dist = dists["quartz"]
    params = {
        "seed": int(seed), "pixel_size_m": pixel_size_m, "shape_px": list(shape_px),
        "counts": counts, "distributions": {k: asdict(v) for k, v in dists.items()},
        "compositions_target": comps,
        "compositions_achieved": {s.name: composition_of(s.labels) for s in sections},
        "quartz_total_area_mm2": n_quartz * (pixel_size_m * 1e3) ** 2,
        "quartz_total_length_mm": q_len,
        "quartz_p21_per_mm": q_len / (n_quartz * (pixel_size_m * 1e3) ** 2),
        "quartz_expected_total_length_mm": counts.get("quartz", 0) * 1e3 *
        float(np.exp(q_dist.length_mu_ln_m + 0.5 * q_dist.length_sigma_ln ** 2)),
        "coordinates": "mm; origin lower-left of each section raster; x right, y up",
        "orientation": "degrees counterclockwise from +x on [0, 180)",
    }
    return ThinSectionSet(sections=sections, pixel_size_m=pixel_size_m, traces=traces,
                          params=params)


def _bad_mineral(name):
    raise ValueError(f"unknown mineral {name!r}; expected one of {sorted(CODES)}")


def thinsection_files(out_dir: str | Path, section_names=tuple(DEFAULT_SECTION_COMPOSITIONS),
                      ) -> dict[str, Path]:
    """Names of everything :func:`write_thinsections` writes under ``out_dir``."""
    d = Path(out_dir)
    files = {"traces_csv": d / "traces.csv", "areas_csv": d / "areas.csv",
             "traces_geojson": d / "traces.geojson", "truth_csv": d / "traces_truth.csv",
             "manifest": d / "thinsections.json"}
    for s in section_names:
        files[f"{s}_labels_png"] = d / "sections" / f"{s}.labels.png"
        files[f"{s}_meta"] = d / "sections" / f"{s}.json"
        files[f"{s}_truth"] = d / "sections" / f"{s}.truth.npz"
        for m in CODES:
            files[f"{s}_{m}_fracpaq"] = d / "fracpaq" / f"{s}_{m}.txt"
    return files


def write_thinsections(data: ThinSectionSet, out_dir: str | Path) -> dict[str, Path]:
    """Write the traces (CSV, FracPaQ, GeoJSON), areas CSV and per-section rasters.

    Everything is encoded in memory first; the manifest ``thinsections.json`` goes last.
    """
    files = thinsection_files(out_dir, [s.name for s in data.sections])
    cols = ["section", "mineral", "x1", "y1", "x2", "y2"]
    traces = data.traces.copy()
    for c in ("x1", "y1", "x2", "y2", "length_mm", "orientation_deg"):
        traces[c] = traces[c].round(6)
    px_mm2 = (data.pixel_size_m * 1e3) ** 2
    areas = pd.DataFrame([{"section": s.name, "mineral": NAMES[c],
                           "area_mm2": round(np.count_nonzero(s.labels == c) * px_mm2, 6)}
                          for s in data.sections for c in MINERAL_CODES])
    features = [{"type": "Feature", "properties": {"section": r.section, "mineral": r.mineral,
                                                   "trace_id": int(i)},
                 "geometry": {"type": "LineString",
                              "coordinates": [[r.x1, r.y1], [r.x2, r.y2]]}}
                for i, r in enumerate(traces.itertuples(index=False))]
    geojson = json.dumps({"type": "FeatureCollection", "name": "microcracks",
                          "units": "mm", "features": features})
    fracpaq = {}
    for s in data.sections:
        for m in CODES:
            sub = traces[(traces.section == s.name) & (traces.mineral == m)]
            fracpaq[f"{s.name}_{m}_fracpaq"] = "".join(
                f"{r.x1:.6f}\t{r.y1:.6f}\t{r.x2:.6f}\t{r.y2:.6f}\n"
                for r in sub.itertuples(index=False))
    pngs = {}
    for s in data.sections:
        ok, buf = cv2.imencode(".png", s.labels)
        if not ok:
            raise RuntimeError(f"PNG encoding failed for section {s.name}")
        pngs[s.name] = buf.tobytes()

    write_csv(files["traces_csv"], traces[cols])
    truth = traces[["section", "mineral", "grain_id", "length_mm", "orientation_deg"]].copy()
    truth.insert(0, "trace_id", np.arange(len(truth)))
    write_csv(files["truth_csv"], truth)
    write_csv(files["areas_csv"], areas)
    write_text(files["traces_geojson"], geojson)
    for key, text in fracpaq.items():
        write_text(files[key], text)
    for s in data.sections:
        with atomic_path(files[f"{s.name}_labels_png"]) as tmp:
            tmp.write_bytes(pngs[s.name])
        write_json(files[f"{s.name}_meta"], {
            "section": s.name, "pixel_size_m": data.pixel_size_m,
            "pixel_size_mm": data.pixel_size_m * 1e3, "shape_px": list(s.labels.shape),
            "codes": {str(c): NAMES[c] for c in MINERAL_CODES},
            "coordinates": data.params["coordinates"]})
        with atomic_path(files[f"{s.name}_truth"]) as tmp:
            with open(tmp, "wb") as fh:
                np.savez_compressed(fh, labels=s.labels, grains=s.grains,
                                    pixel_size_m=np.float64(data.pixel_size_m))
    manifest = dict(data.params)
    manifest["files"] = {k: str(v.relative_to(Path(out_dir))) for k, v in files.items()}
    manifest["fracpaq_convention"] = ("one file per section and mineral, fracpaq/<section>_"
                                      "<mineral>.txt; one trace per line, x1 y1 x2 y2 tab "
                                      "separated, mm; an empty file means no traces")
    write_json(files["manifest"], manifest)
    return files


def generate_thinsections(*, out_dir: str | Path, seed: int,
                          counts: dict[str, int] | None = None,
                          distributions: dict[str, TraceDistribution] | None = None,
                          compositions: dict[str, dict[str, float]] | None = None
                          ) -> dict[str, Path]:
    """Generate and write the stand-in thin sections; returns the written paths."""
    data = make_thinsections(seed=seed, counts=counts, distributions=distributions,
                             compositions=compositions)
    return write_thinsections(data, out_dir)
