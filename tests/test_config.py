"""Config and specimen-sheet validation: each kind of bad value names its key."""

from pathlib import Path

import pytest
import yaml

from egbm.config import ConfigError, deep_merge, load_config, load_specimens

ROOT = Path(__file__).resolve().parents[1]
CONFIG = ROOT / "config" / "config.yaml"
SHEET = ROOT / "config" / "specimens.tsv"


def write_overlay(tmp_path, overlay: dict) -> Path:
    path = tmp_path / "overlay.yaml"
    path.write_text(yaml.safe_dump(overlay))
    return path


def test_default_config_and_sheet_are_valid():
    cfg = load_config(CONFIG)
    sheet = load_specimens(SHEET, cfg)
    assert (sheet["kind"] == "image").sum() == 16
    assert (sheet["kind"] == "voronoi").sum() == 3
    assert cfg["microparameters"]["minerals"]["quartz"]["pb_tensile_mpa"] == 39.1


def test_profiles_are_valid():
    for profile in sorted((ROOT / "config" / "profiles").glob("*.yaml")):
        load_config(CONFIG, profile)


@pytest.mark.parametrize(
    ("overlay", "needle"),
    [
        ({"dem": {"damping": "high"}}, "dem.damping"),  # wrong type
        ({"dem": {"damping_memory_transits": -1.0}}, "dem.damping_memory_transits"),
        ({"dem": {"mass_scaling_quantile": 1.5}}, "dem.mass_scaling_quantile"),
        ({"loading": {"switch_at": "never"}}, "loading.switch_at"),
        ({"particles": {"grading": {"fine_half_width_mm": 4, "transition_mm": 6,
                                    "coarse_factor": 0.5}}}, "particles.grading.coarse_factor"),
        ({"microparameters": {"minerals": {"quartz": {"pb_tensile_mpa": -3.0}}}}, "minerals.quartz.pb_tensile_mpa"),
        ({"microparameters": {"minerals": {"granite": {}}}}, "microparameters.minerals"),  # unknown mineral
        ({"dfn": {"minerals": ["quartz", "olivine"]}}, "dfn.minerals.1"),
        ({"dfn": {"weakening_factor": 1.5}}, "dfn.weakening_factor"),
        ({"photos": {"granite-1": {"thresholds": {"L_biotite_quartz": 60, "L_quartz_feldspar": 55}}}},
         "photos.granite-1.thresholds"),  # out of order
        ({"voronoi": {"compositions": {"VGBM-1": {"quartz": 70.0}}}}, "voronoi.compositions.VGBM-1"),  # sum != 100
        ({"scb": {"span_mm": 0}}, "scb.span_mm"),
        ({"particles": {"r_min_mm": 0.0}}, "particles.r_min_mm"),
    ],
)
def test_bad_values_name_their_key(tmp_path, overlay, needle):
    with pytest.raises(ConfigError) as info:
        load_config(CONFIG, write_overlay(tmp_path, overlay))
    assert needle in str(info.value)


def test_missing_key_is_named(tmp_path):
    cfg = yaml.safe_load(CONFIG.read_text())
    del cfg["scb"]["notch_length_mm"]
    path = tmp_path / "config.yaml"
    path.write_text(yaml.safe_dump(cfg))
    with pytest.raises(ConfigError, match=r"scb: 'notch_length_mm' is a required property"):
        load_config(path)


def test_unknown_top_level_key_is_refused(tmp_path):
    with pytest.raises(ConfigError, match="Additional properties are not allowed"):
        load_config(CONFIG, write_overlay(tmp_path, {"loadng": {"rate_m_s": 1}}))


def test_sheet_errors_name_line_and_field(tmp_path):
    cfg = load_config(CONFIG)
    bad = tmp_path / "sheet.tsv"
    bad.write_text("id\tkind\tphoto\tcentre_x_mm\tcentre_y_mm\trotation_deg\tvoronoi\n"
                   "EGBM-1\timage\tgranite-9\t30\t50\t0\t\n")
    with pytest.raises(ConfigError, match=r"line 2 .*photo 'granite-9'"):
        load_specimens(bad, cfg)
    bad.write_text("id\tkind\tphoto\tcentre_x_mm\tcentre_y_mm\trotation_deg\tvoronoi\n"
                   "EGBM-1\tpainting\tgranite-1\t30\t50\t0\t\n")
    with pytest.raises(ConfigError, match=r"line 2 .*kind"):
        load_specimens(bad, cfg)


def test_deep_merge_keeps_siblings():
    merged = deep_merge({"a": {"b": 1, "c": 2}}, {"a": {"c": 3}})
    assert merged == {"a": {"b": 1, "c": 3}}
