"""The stages' config slices: one frozen SI type each, config values over the types' defaults,
command-line flags over both; no copy of a default outside the type."""

from __future__ import annotations

import argparse
import dataclasses
from pathlib import Path

import pytest
import yaml

from egbm.config import load_config
from egbm.settings import (
    CalibrationSettings,
    ClaimsSettings,
    ClassificationSettings,
    DfnSettings,
    FidelitySettings,
    ImagingSettings,
    ParticleSettings,
    PhotoSettings,
    RunSettings,
    ScbGeometry,
    ThinsectionSettings,
    UcsSettings,
    VoronoiSettings,
    bootstrap_seed,
)

ROOT = Path(__file__).resolve().parents[1]
CONFIG = ROOT / "config" / "config.yaml"
SLICES = (ImagingSettings, ThinsectionSettings, ParticleSettings, ScbGeometry, DfnSettings,
          VoronoiSettings, ClassificationSettings, ClaimsSettings, CalibrationSettings,
          UcsSettings, FidelitySettings)


def test_the_study_config_converts_to_si_slices():
    cfg = load_config(CONFIG)
    imaging = ImagingSettings.from_config(cfg)
    assert imaging.median_radius_px == cfg["imaging"]["median_radius_px"]
    assert imaging.min_speck_area_px == cfg["imaging"]["min_speck_area_px"]
    ts = ThinsectionSettings.from_config(cfg)
    assert (ts.traces_format, ts.bootstrap_samples) == (cfg["thinsection"]["traces_format"],
                                                         cfg["thinsection"]["bootstrap_samples"])
    dfn = DfnSettings.from_config(cfg)
    assert dfn.weakening_factor == cfg["dfn"]["weakening_factor"]
    assert dfn.minerals == tuple(cfg["dfn"]["minerals"])
    cls = ClassificationSettings.from_config(cfg)
    assert cls.lab_k_ic == cfg["classification"]["k_ic_lab_mpa_sqrt_m"] * 1e6
    assert cls.bootstrap_samples == cfg["classification"]["bootstrap_samples"]
    claims = ClaimsSettings.from_config(cfg)
    assert claims.fracture_zone_half_width == cfg["claims"]["fracture_zone_half_width_mm"] * 1e-3
    name = sorted(cfg["photos"])[0]
    photo = PhotoSettings.from_config(cfg, name)
    assert photo.pixel_size == cfg["photos"][name]["pixel_size_mm"] * 1e-3
    assert photo.thresholds[1] == cfg["photos"][name]["thresholds"]["L_quartz_feldspar"]
    assert bootstrap_seed(cfg) == cfg["seeds"]["bootstrap"]
    scb = ScbGeometry.from_config(cfg)
    assert scb.span == cfg["scb"]["span_mm"] * 1e-3 and scb.thickness == cfg["scb"]["thickness_m"]
    assert ParticleSettings.from_config(cfg).r_min == cfg["particles"]["r_min_mm"] * 1e-3
    cal = CalibrationSettings.from_config(cfg)
    assert cal.k_ic_target == cfg["calibration"]["k_ic_target_mpa_sqrt_m"] * 1e6
    assert cal.tolerance == cfg["calibration"]["tolerance"]
    assert FidelitySettings.from_config(cfg).specimens == tuple(cfg["fidelity"]["specimens"])
    with pytest.raises(dataclasses.FrozenInstanceError):
        cls.cutoff_rule = "median"


@pytest.mark.parametrize("kind", SLICES, ids=lambda k: k.__name__)
def test_an_empty_config_gives_the_types_defaults(kind):
    assert kind.from_config({}) == kind()
    assert kind.from_config({kind.SECTION: {}}) == kind()


def test_the_ucs_run_takes_the_ucs_section():
    run = RunSettings.for_ucs({"ucs": {"rate_m_s": 0.1, "max_displacement_mm": 2.0},
                               "loading": {"stop_post_peak_fraction": 0.5}})
    assert (run.rate, run.max_disp, run.stop_fraction) == (0.1, 2e-3, 0.5)
    bare = RunSettings.for_ucs({})
    ucs = UcsSettings()
    assert (bare.rate, bare.ramp_transits, bare.max_disp, bare.min_cracks) == (
        ucs.rate, ucs.ramp_transits, ucs.max_disp, ucs.min_cracks)


def test_an_unknown_photo_names_the_key():
    with pytest.raises(KeyError, match="photos.nope"):
        PhotoSettings.from_config({"photos": {"a": {}}}, "nope")


def _parse(register, argv):
    parser = argparse.ArgumentParser()
    register(parser.add_subparsers())
    return parser.parse_args(argv)


def test_classify_takes_the_config_and_flags_override(tmp_path):
    from egbm.analysis.cli import classification_settings, register

    cfg = load_config(CONFIG)
    cfg["classification"].update(bootstrap_samples=123, sensitivity=0.2)
    cfg["seeds"]["bootstrap"] = 77
    path = tmp_path / "c.yaml"
    path.write_text(yaml.safe_dump(cfg))
    args = _parse(register, ["analyse", "classify", "--runs", "x", "--out", "y",
                             "--config", str(path)])
    settings, seed = classification_settings(args)
    assert (settings.bootstrap_samples, settings.sensitivity, seed) == (123, 0.2, 77)
    args = _parse(register, ["analyse", "classify", "--runs", "x", "--out", "y", "--config",
                             str(path), "--bootstrap", "5", "--k-cut", "0.9", "--cit-cut", "0.4"])
    settings, _ = classification_settings(args)
    assert (settings.bootstrap_samples, settings.cutoff_rule, settings.k_norm_cutoff,
            settings.cit_cutoff) == (5, "fixed", 0.9, 0.4)
    bare = _parse(register, ["analyse", "classify", "--runs", "x", "--out", "y"])
    assert classification_settings(bare) == (ClassificationSettings(), 0)


def test_segment_reads_its_photo_from_the_config(tmp_path):
    from egbm.imaging.cli import _settings, register

    cfg = load_config(CONFIG)
    name = sorted(cfg["photos"])[0]
    cfg["imaging"]["median_radius_px"] = 3
    path = tmp_path / "c.yaml"
    path.write_text(yaml.safe_dump(cfg))
    args = _parse(register, ["segment", "p.png", "--config", str(path), "--photo-name", name,
                             "--out", "o"])
    settings, pixel, thresholds = _settings(args)
    assert settings.median_radius_px == 3
    assert pixel == cfg["photos"][name]["pixel_size_mm"] * 1e-3
    assert thresholds.L_biotite_quartz == cfg["photos"][name]["thresholds"]["L_biotite_quartz"]
    args = _parse(register, ["segment", "p.png", "--pixel-size-mm", "0.1", "--auto",
                             "--out", "o"])
    settings, pixel, thresholds = _settings(args)
    assert (settings, pixel, thresholds) == (ImagingSettings(), pytest.approx(1e-4), None)
    args = _parse(register, ["segment", "p.png", "--pixel-size-mm", "0.1", "--out", "o"])
    with pytest.raises(ValueError, match="--thresholds"):
        _settings(args)


def test_the_schema_holds_no_defaults():
    """Defaults live in the settings types (and RunSettings); a schema default would be a
    second copy that jsonschema does not even apply."""
    schema = (ROOT / "workflow" / "schemas" / "config.schema.yaml").read_text()
    assert not [line for line in schema.splitlines() if line.strip().startswith("default:")
                or ", default:" in line]
