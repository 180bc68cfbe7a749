"""Inputs that are readable but implausible, tolerant readers, and model files checked when loaded.

Refusals end as one line ``egbm <command>: error: ...`` with exit code 2 and leave no output.
Input that may be legitimate passes with one line ``egbm <command>: warning: ...`` on stderr,
also stored in the output's ``warnings`` list (summary.json, stats.json); the clean input of the
same kind gives none, so every warning check could fail.
"""

from __future__ import annotations

import json
import re
import signal

import cv2
import numpy as np
import pytest
from reliability_helpers import CONFIG, SHARED_DATA, egbm, snapshot
from test_reliability_bad_inputs import MINERAL_RGB, _photo_rgb
from test_reliability_interrupts import _killed_at, _visible

LOG_LINE = re.compile(r"^\d{4}-\d\d-\d\d \d\d:\d\d:\d\d,\d+ [A-Z]+ ")


def _one_error_line(err: str, command: str) -> str:
    """The error as the one stderr line it must be (log records, if captured, set aside)."""
    lines = [line for line in err.strip().splitlines() if not LOG_LINE.match(line)]
    assert len(lines) == 1 and lines[0].startswith(f"egbm {command}: error: "), err
    assert "Traceback" not in err
    return lines[0]


def _warnings(err: str, command: str) -> list[str]:
    lines = [line for line in err.splitlines() if f"egbm {command}: warning: " in line]
    return [line.split(": warning: ", 1)[1] for line in lines]


# ------------------------------------------------------------------------- segment
def _kill_after_renames(module: str, renames: int, *, extra_condition: str = "True") -> str:
    """Trap code for :func:`_killed_at`: ``module``'s ``os.replace`` lets ``renames`` renames into
    the output folder (the last argument) through, then SIGKILLs the process at the next one."""
    return (f"import {module}\n"
            "real, calls = os.replace, []\n"
            "def replace(a, b):\n"
            f"    if str(b).startswith(sys.argv[-1]) and {extra_condition}:\n"
            "        calls.append(b)\n"
            f"        if len(calls) > {renames}:\n"
            "            os.kill(os.getpid(), signal.SIGKILL)\n"
            "    real(a, b)\n"
            f"{module}.os.replace = replace\n")


def _write_photo(path, rgb):
    cv2.imwrite(str(path), np.ascontiguousarray(rgb[:, :, ::-1]))
    return path


def _segment(photo, out, *, pixel="0.1", radius="1", speck="4"):
    return ["segment", photo, "--pixel-size-mm", pixel, "--thresholds", "28,55,10.5",
            "--median-radius-px", radius, "--min-speck-px", speck, "--no-figures", "--out", out]


@pytest.mark.parametrize(("shape", "radius", "speck", "words"), [
    ((5, 5), "5", "400", "photo of 5 x 5 px is not larger than the median kernel of 11 x 11 px"),
    ((90, 120), "60", "4", "photo of 120 x 90 px is not larger than the median kernel of 121 x 121"),
    ((12, 200), "6", "4", "photo of 200 x 12 px is not larger than the median kernel of 13 x 13"),
    ((30, 30), "1", "400", "photo of 30 x 30 px (900 px) has room for fewer than 4 grains"),
])
def test_photo_too_small_for_its_kernel_or_grains_is_refused(tmp_path, shape, radius, speck, words):
    h, w = shape
    photo = _write_photo(tmp_path / "small.png", np.resize(_photo_rgb(), (h, w, 3)))
    out = tmp_path / "out"
    code, _, err = egbm(_segment(photo, out, radius=radius, speck=speck))
    assert code == 2
    line = _one_error_line(err, "segment")
    assert str(photo) in line and words in line and "expected" in line
    assert not out.exists() or _visible(out) == []


def _uniform_photo(colour, h=90, w=120):
    noise = np.random.default_rng(1).integers(-4, 5, (h, w, 3))
    return np.clip(np.array(colour)[None, None, :] + noise, 0, 255).astype(np.uint8)


def test_clean_photo_gives_no_warning(tmp_path):
    photo = _write_photo(tmp_path / "good.png", _photo_rgb())
    code, _, err = egbm(_segment(photo, tmp_path / "out"))
    assert code == 0, err
    assert _warnings(err, "segment") == []
    assert json.loads((tmp_path / "out" / "summary.json").read_text())["warnings"] == []


@pytest.mark.parametrize(("kind", "words"), [
    ("one colour", "kfeldspar covers 100.00 % of the photo (more than 98 %)"),
    ("no biotite", "no biotite in the mineral map although the thresholds define it"),
    ("pixel 1e9 mm", "pixel size 1e+09 mm (--pixel-size-mm) is outside the plausible range"),
    ("pixel 1e-6 mm", "pixel size 1e-06 mm (--pixel-size-mm) is outside the plausible range"),
])
def test_implausible_photo_passes_with_a_warning(tmp_path, kind, words):
    rgb, pixel = _photo_rgb(), "0.1"
    if kind == "one colour":
        rgb = _uniform_photo(MINERAL_RGB[2])
    elif kind == "no biotite":
        dark = rgb.astype(int).sum(axis=2) < 150
        rgb[dark] = _uniform_photo(MINERAL_RGB[1])[dark]
    else:
        pixel = kind.split()[1]
    photo = _write_photo(tmp_path / "photo.png", rgb)
    out = tmp_path / "out"
    code, _, err = egbm(_segment(photo, out, pixel=pixel))
    assert code == 0, err
    shown = _warnings(err, "segment")
    assert any(words in w and str(photo) in w for w in shown), err
    assert json.loads((out / "summary.json").read_text())["warnings"] == shown


# ------------------------------------------------------------------------- stats
TRACES = "section,mineral,x1,y1,x2,y2\nS,quartz,0,0,1,1\nS,quartz,1,0,3,0\nS,quartz,2,2,2,3\n"
AREAS = "section,mineral,area_mm2\nS,quartz,10\nS,biotite,5\n"


def _stats(traces, areas, out, *extra):
    return ["stats", "--traces", traces, "--areas", areas, "--bootstrap", "0", "--no-figures",
            "--min-fit-count", "2", "--out", out, *extra]


@pytest.mark.parametrize(("traces", "unit", "words"), [
    (TRACES, "mm", []),
    (TRACES, "m", ["section 'S': a trace of 2000 mm is longer than the diagonal of its area "
                   "(15 mm2, 5.477 mm)", "quartz P21 = 441.4 /mm is outside what thin sections show"]),
    (TRACES, "um", ["quartz P21 = 0.0004414 /mm is outside what thin sections show"]),
    ("section,mineral,x1,y1,x2,y2\n" + "".join(f"S,quartz,{x},0,{x},{y}\n"
                                               for x, y in ((0, 1), (30, 1.5), (60, 2))),
     "mm", ["section 'S': traces spread over 60.03 mm, more than 10 diagonals of its area"]),
])
def test_traces_that_do_not_fit_their_areas_warn(tmp_path, traces, unit, words):
    (tmp_path / "t.csv").write_text(traces)
    (tmp_path / "a.csv").write_text(AREAS)
    out = tmp_path / "out"
    code, _, err = egbm(_stats(tmp_path / "t.csv", tmp_path / "a.csv", out, "--unit", unit))
    assert code == 0, err
    shown = _warnings(err, "stats")
    assert len(shown) == len(words), err
    for w, expected in zip(shown, words, strict=True):
        assert w.startswith("t.csv: ") and expected in w and "check --unit" in w
    assert json.loads((out / "stats.json").read_text())["warnings"] == shown


def test_implausible_raster_pixel_size_warns(tmp_path):
    raster = np.ones((40, 50), np.uint8)
    cv2.imwrite(str(tmp_path / "S.png"), raster)
    (tmp_path / "t.csv").write_text("section,mineral,x1,y1,x2,y2\nS,quartz,1,1,2,2\nS,quartz,3,1,4,3\n")
    code, _, err = egbm(["stats", "--traces", tmp_path / "t.csv", "--areas-raster", tmp_path / "S.png",
                         "--pixel-size-mm", "5", "--bootstrap", "0", "--no-figures", "--out",
                         tmp_path / "out"])
    assert code == 0, err
    assert any("pixel size 5 mm (--pixel-size-mm) is outside" in w for w in _warnings(err, "stats"))


def _spreadsheet(text: str) -> bytes:
    """The same table as spreadsheet software's "CSV UTF-8": a BOM and CRLF line ends."""
    return b"\xef\xbb\xbf" + text.replace("\n", "\r\n").encode("utf-8")


def _fracpaq_and_areas():
    lines = (SHARED_DATA / "fracpaq-examples" / "ThinSection_H12Z.txt").read_text().splitlines()
    good = [ln for ln in lines[:1200] if ln.strip()]
    return "\n".join(good) + "\n", "section,mineral,area_mm2\nt,quartz,4.0e7\n"


@pytest.mark.parametrize("kind", ["csv", "csv with a blank line and spaces", "fracpaq", "geojson"])
def test_bom_and_crlf_give_the_same_stats(tmp_path, monkeypatch, kind):
    name = {"fracpaq": "t.txt", "geojson": "t.geojson"}.get(kind, "t.csv")
    extra = ["--format", "fracpaq", "--mineral", "quartz"] if kind == "fracpaq" else []
    traces, areas = TRACES, AREAS
    if kind == "csv with a blank line and spaces":
        traces = TRACES.replace("\nS,quartz,1,0", "\n\nS, quartz ,1,0")
    elif kind == "fracpaq":
        if not (SHARED_DATA / "fracpaq-examples" / "ThinSection_H12Z.txt").exists():
            pytest.skip("data set missing: fracpaq-examples")
        traces, areas = _fracpaq_and_areas()
    elif kind == "geojson":
        traces = json.dumps({"type": "FeatureCollection", "features": [
            {"type": "Feature", "properties": {"mineral": "quartz", "section": "S"},
             "geometry": {"type": "LineString", "coordinates": c}}
            for c in ([[0, 0], [1, 1]], [[1, 0], [3, 0]], [[2, 2], [2, 3]])]}, indent=1)
    docs = []
    for folder, encode in (("clean", str.encode), ("spreadsheet", _spreadsheet)):
        work = tmp_path / folder
        work.mkdir()
        (work / name).write_bytes(encode(traces))
        (work / "a.csv").write_bytes(encode(areas))
        monkeypatch.chdir(work)
        code, _, err = egbm(_stats(name, "a.csv", "out", *extra))
        assert code == 0, err
        docs.append((work / "out" / "stats.json").read_text())
    assert docs[0] == docs[1]
    assert json.loads(docs[0])["total"]["count"] > 0


def test_bom_and_crlf_in_the_sheet_grain_and_boundary_tables(tmp_path):
    from egbm.config import load_config, load_specimens
    from egbm.specimen.fabric import load_boundary_pairs, load_boundary_segments

    cfg = load_config(CONFIG)
    sheet = CONFIG.parent / "specimens.tsv"
    spreadsheet = tmp_path / "specimens.tsv"
    spreadsheet.write_bytes(_spreadsheet(sheet.read_text()))
    clean, tolerant = load_specimens(sheet, cfg), load_specimens(spreadsheet, cfg)
    assert clean.equals(tolerant) and list(clean.columns) == list(tolerant.columns)
    code, out, err = egbm(["config", "check", CONFIG, "--specimens", spreadsheet])
    assert code == 0 and f"{len(clean)} specimens" in out, err

    grains = "grain_id,mineral,area_m2,equivalent_diameter_m\n" + "".join(
        f"{k},{1 + k % 4},{1e-6 * k},{(1 + k % 7) * 1e-3}\n" for k in range(1, 40))
    pooled = []
    for name, data in (("clean.csv", grains.encode()), ("excel.csv", _spreadsheet(grains))):
        (tmp_path / name).write_bytes(data)
        code, _, err = egbm(["grain-sizes", tmp_path / name, "--out", tmp_path / f"{name}.json"])
        assert code == 0, err
        pooled.append(json.loads((tmp_path / f"{name}.json").read_text())["minerals"])
    quartz = sum(1 for k in range(1, 40) if 1 + k % 4 == 1)
    assert pooled[0] == pooled[1] and pooled[0]["quartz"]["n_grains"] == quartz

    boundaries = "x1,y1,x2,y2,grain_left,grain_right\n0,0,10,0,1,2\n10,0,10,10,2,3\n5,5,5,5,3,4\n"
    (tmp_path / "b.csv").write_text(boundaries)
    (tmp_path / "b-excel.csv").write_bytes(_spreadsheet(boundaries))
    for load in (lambda p: load_boundary_segments(p, 1e-4), load_boundary_pairs):
        a, b = load(tmp_path / "b.csv"), load(tmp_path / "b-excel.csv")
        assert a.shape[0] == 2 and np.array_equal(a, b)


# ------------------------------------------------------------------------- config and sheet
@pytest.mark.parametrize(("text", "words"), [
    ("dem:\n  damping: 0.7\nscb:\n  span_mm: 15\ndem:\n  damping: 0.5\n",
     "duplicate key 'dem' on lines 1 and 5"),
    ("microparameters:\n  minerals:\n    quartz:\n      pb_tensile_mpa: 100\n"
     "      pb_cohesion_mpa: 200\n      pb_tensile_mpa: 90\n",
     "duplicate key 'pb_tensile_mpa' on lines 4 and 6"),
])
def test_repeated_yaml_key_is_refused_in_config_and_overlay(tmp_path, text, words):
    dup = tmp_path / "dup.yaml"
    dup.write_text(text)
    profile = CONFIG.parent / "profiles" / "quick.yaml"
    for argv, named in ((["config", "check", CONFIG, profile, dup], dup),
                        (["config", "check", CONFIG, dup], dup)):
        code, _, err = egbm(argv)
        assert code == 2
        line = _one_error_line(err, "config")
        assert f"{named}: {words}; expected each key once" in line
    base = tmp_path / "base.yaml"
    base.write_text(CONFIG.read_text() + "\nseeds:\n  packing: 99\n")
    code, _, err = egbm(["build", "packing", "--config", base, "--out", tmp_path / "pk.npz"])
    assert code == 2 and "duplicate key 'seeds' on lines" in _one_error_line(err, "build")
    assert not (tmp_path / "pk.npz").exists()
    assert egbm(["config", "check", CONFIG, profile])[0] == 0  # the shipped files have none


@pytest.mark.parametrize(("extra", "line"), [(["extra"], 2), (["1", "2"], 4)])
def test_sheet_row_with_too_many_fields_names_line_and_columns(tmp_path, extra, line):
    rows = (CONFIG.parent / "specimens.tsv").read_text().splitlines()
    header = rows[0].split("\t")
    row = "\t".join(["EGBM-9", "image", "granite-1", "32", "55", "0", ""]
                    + [""] * (len(header) - 7) + extra)
    fields = len(header) + len(extra)
    sheet = tmp_path / "specimens.tsv"
    # a comment line before the row: the line number is the file's, comments included
    body = [rows[0], row, *rows[1:3]] if line == 2 else [rows[0], "# a comment", rows[1], row]
    sheet.write_text("\n".join(body) + "\n")
    code, _, err = egbm(["config", "check", CONFIG, "--specimens", sheet])
    assert code == 2
    msg = _one_error_line(err, "config")
    assert f"{sheet}: line {line}: {fields} fields, expected {len(header)} " \
           f"({', '.join(header)})" in msg


# ------------------------------------------------------------------------- model files
@pytest.fixture(scope="module")
def model_path(tmp_path_factory):
    from reliability_helpers import vgbm_model

    from egbm.dem.model_file import write_model

    path = tmp_path_factory.mktemp("model") / "model.npz"
    write_model(path, vgbm_model())
    return path


def _free_particles(data):
    """Particles in no smooth-joint contact (moving them keeps every other check valid)."""
    sj = data["contact_model"] == 2
    joined = set(data["contact_i"][sj].tolist()) | set(data["contact_j"][sj].tolist())
    return [k for k in range(len(data["particle_radius"])) if k not in joined]


@pytest.mark.parametrize("kind", ["coincident", "inside"])
def test_overlapping_particles_are_refused_before_any_run_output(model_path, tmp_path, kind):
    with np.load(model_path, allow_pickle=False) as npz:
        data = {k: npz[k] for k in npz.files}
    pos, radius = data["particle_pos"].copy(), data["particle_radius"]
    free = _free_particles(data)
    assert len(free) >= 2
    big = max(free, key=lambda k: radius[k])
    small = min((k for k in free if k != big), key=lambda k: radius[k])
    if kind == "coincident":
        pos[small] = pos[big]
        words = "lie at the same position"
    else:  # wholly inside: centres (r_big - r_small) / 2 apart
        assert radius[small] < radius[big]
        pos[small] = pos[big] + [0.5 * (radius[big] - radius[small]), 0.0]
        words = "lie one inside the other"
    data["particle_pos"] = pos
    bad = tmp_path / "bad.npz"
    np.savez(bad, **data)
    out = tmp_path / "run"
    code, _, err = egbm(["simulate", bad, "--experiment", "scb", "--out", out, "--max-steps", "200",
                         "--record-every", "50", "--checkpoint-dir", tmp_path / "ck"])
    assert code == 2
    line = _one_error_line(err, "simulate")
    a, b = sorted((small, big))
    assert f"{bad}: particles {a} and {b} {words}" in line
    assert "x the smaller radius" in line and "expected an initial overlap of at most 0.1" in line
    assert not out.exists() and not (tmp_path / "ck").exists()
    from egbm.dem.model_file import load_model

    assert load_model(model_path).n_particles == len(radius)  # the untouched file loads


def test_simulate_blow_up_ends_as_one_line_and_debug_shows_the_traceback(model_path, tmp_path):
    argv = ["simulate", model_path, "--experiment", "scb", "--out", tmp_path / "run",
            "--max-steps", "400", "--record-every", "50", "--checkpoint-dir", tmp_path / "ck",
            "--rate-m-s", "30000"]
    code, _, err = egbm(argv)
    assert code == 2
    line = _one_error_line(err, "simulate")
    assert f"{model_path}: the scb run of " in line and " particles failed at step " in line
    assert ": particle " in line and not (tmp_path / "run").exists()
    for debug in (argv + ["--debug"], ["--debug", *argv]):
        code, _, err = egbm(debug)
        assert code == 2 and "Traceback" in err and "SimulationError" in err
        assert err.strip().splitlines()[-1] == line


# ------------------------------------------------------------------------- segment rerun killed
@pytest.mark.parametrize("renamed", [1, 4])
def test_killed_segment_rerun_leaves_old_outputs_or_none_marked_finished(tmp_path, renamed):
    from egbm.imaging.pipeline import OUTPUT_FILES

    photo = _write_photo(tmp_path / "photo.png", _photo_rgb())
    out = tmp_path / "out"
    assert egbm(_segment(photo, out))[0] == 0
    finished = snapshot(out)
    # the rerun segments another photo (every output differs), killed after `renamed` renames
    other = _write_photo(tmp_path / "other.png", np.ascontiguousarray(_photo_rgb()[::-1]))
    argv = [str(a) for a in _segment(other, out)]
    trap = _kill_after_renames("egbm.imaging.pipeline", renamed,
                               extra_condition="'.segment-staging' not in str(b)")
    proc = _killed_at(trap, argv)
    assert proc.returncode == -signal.SIGKILL, proc.stderr
    left = _visible(out)
    assert "summary.json" not in left  # the old marker went aside first, the new one never came
    changed = [n for n in left if snapshot(out).get(n) != finished.get(n)]
    assert len(changed) == renamed  # new files did land beside old ones: only the marker tells
    code, _, err = egbm(argv)
    assert code == 0, err
    assert _visible(out) == sorted([*OUTPUT_FILES, "provenance.json"])  # and its record
    assert json.loads((out / "summary.json").read_text())["source"] == str(other)


def test_table_that_is_not_utf8_names_file_and_line(tmp_path):
    (tmp_path / "t.csv").write_text(TRACES)
    areas = tmp_path / "a.csv"
    areas.write_bytes("section,mineral,area_mm2\nS,quartz,10\nS,biotite,5 # Glimmer, dunkel\n"
                      "S,kfeldspar,1 # Feldspat (rosé)\n".encode("latin-1"))
    code, _, err = egbm(_stats(tmp_path / "t.csv", areas, tmp_path / "out"))
    assert code == 2
    line = _one_error_line(err, "stats")
    assert f"{areas}: line 4: byte 0xe9 is not UTF-8 text" in line and "CSV UTF-8" in line
    assert not (tmp_path / "out").exists()


def test_killed_stats_rerun_leaves_no_stats_json_beside_new_files(tmp_path):
    (tmp_path / "t.csv").write_text(TRACES)
    (tmp_path / "other.csv").write_text(TRACES.replace("2,2,2,3", "2,2,2,4"))
    (tmp_path / "a.csv").write_text(AREAS)
    out = tmp_path / "out"
    assert egbm(_stats(tmp_path / "t.csv", tmp_path / "a.csv", out))[0] == 0
    finished = snapshot(out)
    argv = [str(a) for a in _stats(tmp_path / "other.csv", tmp_path / "a.csv", out)]
    trap = _kill_after_renames("egbm.io", 1)
    proc = _killed_at(trap, argv)
    assert proc.returncode == -signal.SIGKILL, proc.stderr
    left = _visible(out)
    assert "stats.json" not in left
    assert [n for n in left if snapshot(out)[n] != finished[n]] == ["table2.csv"]
    assert egbm(argv)[0] == 0 and (out / "stats.json").exists()


def test_refusal_listing_several_problems_is_still_one_line(tmp_path):
    (tmp_path / "t.csv").write_text("section,mineral,x1,y1,x2,y2\nS,quartz,0,0,1,1\n"
                                    "S,quartz,2,2,2,2\nS,garnet,0,0,1,0\nS,quartz,0,0,x,1\n")
    (tmp_path / "a.csv").write_text(AREAS)
    code, _, err = egbm(_stats(tmp_path / "t.csv", tmp_path / "a.csv", tmp_path / "out"))
    assert code == 2
    line = _one_error_line(err, "stats")
    for words in ("zero length", "unknown mineral", "parse", "--skip-bad-lines"):
        assert words in line
    config = tmp_path / "c.yaml"
    text = CONFIG.read_text()
    assert "  damping: 0.7 " in text and "  packing: 11 " in text
    config.write_text(text.replace("  damping: 0.7 ", "  damping: high ", 1)
                      .replace("  packing: 11 ", "  packing: 1.5 ", 1))
    code, _, err = egbm(["config", "check", config])
    assert code == 2
    line = _one_error_line(err, "config")  # two schema errors, each once, on one line
    assert "invalid configuration" in line and "dem.damping" in line and "seeds.packing" in line
