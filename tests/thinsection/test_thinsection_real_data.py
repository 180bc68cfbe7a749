"""The published numbers of the real data sets in ../shared/data (see each SOURCE.md)."""

import json
import re

import numpy as np
import pandas as pd
import pytest

from egbm.thinsection import (
    TraceInputError,
    check_traces,
    ecd_statistics,
    fit_power_law,
    read_areas_geojson,
    read_traces,
)
from egbm.thinsection.cli import main
from egbm.thinsection.stats import microcrack_statistics
from egbm.thinsection.traces import raise_or_skip


def _data(shared_data, name):
    path = shared_data / name
    if not path.exists():
        pytest.skip(f"data set missing: {path}")
    return path


@pytest.fixture(scope="module")
def kb11_clipped(shared_data):
    KB11 = _data(shared_data, "fractopo-kb11")
    traces = read_traces(KB11 / "KB11_traces.geojson", scale_m=1.0, mineral="quartz",
                         section="KB11")
    areas = read_areas_geojson(KB11 / "KB11_area.geojson", scale_m=1.0, mineral="quartz",
                               section="KB11")
    return check_traces(traces, boundaries=areas.boundaries), areas


def test_kb11_p21_and_mean_length_after_clipping(kb11_clipped):
    clipped, areas = kb11_clipped
    lengths = clipped.frame["length_m"].to_numpy()
    assert areas.area_of("quartz") == pytest.approx(1237.9, abs=0.05)
    assert len(lengths) == 709  # fractopo's "Number of Traces (Real)"
    assert round(lengths.sum() / areas.area_of("quartz"), 2) == 1.26
    assert round(lengths.mean(), 2) == 2.21
    assert round(lengths.max(), 2) == 33.11


def test_kb11_power_law_matches_fractopo_with_its_ks_convention(kb11_clipped):
    lengths = kb11_clipped[0].frame["length_m"].to_numpy()
    pl = fit_power_law(lengths, ks_convention="powerlaw_package")
    assert round(pl["xmin_m"], 2) == 4.82
    assert round(pl["alpha"], 2) == 3.32
    assert round(1 - pl["tail_fraction"], 2) == 0.88  # "trace lengths cut off proportion"


def test_kb11_through_the_command_line(tmp_path, shared_data):
    KB11 = _data(shared_data, "fractopo-kb11")
    rc = main(["stats", "--traces", str(KB11 / "KB11_traces.geojson"), "--unit", "m",
               "--areas", str(KB11 / "KB11_area.geojson"), "--mineral", "quartz",
               "--bootstrap", "5", "--no-figures", "--out", str(tmp_path)])
    assert rc == 0
    doc = json.loads((tmp_path / "stats.json").read_text())
    q = doc["minerals"]["quartz"]
    assert q["p21_per_mm"] * 1e3 == pytest.approx(1.2631, abs=1e-4)
    assert q["mean_length_mm"] / 1e3 == pytest.approx(2.2053, abs=1e-4)
    assert doc["input"]["clipped_to_boundary"] > 0


def test_grainsizetools_ecd_statistics(shared_data):
    path = _data(shared_data, "grainsizetools-example/data_set.txt")
    areas_um2 = pd.read_csv(path, sep="\t")["Area"].to_numpy()
    s = ecd_statistics(areas_um2 * 1e-12)
    assert s["n"] == 2661
    assert round(s["mean_m"] * 1e6, 2) == 34.79
    assert round(s["geometric_mean_m"] * 1e6, 2) == 30.10
    assert round(s["median_m"] * 1e6, 2) == 31.53
    assert round(s["sd_m"] * 1e6, 2) == 18.32
    assert round(s["lognormal"]["mu_ln_um"], 3) == 3.405
    assert round(s["lognormal"]["mu"] + np.log(1e6), 3) == 3.405
    assert round(s["lognormal"]["sigma"], 3) == 0.561


def _fracpaq_bad_lines(path):
    """Independent rule: a line is bad unless it is an even count >= 4 of numbers."""
    bad = []
    for i, line in enumerate(path.read_text().splitlines(), start=1):
        items = [t for t in re.split(r"[,\s]+", line.strip()) if t]
        if not all(re.fullmatch(r"-?[0-9.]+(e-?[0-9]+)?", t) for t in items) \
                or len(items) < 4 or len(items) % 2:
            bad.append(i)
    return bad


def test_fracpaq_corrupt_lines_are_listed(shared_data):
    path = _data(shared_data, "fracpaq-examples/ThinSection_H12Z.txt")
    expected = _fracpaq_bad_lines(path)
    assert len(expected) == 30
    checked = check_traces(read_traces(path, scale_m=1e-3, mineral="quartz"))
    with pytest.raises(TraceInputError) as info:
        raise_or_skip(checked.problems, skip=False)
    message = str(info.value)
    assert "ThinSection_H12Z.txt: 30 lines" in message
    listed = [int(n) for n in re.search(r"lines ([0-9, ]+)\n", message).group(1).split(",")]
    assert listed == expected
    assert sorted(p.record for p in info.value.problems) == expected


def test_fracpaq_cli_stops_then_skips_with_a_count(tmp_path, capsys, shared_data):
    path = _data(shared_data, "fracpaq-examples/ThinSection_H12Z.txt")
    areas = tmp_path / "areas.csv"
    areas.write_text("section,mineral,area_mm2\nThinSection_H12Z,quartz,4.0e7\n")
    args = ["stats", "--traces", str(path), "--format", "fracpaq", "--unit", "mm", "--areas",
            str(areas), "--mineral", "quartz", "--bootstrap", "0", "--no-figures", "--out",
            str(tmp_path / "out")]
    assert main(args) == 2
    err = capsys.readouterr().err
    assert "30 lines with parse" in err and "1215, 1216, 1218" in err and "--skip-bad-lines" in err
    assert not (tmp_path / "out" / "stats.json").exists()
    assert main(args + ["--skip-bad-lines"]) == 0
    assert "skipped 30 bad records (parse 30)" in capsys.readouterr().out
    doc = json.loads((tmp_path / "out" / "stats.json").read_text())
    assert doc["input"]["skipped"] == {"total": 30, "parse": 30}
    q = doc["minerals"]["quartz"]
    assert q["count"] == 1657
    assert q["total_length_mm"] == pytest.approx(231805.0, abs=0.5)  # SOURCE.md: 231805 px
    assert q["mean_length_mm"] == pytest.approx(139.9, abs=0.05)


def test_fracpaq_tab_file_and_segment_splitting(shared_data):
    FRACPAQ = _data(shared_data, "fracpaq-examples")
    tab = read_traces(FRACPAQ / "Fractures_H12Z.txt", scale_m=1.0, mineral="quartz")
    assert not tab.problems and len(tab.frame) == 2161
    assert tab.frame["length_m"].sum() == pytest.approx(63861.5, abs=0.1)
    segments = read_traces(FRACPAQ / "Fractures_H12Z.txt", scale_m=1.0, mineral="quartz",
                           polyline="segments")
    assert len(segments.frame) == 6255
    assert segments.frame["length_m"].sum() == pytest.approx(63861.5, abs=0.1)
    iyx = read_traces(FRACPAQ / "IYXtest1_converted.txt", scale_m=1.0, polyline="segments")
    assert len(iyx.frame) == 14 and not iyx.problems


def test_polylx_shapefile_reads_and_reports_unmapped_labels(tmp_path, shared_data):
    path = _data(shared_data, "polylx-fracs-microcracks/fracs.shp")
    table = read_traces(path, scale_m=1e-3)
    assert len(table.frame) == 889
    assert table.frame["length_m"].sum() * 1e3 == pytest.approx(529.906, abs=1e-3)
    by_class = table.frame.groupby("mineral")["length_m"].sum() * 1e3
    assert by_class["intra-q"] == pytest.approx(60.13, abs=0.01)
    areas = tmp_path / "areas.csv"
    areas.write_text("section,mineral,area_mm2\nfracs,quartz,50\nfracs,plagioclase,80\n")
    doc = microcrack_statistics(traces_path=path, areas_path=areas, out_dir=tmp_path / "o",
                                unit="mm", skip_bad_records=True, n_bootstrap=0, figures=False,
                                mineral_map={"intra-q": "quartz", "intra-p": "plagioclase"})
    assert doc["minerals"]["quartz"]["count"] == 104
    assert doc["minerals"]["plagioclase"]["count"] == 547
    assert doc["input"]["skipped"] == {"total": 138 + 85 + 15, "unknown_mineral": 238}
