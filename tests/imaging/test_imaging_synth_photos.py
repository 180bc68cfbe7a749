"""The pipeline against the ground truth of the stand-in photographs (egbm.synth)."""

from __future__ import annotations

import numpy as np
import pytest

from egbm.imaging import Thresholds, check_coverage, process_photo
from egbm.minerals import NAMES

synth = pytest.importorskip("egbm.synth")

#: reduced photos (60 mm at the study's 0.05 mm/px) keep the suite fast; grain sizes are unchanged
SIZE_PX = 1200
MIN_SPECK_PX = 400  # config/config.yaml imaging.min_speck_area_px


@pytest.fixture(scope="module", params=[1, 2, 3, 4], ids=lambda s: f"specimen{s}")
def segmented(request):
    spec = request.param
    photo = synth.make_photo(specimen=spec, seed=100 + spec, size_px=SIZE_PX)
    result = process_photo(photo.rgb, pixel_size_m=photo.pixel_size_m,
                           thresholds=Thresholds(*synth.TABLE1_THRESHOLDS[spec]),
                           median_radius_px=5, min_speck_px=MIN_SPECK_PX, simplify_px=1.5)
    return photo, result


def test_pixel_accuracy_at_least_97_percent(segmented):
    photo, result = segmented
    accuracy = np.mean(result.labels == photo.labels)
    raw = np.mean(result.segmented == photo.labels)
    print(f"accuracy enhanced {accuracy:.4f}, raw thresholding {raw:.4f}")
    assert accuracy >= 0.97
    assert accuracy > raw


def test_area_fractions_within_one_point(segmented):
    photo, result = segmented
    for code, name in NAMES.items():
        truth = np.mean(photo.labels == code)
        assert abs(result.summary["composition"][name] - truth) < 0.01, name


def test_grain_count_within_ten_percent(segmented):
    """Truth: connected regions of one mineral (what colour segmentation can separate) that are
    at least as large as the speck size the pipeline removes by design."""
    photo, result = segmented
    areas = np.bincount(photo.regions.ravel())[1:]
    truth = int(np.sum(areas >= MIN_SPECK_PX))
    found = int(result.grains.max())
    print(f"grains {found}, truth regions >= speck {truth}, all truth regions {areas.size}")
    assert abs(found - truth) <= 0.10 * truth


def test_fabric_is_valid_coverage(segmented):
    _, result = segmented
    check_coverage(result.polygons, result.labels.shape)
    assert result.summary["fabric"]["n_vertices"] < result.summary["fabric"]["n_vertices_exact"]
