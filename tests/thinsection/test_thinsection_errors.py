"""Bad input is reported with file, line/feature numbers and what was expected; nothing is
written until everything succeeded."""

import json

import cv2
import numpy as np
import pytest

from egbm.thinsection import TraceInputError, microcrack_statistics
from egbm.thinsection.cli import main


def _csv(tmp_path, body):
    path = tmp_path / "traces.csv"
    path.write_text("section,mineral,x1,y1,x2,y2\n" + body)
    return path


def _areas(tmp_path, body="S,quartz,10\nS,biotite,5\n"):
    path = tmp_path / "areas.csv"
    path.write_text("section,mineral,area_mm2\n" + body)
    return path


def _run(tmp_path, traces, areas, **kw):
    kw.setdefault("n_bootstrap", 0)
    kw.setdefault("figures", False)
    return microcrack_statistics(traces_path=traces, areas_path=areas,
                                 out_dir=tmp_path / "out", **kw)


def test_zero_length_and_unknown_mineral_are_listed(tmp_path):
    traces = _csv(tmp_path, "S,quartz,0,0,1,1\n"       # line 2: fine
                            "S,quartz,2,2,2,2\n"       # line 3: zero length
                            "S,garnet,0,0,1,0\n"       # line 4: unknown mineral
                            "S,qtz,0,0,0,1\n"          # line 5: alias, fine
                            "S,quartz,3,3,3,3\n"       # line 6: zero length
                            "S,biotite,x,0,1,0\n")     # line 7: not a number
    with pytest.raises(TraceInputError) as info:
        _run(tmp_path, traces, _areas(tmp_path))
    msg = str(info.value)
    assert "traces.csv: 2 lines with zero length, expected a trace of positive length" in msg
    assert "lines 3, 6" in msg
    assert "traces.csv: 1 lines with unknown mineral" in msg and "'garnet'" in msg
    assert "lines 4" in msg and "quartz" in msg
    assert "traces.csv: 1 lines with parse" in msg and "lines 7" in msg
    assert not (tmp_path / "out").exists()


def test_skipping_counts_each_kind(tmp_path):
    traces = _csv(tmp_path, "S,quartz,0,0,1,1\nS,quartz,2,2,2,2\nS,garnet,0,0,1,0\n"
                            "S,qtz,0,0,0,1\n")
    doc = _run(tmp_path, traces, _areas(tmp_path), skip_bad_records=True, min_fit_count=2)
    assert doc["input"]["skipped"] == {"total": 2, "zero_length": 1, "unknown_mineral": 1}
    assert doc["minerals"]["quartz"]["count"] == 2
    assert doc["minerals"]["quartz"]["total_length_mm"] == pytest.approx(1 + np.sqrt(2))
    assert json.loads((tmp_path / "out" / "stats.json").read_text())["input"]["skipped"]["total"] == 2


def test_traces_outside_a_geojson_section_are_listed_and_crossing_ones_clipped(tmp_path):
    area = {"type": "FeatureCollection", "features": [
        {"type": "Feature", "properties": {"mineral": "quartz"},
         "geometry": {"type": "Polygon", "coordinates": [[[0, 0], [10, 0], [10, 10], [0, 10],
                                                          [0, 0]]]}}]}
    lines = [[[1, 1], [2, 2]], [[20, 20], [30, 30]], [[5, 5], [15, 5]], [[-5, -5], [-1, -1]]]
    traces = {"type": "FeatureCollection", "features": [
        {"type": "Feature", "properties": {"mineral": "quartz"},
         "geometry": {"type": "LineString", "coordinates": c}} for c in lines]}
    (tmp_path / "area.geojson").write_text(json.dumps(area))
    (tmp_path / "t.geojson").write_text(json.dumps(traces))
    with pytest.raises(TraceInputError) as info:
        _run(tmp_path, tmp_path / "t.geojson", tmp_path / "area.geojson")
    msg = str(info.value)
    assert "t.geojson: 2 features with outside" in msg and "features 1, 3" in msg
    doc = _run(tmp_path, tmp_path / "t.geojson", tmp_path / "area.geojson",
               skip_bad_records=True, min_fit_count=2)
    q = doc["minerals"]["quartz"]
    assert q["count"] == 2
    assert q["total_length_mm"] == pytest.approx(np.sqrt(2) + 5.0)  # second one clipped at x=10
    assert q["area_mm2"] == pytest.approx(100.0)
    assert doc["input"]["clipped_to_boundary"] == 1
    assert doc["input"]["skipped"] == {"total": 2, "outside": 2}


def test_raster_areas_follow_equation_1_and_bound_the_section(tmp_path):
    labels = np.zeros((40, 50), np.uint8)
    labels[:, :30] = 1    # quartz: 1200 px
    labels[:10, 30:] = 4  # biotite: 200 px
    cv2.imwrite(str(tmp_path / "S.png"), labels)
    traces = _csv(tmp_path, "S,quartz,0.05,0.05,0.25,0.05\n"   # inside
                            "S,quartz,0.45,0.35,0.60,0.35\n"   # crosses x = 0.5 mm: clipped
                            "S,quartz,0.70,0.10,0.80,0.10\n")  # outside the 0.5 x 0.4 mm raster
    kw = dict(traces_path=traces, areas_raster_path=tmp_path / "S.png", pixel_size=1e-5,
              out_dir=tmp_path / "out", n_bootstrap=0, figures=False, min_fit_count=2)
    with pytest.raises(TraceInputError, match=r"1 lines with outside.*lines 4"):
        microcrack_statistics(**kw)
    doc = microcrack_statistics(**kw, skip_bad_records=True)
    q = doc["minerals"]["quartz"]
    assert q["area_mm2"] == pytest.approx(1200 * 0.01 ** 2)
    assert doc["minerals"]["biotite"]["area_mm2"] == pytest.approx(200 * 0.01 ** 2)
    assert q["total_length_mm"] == pytest.approx(0.20 + 0.05)
    assert q["p21_per_mm"] == pytest.approx(0.25 / 0.12)
    assert doc["input"]["pixel_counts"] == {"S": {"quartz": 1200, "biotite": 200}}


def test_raster_with_non_mineral_codes_is_refused(tmp_path):
    labels = np.ones((5, 5), np.uint8)
    labels[0, 0] = 9
    cv2.imwrite(str(tmp_path / "S.png"), labels)
    traces = _csv(tmp_path, "S,quartz,0,0,0.01,0.01\n")
    with pytest.raises(ValueError, match=r"pixel values \{9: 1\}"):
        microcrack_statistics(traces_path=traces, areas_raster_path=tmp_path / "S.png",
                              pixel_size=1e-5, out_dir=tmp_path / "o", figures=False)


def test_traces_in_a_mineral_without_area_are_refused(tmp_path):
    traces = _csv(tmp_path, "S,plagioclase,0,0,1,1\n")
    with pytest.raises(ValueError, match="no plagioclase area"):
        _run(tmp_path, traces, _areas(tmp_path))


def test_bad_areas_csv_names_the_lines(tmp_path):
    traces = _csv(tmp_path, "S,quartz,0,0,1,1\n")
    with pytest.raises(ValueError, match=r"unknown mineral on lines \[3\]"):
        _run(tmp_path, traces, _areas(tmp_path, "S,quartz,10\nS,olivine,3\n"))
    with pytest.raises(ValueError, match=r"'area_mm2' must be a number >= 0 on lines \[2\]"):
        _run(tmp_path, traces, _areas(tmp_path, "S,quartz,-1\n"))


def test_missing_columns_and_cli_exit_code(tmp_path, capsys):
    bad = tmp_path / "bad.csv"
    bad.write_text("mineral,x1,y1,x2\nquartz,0,0,1\n")
    rc = main(["stats", "--traces", str(bad), "--areas", str(_areas(tmp_path)), "--out",
               str(tmp_path / "o")])
    assert rc == 2
    err = capsys.readouterr().err
    assert "missing column(s) ['section', 'y2']" in err and "bad.csv" in err


def test_existing_outputs_survive_a_failed_rerun(tmp_path):
    traces = _csv(tmp_path, "S,quartz,0,0,1,1\nS,quartz,0,0,2,0\n")
    _run(tmp_path, traces, _areas(tmp_path), min_fit_count=2)
    before = (tmp_path / "out" / "stats.json").read_text()
    _csv(tmp_path, "S,quartz,0,0,1,1\nS,quartz,5,5,5,5\n")
    with pytest.raises(TraceInputError):
        _run(tmp_path, traces, _areas(tmp_path), min_fit_count=2)
    assert (tmp_path / "out" / "stats.json").read_text() == before
