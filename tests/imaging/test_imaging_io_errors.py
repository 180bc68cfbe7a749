"""Bad input gives a clear error and leaves no partial outputs; CLI; specimen window."""

from __future__ import annotations

import argparse
import json
import math
import sys

import cv2
import numpy as np
import pytest

from egbm.imaging import check_window, model_to_photo, read_photo, segment_photo
from egbm.imaging import cli as imaging_cli
from egbm.imaging.pipeline import OUTPUT_FILES
from egbm.imaging.segment import Thresholds

T = Thresholds(28, 55, 10.5)


def main(argv):
    """``egbm segment`` through its own register(), handled like egbm.cli.main (errors -> 2), so
    these tests do not depend on the other stages' command modules."""
    parser = argparse.ArgumentParser(prog="egbm")
    imaging_cli.register(parser.add_subparsers(dest="command"))
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except (ValueError, FileNotFoundError) as exc:
        print(f"egbm {args.command}: error: {exc}", file=sys.stderr)
        return 2


@pytest.fixture()
def photo_file(tmp_path, small_photo):
    rgb = small_photo[0][:120, :150]
    path = tmp_path / "photo.png"
    cv2.imwrite(str(path), rgb[:, :, ::-1])
    return path


def _no_outputs(out):
    return not out.exists() or not any(out.iterdir())


def test_segment_writes_all_outputs(photo_file, tmp_path):
    out = tmp_path / "out"
    code = main(["segment", str(photo_file), "--pixel-size-mm", "0.05", "--thresholds", "28,55,10.5",
                 "--median-radius-px", "2", "--min-speck-px", "30", "--out", str(out)])
    assert code == 0
    names = {p.name for p in out.iterdir()}
    assert set(OUTPUT_FILES) <= names and "fig5_processing.png" in names
    assert not any(n.startswith(".") for n in names)
    labels = cv2.imread(str(out / "labels.png"), cv2.IMREAD_UNCHANGED)
    assert labels.dtype == np.uint8 and set(np.unique(labels)) <= {1, 2, 3, 4}
    npz = np.load(out / "grains.npz")
    assert npz["grains"].dtype == np.int32 and npz["grains"].shape == labels.shape
    assert float(npz["pixel_size_m"]) == pytest.approx(5e-5)
    np.testing.assert_array_equal(npz["labels"], labels)
    fabric = json.loads((out / "fabric.geojson").read_text())
    assert fabric["type"] == "FeatureCollection"
    assert len(fabric["features"]) == npz["grains"].max()
    props = fabric["features"][0]["properties"]
    assert set(props) == {"grain_id", "mineral"}
    summary = json.loads((out / "summary.json").read_text())
    assert summary["thresholds"]["configured"] == T.as_dict()
    assert summary["thresholds"]["auto"] is not None
    assert summary["provenance"]["photo_sha256"]
    assert sum(summary["composition"].values()) == pytest.approx(1.0)


def test_bad_files_give_clear_errors_and_no_outputs(tmp_path, photo_file, small_photo):
    out = tmp_path / "out"
    truncated = tmp_path / "truncated.png"
    data = photo_file.read_bytes()
    truncated.write_bytes(data[: len(data) // 2])
    garbage = tmp_path / "garbage.png"
    garbage.write_bytes(b"not an image at all")
    grey = tmp_path / "grey.png"
    cv2.imwrite(str(grey), small_photo[0][:50, :50, 0])
    grey_rgb = tmp_path / "grey_rgb.png"
    cv2.imwrite(str(grey_rgb), np.repeat(small_photo[0][:50, :50, :1], 3, axis=2))
    deep = tmp_path / "deep.png"
    cv2.imwrite(str(deep), small_photo[0][:50, :50].astype(np.uint16) * 257)
    cases = [(truncated, "truncated"), (garbage, "unreadable"), (grey, "grayscale"),
             (grey_rgb, "grayscale"), (deep, "16-bit"), (tmp_path / "missing.png", "no such file")]
    for path, words in cases:
        with pytest.raises((ValueError, FileNotFoundError), match=words) as info:
            read_photo(path)
        assert str(path) in str(info.value)
        with pytest.raises((ValueError, FileNotFoundError)):
            segment_photo(photo=path, out_dir=out, pixel_size_m=5e-5, thresholds=T)
        assert _no_outputs(out)


@pytest.mark.parametrize("pixel", [None, 0.0, -1e-5, math.nan])
def test_bad_pixel_size(photo_file, tmp_path, pixel):
    out = tmp_path / "out"
    with pytest.raises(ValueError, match="pixel size"):
        segment_photo(photo=photo_file, out_dir=out, pixel_size_m=pixel, thresholds=T)
    assert _no_outputs(out)


def test_cli_errors_exit_2(photo_file, tmp_path, capsys):
    out = tmp_path / "out"
    assert main(["segment", str(photo_file), "--pixel-size-mm", "0", "--thresholds", "28,55,10.5",
                 "--out", str(out)]) == 2
    assert "pixel-size-mm" in capsys.readouterr().err
    assert main(["segment", str(photo_file), "--pixel-size-mm", "0.05", "--thresholds", "55,28,10.5",
                 "--out", str(out)]) == 2
    assert "L_biotite_quartz < L_quartz_feldspar" in capsys.readouterr().err
    assert _no_outputs(out)


def test_failed_write_leaves_previous_outputs(photo_file, tmp_path, monkeypatch):
    out = tmp_path / "out"
    segment_photo(photo=photo_file, out_dir=out, pixel_size_m=5e-5, thresholds=T, median_radius_px=2,
                  min_speck_px=30, figures=False)
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    import egbm.imaging.pipeline as pipeline

    def broken(*args, **kwargs):
        raise OSError("disk full")

    monkeypatch.setattr(pipeline, "fabric_geojson", broken)
    with pytest.raises(OSError, match="disk full"):
        segment_photo(photo=photo_file, out_dir=out, pixel_size_m=4e-5, thresholds=T, median_radius_px=2,
                      min_speck_px=30, figures=False)
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before


def test_model_to_photo_convention():
    # t = 0: model Y up is photo y down
    assert model_to_photo(0.0, 0.01, (0.05, 0.06), 0.0) == pytest.approx((0.05, 0.05))
    assert model_to_photo(0.01, 0.0, (0.05, 0.06), 0.0) == pytest.approx((0.06, 0.06))
    # t = 90: counter-clockwise as seen in the image, model +X points up the image (-y)
    assert model_to_photo(0.01, 0.0, (0.05, 0.06), 90.0) == pytest.approx((0.05, 0.07))
    assert model_to_photo(0.0, 0.01, (0.05, 0.06), 90.0) == pytest.approx((0.06, 0.06))


def test_check_window_fits_and_errors():
    shape, s, r = (2400, 2400), 5e-5, 0.025  # 120 x 120 mm photo, 50 mm SCB
    check_window(shape, s, (0.032, 0.055), 0.0, r)
    check_window(shape, s, (0.025, 0.025), 0.0, r)  # arc touches top, flat-edge ends touch the sides
    with pytest.raises(ValueError, match="beyond the top edge"):
        check_window(shape, s, (0.060, 0.020), 0.0, r)
    with pytest.raises(ValueError, match="beyond the left edge"):
        check_window(shape, s, (0.020, 0.060), 0.0, r)
    # rotated 180 deg the arc points down: 0.1 m + 25 mm leaves the 120 mm photo
    check_window(shape, s, (0.060, 0.090), 180.0, r)
    with pytest.raises(ValueError, match="bottom edge"):
        check_window(shape, s, (0.060, 0.100), 180.0, r)
    # brute-force agreement with sampled boundary points for many rotations
    rng = np.random.default_rng(0)
    phi = np.linspace(0, np.pi, 2001)
    X = np.concatenate([r * np.cos(phi), np.linspace(-r, r, 201)])
    Y = np.concatenate([r * np.sin(phi), np.zeros(201)])
    for _ in range(200):
        centre, t = rng.uniform(0.0, 0.12, 2), rng.uniform(-360, 360)
        x, y = model_to_photo(X, Y, centre, t)
        inside = x.min() >= 0 and y.min() >= 0 and x.max() <= 0.12 and y.max() <= 0.12
        margin = min(x.min(), y.min(), 0.12 - x.max(), 0.12 - y.max())
        if abs(margin) < 1e-6:
            continue
        if inside:
            check_window(shape, s, centre, t, r)
        else:
            with pytest.raises(ValueError, match="does not fit"):
                check_window(shape, s, centre, t, r)
    with pytest.raises(ValueError, match="pixel size"):
        check_window(shape, 0.0, (0.06, 0.06), 0.0, r)
