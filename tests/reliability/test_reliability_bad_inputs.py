"""The catalogue of bad inputs (docs/errors.md) through the `egbm` command.

Each case asserts exit code 2, a message that names the file, field or key and what was
expected, and that no output is left behind: the output does not exist afterwards, or, where a
finished output existed before, it is byte for byte unchanged. The stages' own tests check the
same refusals at function level (listed in docs/errors.md); these go through `egbm.cli.main`,
the edge the workflow uses.
"""

from __future__ import annotations

import json
import shutil

import cv2
import numpy as np
import pandas as pd
import pytest
import yaml
from PIL import Image
from reliability_helpers import CONFIG, SHARED_DATA, egbm, grain_raster, mixed_mineral, snapshot

# sRGB colours whose L*a*b* fall clearly into Table 1's classes (thresholds 28, 55, 10.5)
MINERAL_RGB = {1: (112, 112, 118), 2: (235, 190, 150), 3: (220, 220, 226), 4: (28, 26, 24)}


def _photo_rgb(h: int = 90, w: int = 120) -> np.ndarray:
    grains, _, _ = grain_raster(mixed_mineral, cell_px=30)
    labels = grains["labels"][:h, :w]
    rgb = np.zeros((h, w, 3), np.uint8)
    for code, colour in MINERAL_RGB.items():
        rgb[labels == code] = colour
    noise = np.random.default_rng(0).integers(-6, 7, rgb.shape)
    return np.clip(rgb.astype(int) + noise, 0, 255).astype(np.uint8)


def _segment_args(photo, out):
    return ["segment", photo, "--pixel-size-mm", "0.1", "--thresholds", "28,55,10.5",
            "--median-radius-px", "1", "--min-speck-px", "4", "--no-figures", "--out", out]


@pytest.fixture(scope="module")
def finished_segment(tmp_path_factory):
    """A finished `egbm segment` output folder (to check that a failed rerun keeps it)."""
    folder = tmp_path_factory.mktemp("segment")
    photo = folder / "good.png"
    cv2.imwrite(str(photo), _photo_rgb()[:, :, ::-1])
    code, _, err = egbm(_segment_args(photo, folder / "out"))
    assert code == 0, err
    return folder / "out"


def _bad_photo(tmp_path, kind):
    rgb = _photo_rgb()
    path = tmp_path / {"tiff16": "photo.tif"}.get(kind, "photo.png")
    if kind == "missing":
        return tmp_path / "no-such-photo.png"
    if kind == "truncated":
        cv2.imwrite(str(path), rgb[:, :, ::-1])
        path.write_bytes(path.read_bytes()[:300])
    elif kind == "not-an-image":
        path.write_text("section,mineral,x1,y1,x2,y2\n")
    elif kind == "empty":
        path.write_bytes(b"")
    elif kind == "grey":
        cv2.imwrite(str(path), rgb[:, :, 0])
    elif kind == "grey+alpha":
        Image.fromarray(np.dstack([rgb[:, :, 0], np.full(rgb.shape[:2], 255, np.uint8)]),
                        "LA").save(path)
    elif kind == "transparent":
        Image.fromarray(np.dstack([rgb, np.full(rgb.shape[:2], 128, np.uint8)]), "RGBA").save(path)
    elif kind == "png16":
        cv2.imwrite(str(path), rgb[:, :, ::-1].astype(np.uint16) * 257)
    elif kind == "tiff16":
        cv2.imwrite(str(path), rgb[:, :, ::-1].astype(np.uint16) * 257)
    return path


@pytest.mark.parametrize(("kind", "words"), [
    ("missing", "no such file"),
    ("truncated", "truncated"),
    ("not-an-image", "unreadable"),
    ("empty", "unreadable"),
    ("grey", "grayscale"),
    ("grey+alpha", "grayscale"),
    ("transparent", "transparent"),
    ("png16", "16-bit PNG"),
    ("tiff16", "16-bit TIFF"),
])
def test_bad_photo_keeps_the_finished_outputs(tmp_path, finished_segment, kind, words):
    out = tmp_path / "out"
    shutil.copytree(finished_segment, out)
    before = snapshot(out)
    photo = _bad_photo(tmp_path, kind)
    code, _, err = egbm(_segment_args(photo, out))
    assert code == 2
    assert str(photo) in err and words in err
    assert "expected" in err or kind == "missing"
    assert snapshot(out) == before
    fresh = tmp_path / "fresh"
    assert egbm(_segment_args(photo, fresh))[0] == 2
    assert not fresh.exists() or not any(fresh.iterdir())


# ------------------------------------------------------------------------- specimen window
def test_check_window_names_the_edge_a_rotation_crosses():
    from egbm.imaging import check_window

    shape, pixel, radius = (300, 400), 1e-4, 12.5e-3       # 40 x 30 mm photo
    check_window(shape, pixel, (0.020, 0.020), 0.0, radius)  # fits upright
    with pytest.raises(ValueError, match=r"does not fit.*bottom edge"):
        check_window(shape, pixel, (0.020, 0.020), 180.0, radius)  # arc points down, 5 mm out
    with pytest.raises(ValueError, match="pixel size"):
        check_window(shape, -1e-4, (0.020, 0.020), 0.0, radius)


@pytest.fixture(scope="module")
def build_inputs(tmp_path_factory):
    """Packing, grain raster, boundaries and stats files for `egbm build egbm` / `vgbm`."""
    from reliability_helpers import GRAIN_SIZES, packing, stats_dict

    from egbm.specimen import save_packing

    folder = tmp_path_factory.mktemp("build")
    save_packing(folder / "pk.npz", packing())
    grains, segs, _ = grain_raster(mixed_mineral)
    np.savez(folder / "grains.npz", **grains)
    pd.DataFrame(segs / grains["pixel_size_m"], columns=["x1", "y1", "x2", "y2"]).to_csv(
        folder / "boundaries.csv", index=False)
    (folder / "stats.json").write_text(json.dumps(stats_dict()))
    sizes = {"minerals": {k: {"equivalent_diameter": {"lognormal": v}} for k, v in GRAIN_SIZES.items()}}
    (folder / "sizes.json").write_text(json.dumps(sizes))
    _overlay_config(folder, SMALL_SCB, name="config.yaml")
    return folder


def _egbm_args(f, out, *extra, centre=("20", "20"), config=None):
    config = config or f / "config.yaml"
    return ["build", "egbm", "--packing", f / "pk.npz", "--grains", f / "grains.npz",
            "--boundaries", f / "boundaries.csv", "--stats", f / "stats.json", "--config", config,
            "--centre-mm", *centre, "--out", out, *extra]


def _vgbm_args(f, out, *extra, config=None, composition="VGBM-1"):
    config = config or f / "config.yaml"
    return ["build", "vgbm", "--packing", f / "pk.npz", "--grain-sizes", f / "sizes.json",
            "--stats", f / "stats.json", "--config", config, "--composition", composition,
            "--out", out, *extra]


def test_rotated_window_outside_the_photo_keeps_the_old_model(build_inputs, tmp_path):
    out, report = tmp_path / "m.npz", tmp_path / "m.json"
    code, _, err = egbm(_egbm_args(build_inputs, out, "--report", report))
    assert code == 0, err
    before = snapshot(tmp_path)
    code, _, err = egbm(_egbm_args(build_inputs, out, "--report", report, "--rotation-deg", "180"))
    assert code == 2 and "leaves the photo" in err and "grains" in err
    assert snapshot(tmp_path) == before


# ------------------------------------------------------------------------- traces
def _stats_args(traces, areas, out, *extra):
    return ["stats", "--traces", traces, "--areas", areas, "--bootstrap", "0", "--no-figures",
            "--min-fit-count", "2", "--out", out, *extra]


@pytest.fixture()
def finished_stats(tmp_path):
    traces, areas = tmp_path / "good.csv", tmp_path / "areas.csv"
    traces.write_text("section,mineral,x1,y1,x2,y2\nS,quartz,0,0,1,1\nS,quartz,1,0,3,0\n"
                      "S,quartz,2,2,2,3\n")
    areas.write_text("section,mineral,area_mm2\nS,quartz,10\nS,biotite,5\n")
    out = tmp_path / "out"
    code, _, err = egbm(_stats_args(traces, areas, out))
    assert code == 0, err
    return areas, out


@pytest.mark.parametrize(("row", "words"), [
    ("S,quartz,2,2,2,2", "1 lines with zero length, expected a trace of positive length"),
    ("S,garnet,0,0,1,0", "unknown mineral"),
    ("S,quartz,0,0,x,1", "parse"),
])
def test_bad_trace_rows_keep_the_finished_stats(tmp_path, finished_stats, row, words):
    areas, out = finished_stats
    before = snapshot(out)
    traces = tmp_path / "bad.csv"
    traces.write_text(f"section,mineral,x1,y1,x2,y2\nS,quartz,0,0,1,1\n{row}\n")
    code, _, err = egbm(_stats_args(traces, areas, out))
    assert code == 2 and "bad.csv" in err and words in err and "lines 3" in err
    assert snapshot(out) == before


def test_traces_outside_their_section(tmp_path):
    square = [[[0, 0], [10, 0], [10, 10], [0, 10], [0, 0]]]
    (tmp_path / "area.geojson").write_text(json.dumps({"type": "FeatureCollection", "features": [
        {"type": "Feature", "properties": {"mineral": "quartz"},
         "geometry": {"type": "Polygon", "coordinates": square}}]}))
    lines = [[[1, 1], [2, 2]], [[1, 2], [3, 2]], [[20, 20], [30, 30]]]
    (tmp_path / "t.geojson").write_text(json.dumps({"type": "FeatureCollection", "features": [
        {"type": "Feature", "properties": {"mineral": "quartz"},
         "geometry": {"type": "LineString", "coordinates": c}} for c in lines]}))
    out = tmp_path / "out"
    code, _, err = egbm(_stats_args(tmp_path / "t.geojson", tmp_path / "area.geojson", out))
    assert code == 2 and "t.geojson: 1 features with outside" in err and "features 2" in err  # 0-based
    assert not (out / "stats.json").exists()


def test_corrupt_fracpaq_file_keeps_the_finished_stats(tmp_path, finished_stats):
    path = SHARED_DATA / "fracpaq-examples" / "ThinSection_H12Z.txt"
    if not path.exists():
        pytest.skip(f"data set missing: {path}")
    _, out = finished_stats
    before = snapshot(out)
    areas = tmp_path / "areas-h12z.csv"
    areas.write_text("section,mineral,area_mm2\nThinSection_H12Z,quartz,4.0e7\n")
    code, _, err = egbm(_stats_args(path, areas, out, "--format", "fracpaq", "--mineral", "quartz"))
    assert code == 2
    assert "ThinSection_H12Z.txt: 30 lines with parse" in err and "--skip-bad-lines" in err
    assert snapshot(out) == before


# ------------------------------------------------------------------------- config
#: the reduced SCB of reliability_helpers (R = 12.5 mm) in config units
SMALL_SCB = {"scb": {"diameter_mm": 25.0, "notch_length_mm": 6.25, "notch_width_mm": 1.5,
                     "span_mm": 15.0, "roller_radius_mm": 1.0},
             "particles": {"r_min_mm": 0.5}}


def _overlay_config(tmp_path, overlay: dict, name: str = "bad-config.yaml"):
    from egbm.config import deep_merge

    cfg = deep_merge(deep_merge(yaml.safe_load(CONFIG.read_text()), SMALL_SCB), overlay)
    cfg["specimens"] = str(CONFIG.parent / "specimens.tsv")
    path = tmp_path / name
    path.write_text(yaml.safe_dump(cfg))
    return path


QUARTZ = ("microparameters", "minerals", "quartz")


def _nested(keys, value):
    out = value
    for key in reversed(keys):
        out = {key: out}
    return out


@pytest.mark.parametrize(("overlay", "words"), [
    (_nested(("voronoi", "compositions", "VGBM-1", "quartz"), 70.0),
     "voronoi.compositions.VGBM-1: mineral contents sum to 105.25 %; expected 100 %"),
    (_nested(("photos", "granite-2", "synthetic", "composition", "biotite"), 4.0),
     "photos.granite-2.synthetic.composition: mineral contents sum to 90 %"),
    (_nested(QUARTZ + ("pb_tensile_mpa",), 0.0), "minerals.quartz.pb_tensile_mpa"),
    (_nested(QUARTZ + ("pb_cohesion_mpa",), -5.0), "minerals.quartz.pb_cohesion_mpa"),
    (_nested(QUARTZ + ("contact_modulus_gpa",), 0.0), "minerals.quartz.contact_modulus_gpa"),
    (_nested(QUARTZ + ("pb_modulus_gpa",), -64.0), "minerals.quartz.pb_modulus_gpa"),
    (_nested(("microparameters", "smooth_joint", "tensile_mpa"), 0.0),
     "smooth_joint.tensile_mpa"),
    (_nested(("microparameters", "smooth_joint", "normal_stiffness_factor"), -0.6),
     "smooth_joint.normal_stiffness_factor"),
    (_nested(("dfn", "weakening_factor"), 1.2), "dfn.weakening_factor"),
    (_nested(("dfn", "weakening_factor"), -0.1), "dfn.weakening_factor"),
    (_nested(("dem", "damping"), "high"), "dem.damping: 'high' is not of type 'number'"),
    (_nested(("particles", "r_min_mm"), "0.09 mm"), "particles.r_min_mm"),
    (_nested(("dfn", "enabled"), "yes"), "dfn.enabled"),
    (_nested(("seeds", "packing"), 1.5), "seeds.packing"),
])
def test_bad_config_value_names_its_key_and_builds_nothing(tmp_path, build_inputs, overlay, words):
    config = _overlay_config(tmp_path, overlay)
    for args in (["build", "packing", "--config", config, "--out", tmp_path / "pk.npz"],
                 _vgbm_args(build_inputs, tmp_path / "v.npz", "--report", tmp_path / "v.json",
                            config=config)):
        code, _, err = egbm(args)
        assert code == 2
        assert str(config) in err and words in err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bad-config.yaml"]


def test_config_that_is_not_a_mapping(tmp_path):
    config = tmp_path / "list.yaml"
    config.write_text("- a\n- b\n")
    code, _, err = egbm(["build", "packing", "--config", config, "--out", tmp_path / "pk.npz"])
    assert code == 2 and "list.yaml: expected a mapping at the top level, got list" in err
    assert not (tmp_path / "pk.npz").exists()


def test_composition_argument_that_does_not_sum_to_100(build_inputs, tmp_path):
    code, _, err = egbm(_vgbm_args(build_inputs, tmp_path / "v.npz", "--no-dfn",
                                   composition="quartz=50,kfeldspar=20,plagioclase=10,biotite=5"))
    assert code == 2 and "sum" in err and "100" in err
    assert not (tmp_path / "v.npz").exists()


@pytest.mark.parametrize("alpha", ["1.5", "-0.2"])
def test_alpha_outside_0_1_in_build_and_variant(build_inputs, tmp_path, alpha):
    model = tmp_path / "m.npz"
    assert egbm(_vgbm_args(build_inputs, model))[0] == 0
    code, _, err = egbm(["build", "variant", "--model", model, "--alpha-m", alpha,
                         "--out", tmp_path / "var.npz"])
    assert code == 2 and "alpha_m must lie in [0, 1]" in err and alpha in err
    code, _, err = egbm(_egbm_args(build_inputs, tmp_path / "e.npz", "--alpha-m", alpha))
    assert code == 2 and "alpha_m must lie in [0, 1]" in err
    # only the model that was built, and its provenance record
    assert sorted(p.name for p in tmp_path.iterdir()) == ["m.npz", "provenance.json"]


# ------------------------------------------------------------------------- model files
@pytest.fixture(scope="module")
def good_model(build_inputs):
    path = build_inputs / "model.npz"
    code, _, err = egbm(_vgbm_args(build_inputs, path))
    assert code == 0, err
    return path


def _tampered(good_model, tmp_path, **changes):
    with np.load(good_model, allow_pickle=False) as npz:
        data = {k: npz[k] for k in npz.files}
    model = data["contact_model"]
    for key, (value, rows) in changes.items():
        if data[key].ndim == 0:
            data[key] = np.array(value)
            continue
        arr = data[key].copy()
        sel = {"pb": model == 1, "sj": model == 2, "lin": model != 2, "all": slice(None),
               "first": 0, "first pb": np.flatnonzero(model == 1)[0]}[rows]
        arr[sel] = value
        data[key] = arr
    path = tmp_path / "tampered.npz"
    np.savez(path, **data)
    return path


def _simulate(model, out, *extra):
    return ["simulate", model, "--experiment", "scb", "--out", out, "--max-steps", "200",
            "--record-every", "50", "--checkpoint-dir", out.parent / "ck", *extra]


@pytest.mark.parametrize(("changes", "words"), [
    ({"pb_ten": (-1.0, "first pb")}, "`pb_ten` must be > 0"),
    ({"pb_ten": (0.0, "pb")}, "`pb_ten` must be > 0"),
    ({"sj_coh": (0.0, "sj")}, "`sj_coh` must be > 0"),
    ({"pb_kn": (-3e14, "pb")}, "`pb_kn` must be > 0"),
    ({"sj_ks": (0.0, "sj")}, "`sj_ks` must be > 0"),
    ({"contact_kn": (0.0, "lin")}, "`contact_kn` must be > 0"),
    ({"mineral_emod": (-1.0, "all")}, "`mineral_emod` must be > 0"),
    ({"particle_radius": (0.0, "first")}, "`particle_radius` must be > 0"),
    ({"format_version": (2, "all")}, "format_version is 2, but this egbm reads version 1"),
    ({"format": ("egbm-packing", "all")}, "format is 'egbm-packing', expected 'egbm-model'"),
])
def test_bad_model_file_is_refused_before_any_run_output(good_model, tmp_path, changes, words):
    path = _tampered(good_model, tmp_path, **changes)
    out = tmp_path / "run"
    code, _, err = egbm(_simulate(path, out))
    assert code == 2 and str(path) in err and words in err
    assert not out.exists() and not (tmp_path / "ck").exists()
    code, _, err = egbm(["build", "variant", "--model", path, "--dfn-off", "--out", tmp_path / "v.npz"])
    assert code == 2 and words in err and not (tmp_path / "v.npz").exists()


def test_model_file_that_is_not_an_npz(tmp_path):
    path = tmp_path / "model.npz"
    path.write_text("not a zip archive")
    code, _, err = egbm(_simulate(path, tmp_path / "run"))
    assert code == 2 and "not a readable NPZ model file" in err
    assert not (tmp_path / "run").exists()
    code, _, err = egbm(_simulate(tmp_path / "none.npz", tmp_path / "run"))
    assert code == 2 and "none.npz does not exist" in err


@pytest.mark.parametrize(("flag", "value", "words"), [
    ("--rate-m-s", "0", "rate must be > 0"),
    ("--dt-safety", "1.5", "dt_safety 1.5 is outside"),
    ("--stop-fraction", "1.2", "stop_fraction must lie in (0, 1)"),
    ("--record-every", "0", "record_every"),
])
def test_bad_simulate_setting_writes_no_run(good_model, tmp_path, flag, value, words):
    out = tmp_path / "run"
    code, _, err = egbm(_simulate(good_model, out, flag, value))
    assert code == 2 and words in err
    assert not out.exists() and not (tmp_path / "ck").exists()


def test_config_made_for_another_diameter_is_refused_at_build(build_inputs, tmp_path):
    # config.yaml's span (30 mm) does not fit the 25 mm packing: refused before anything is written
    code, _, err = egbm(_vgbm_args(build_inputs, tmp_path / "v.npz", config=CONFIG))
    assert code == 2 and "support span 30 mm (config scb.span_mm) must lie in (0, 25 mm)" in err
    assert not (tmp_path / "v.npz").exists()
