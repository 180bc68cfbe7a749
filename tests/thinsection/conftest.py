"""Generated thin sections for the thinsection tests (the synth stage's traces come later)."""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np
import pytest


def _shared_data() -> Path:
    """../shared/data beside the checkout (or its parent), as the project lays it out."""
    here = Path(__file__).resolve()
    for parent in here.parents:
        candidate = parent / "shared" / "data"
        if candidate.is_dir():
            return candidate
    return here.parents[3] / "shared" / "data"


@pytest.fixture(scope="session")
def shared_data() -> Path:
    return _shared_data()


def draw_traces(rng, n, *, mu_ln_m, sigma_ln_m, mean_deg, sd_deg, width_mm, height_mm):
    """n straight traces [mm]: lognormal lengths, normal orientations wrapped to [0, 180),
    midpoints uniform in a rectangle shrunk so that every trace lies inside it."""
    lengths_mm = rng.lognormal(mu_ln_m, sigma_ln_m, n) * 1e3
    angles = np.mod(rng.normal(mean_deg, sd_deg, n), 180.0)
    half = 0.5 * lengths_mm[:, None] * np.c_[np.cos(np.radians(angles)),
                                             np.sin(np.radians(angles))]
    margin = np.abs(half)
    centre = np.c_[rng.uniform(margin[:, 0], width_mm - margin[:, 0]),
                   rng.uniform(margin[:, 1], height_mm - margin[:, 1])]
    return centre - half, centre + half, lengths_mm, angles


def write_traces_csv(path, rows):
    """rows: (section, mineral, x1, y1, x2, y2); floats written with full precision."""
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["section", "mineral", "x1", "y1", "x2", "y2"])
        for r in rows:
            w.writerow([r[0], r[1], *(repr(float(v)) for v in r[2:])])


@pytest.fixture
def trace_tools():
    """The generator helpers above, for tests that build their own sections."""
    from types import SimpleNamespace

    return SimpleNamespace(draw_traces=draw_traces, write_traces_csv=write_traces_csv)


@pytest.fixture
def paper_like_section(tmp_path):
    """Two sections whose quartz traces follow the paper's fits (n = 1050) plus the other
    minerals in Table 2's counts; returns paths and the generating truth."""
    # Seed note: the recovery tolerances (mu +-0.05, sigma +-0.04) are about 2.5 standard
    # errors at n = 1050, so a few per cent of seeds draw a sample outside them whatever the
    # code does (seed 20180615 draws mean ln length -8.072). The recovery test therefore also
    # checks the fit against the sample's own statistics, which holds for every seed.
    rng = np.random.default_rng(1)
    counts = {"quartz": 1050, "kfeldspar": 10, "plagioclase": 8, "biotite": 42}
    areas_mm2 = {"S1": {"quartz": 124.5, "kfeldspar": 60.0, "plagioclase": 40.0, "biotite": 8.0},
                 "S2": {"quartz": 124.61, "kfeldspar": 55.0, "plagioclase": 45.0, "biotite": 9.0}}
    rows, lengths = [], {m: [] for m in counts}
    for mineral, n in counts.items():
        start, end, length_mm, _ = draw_traces(rng, n, mu_ln_m=-8.13, sigma_ln_m=0.65,
                                               mean_deg=96.37, sd_deg=41.87, width_mm=25.0,
                                               height_mm=10.0)
        sections = np.where(np.arange(n) % 2 == 0, "S1", "S2")
        for s, a, b in zip(sections, start, end):
            rows.append((s, mineral, a[0], a[1], b[0], b[1]))
        lengths[mineral] = np.hypot(*(end - start).T)
    order = rng.permutation(len(rows))
    traces = tmp_path / "traces.csv"
    write_traces_csv(traces, [rows[i] for i in order])
    areas = tmp_path / "areas.csv"
    with open(areas, "w") as fh:
        fh.write("section,mineral,area_mm2\n")
        for s, by_mineral in areas_mm2.items():
            for m, a in by_mineral.items():
                fh.write(f"{s},{m},{a!r}\n")
    return {"traces": traces, "areas": areas, "counts": counts, "lengths_mm": lengths,
            "areas_mm2": areas_mm2}
