"""Stand-in thin sections: Table 2 counts, quartz statistics, Appendix A1 tracing, file formats."""

from __future__ import annotations

import json
import time

import cv2
import numpy as np
import pandas as pd
import pytest

from egbm.minerals import CODES
from egbm.synth.thinsection import (
    QUARTZ_TOTAL_AREA_M2,
    TABLE2_COUNTS,
    generate_thinsections,
    make_thinsections,
    thinsection_files,
)


@pytest.fixture(scope="module")
def written(tmp_path_factory):
    out = tmp_path_factory.mktemp("ts")
    t0 = time.perf_counter()
    files = generate_thinsections(out_dir=out, seed=11)
    print(f"\nthin sections generated and written in {time.perf_counter() - t0:.1f} s")
    return out, files


@pytest.fixture(scope="module")
def traces(written):
    return pd.read_csv(written[0] / "traces.csv")


def test_counts_are_table2_exactly(traces):
    assert list(traces.columns) == ["section", "mineral", "x1", "y1", "x2", "y2"]
    assert len(traces) == 1110
    assert traces.mineral.value_counts().to_dict() == TABLE2_COUNTS
    assert set(traces.section) == {"ts1", "ts2"}


def test_quartz_area_is_the_papers(written):
    areas = pd.read_csv(written[0] / "areas.csv")
    assert list(areas.columns) == ["section", "mineral", "area_mm2"]
    quartz = areas[areas.mineral == "quartz"].area_mm2.sum()
    assert quartz == pytest.approx(QUARTZ_TOTAL_AREA_M2 * 1e6, abs=1e-4)
    # the areas CSV agrees with the rasters and their pixel size (equation 1)
    for section in ("ts1", "ts2"):
        meta = json.loads((written[0] / "sections" / f"{section}.json").read_text())
        labels = cv2.imread(str(written[0] / "sections" / f"{section}.labels.png"),
                            cv2.IMREAD_UNCHANGED)
        for mineral, code in CODES.items():
            px = np.count_nonzero(labels == code) * meta["pixel_size_mm"] ** 2
            row = areas[(areas.section == section) & (areas.mineral == mineral)]
            assert row.area_mm2.item() == pytest.approx(px, abs=1e-5)


def test_quartz_fits_recover_the_generating_parameters(traces, written):
    q = traces[traces.mineral == "quartz"]
    n = len(q)
    length_m = np.hypot(q.x2 - q.x1, q.y2 - q.y1).to_numpy() * 1e-3
    ln = np.log(length_m)
    mu, sigma = ln.mean(), ln.std(ddof=0)
    # three standard errors of the MLEs for n = 1050
    assert abs(mu - (-8.13)) <= 3 * 0.65 / np.sqrt(n)
    assert abs(sigma - 0.65) <= 3 * 0.65 / np.sqrt(2 * n)
    angle = np.degrees(np.arctan2(q.y2 - q.y1, q.x2 - q.x1).to_numpy()) % 180.0
    doubled = np.radians(2 * angle)
    c, s = np.cos(doubled).mean(), np.sin(doubled).mean()
    mean_deg = (np.degrees(np.arctan2(s, c)) % 360.0) / 2
    spread_deg = np.degrees(np.sqrt(-2 * np.log(np.hypot(c, s)))) / 2
    print(f"\nquartz: mu {mu:.4f}, sigma {sigma:.4f}, orientation {mean_deg:.2f} deg "
          f"sd {spread_deg:.2f} deg, total length {length_m.sum() * 1e3:.2f} mm")
    assert abs(mean_deg - 96.37) <= 5.5  # 3 standard errors of the axial mean
    assert abs(spread_deg - 41.87) <= 3.5
    # total length and P21 within three standard deviations of their expectations
    manifest = json.loads((written[0] / "thinsections.json").read_text())
    expected = n * np.exp(-8.13 + 0.65**2 / 2) * 1e3
    sd = np.sqrt(n) * np.exp(-8.13 + 0.65**2 / 2) * np.sqrt(np.exp(0.65**2) - 1) * 1e3
    assert abs(length_m.sum() * 1e3 - expected) <= 3 * sd
    assert manifest["quartz_p21_per_mm"] == pytest.approx(length_m.sum() * 1e3 / 249.11,
                                                          rel=1e-4)


def test_every_trace_lies_inside_one_grain_of_its_mineral(traces, written):
    out = written[0]
    for section in ("ts1", "ts2"):
        meta = json.loads((out / "sections" / f"{section}.json").read_text())
        with np.load(out / "sections" / f"{section}.truth.npz") as z:
            grains, labels = z["grains"], z["labels"]
        rows, cols = grains.shape
        px = meta["pixel_size_mm"]
        sub = traces[traces.section == section]
        t = np.linspace(0, 1, 400)
        for r in sub.itertuples(index=False):
            x = (r.x1 + t * (r.x2 - r.x1)) / px
            y = (r.y1 + t * (r.y2 - r.y1)) / px
            col = np.floor(x).astype(int)
            row = np.floor(rows - y).astype(int)
            assert (col >= 0).all() and (col < cols).all() and (row >= 0).all() and \
                (row < rows).all()
            ids = grains[row, col]
            assert np.all(ids == ids[0]), "trace crosses a grain boundary"
            assert np.all(labels[row, col] == CODES[r.mineral])
            # not on a grain boundary: all 4-neighbours of the traversed pixels are the grain too
            for dr, dc in ((0, 1), (0, -1), (1, 0), (-1, 0)):
                assert np.all(grains[np.clip(row + dr, 0, rows - 1),
                                     np.clip(col + dc, 0, cols - 1)] == ids[0])


def test_fracpaq_and_geojson_carry_the_same_traces(traces, written):
    out = written[0]
    gj = json.loads((out / "traces.geojson").read_text())
    assert gj["type"] == "FeatureCollection" and len(gj["features"]) == len(traces)
    coords = np.array([f["geometry"]["coordinates"] for f in gj["features"]]).reshape(-1, 4)
    np.testing.assert_allclose(coords, traces[["x1", "y1", "x2", "y2"]].to_numpy(), atol=1e-6)
    assert [f["properties"]["mineral"] for f in gj["features"]] == traces.mineral.tolist()
    assert all(f["geometry"]["type"] == "LineString" for f in gj["features"])
    n_lines = 0
    for section in ("ts1", "ts2"):
        for mineral in CODES:
            text = (out / "fracpaq" / f"{section}_{mineral}.txt").read_text()
            rows = [line.split("\t") for line in text.splitlines()]
            n_lines += len(rows)
            sub = traces[(traces.section == section) & (traces.mineral == mineral)]
            assert len(rows) == len(sub)
            if rows:
                np.testing.assert_allclose(np.array(rows, float),
                                           sub[["x1", "y1", "x2", "y2"]].to_numpy(), atol=1e-6)
    assert n_lines == 1110


def test_same_seed_same_bytes(tmp_path):
    kw = {"counts": {"quartz": 60, "kfeldspar": 2, "plagioclase": 2, "biotite": 4}}
    for d in ("a", "b"):
        generate_thinsections(out_dir=tmp_path / d, seed=4, **kw)
    files = sorted(p.relative_to(tmp_path / "a") for p in (tmp_path / "a").rglob("*")
                   if p.is_file())
    assert set(files) == {p.relative_to(tmp_path / "a")
                          for p in thinsection_files(tmp_path / "a").values()}
    for rel in files:
        assert (tmp_path / "a" / rel).read_bytes() == (tmp_path / "b" / rel).read_bytes(), rel


def test_bad_counts_are_refused():
    with pytest.raises(ValueError, match="unknown mineral"):
        make_thinsections(seed=0, counts={"granite": 3})
    with pytest.raises(ValueError, match="non-negative integer"):
        make_thinsections(seed=0, counts={"quartz": -1})
