"""Stand-in photos: determinism, composition, histogram valleys, segmentability, microstructure."""

from __future__ import annotations

import time

import numpy as np
import pytest
from scipy.ndimage import gaussian_filter1d
from skimage.measure import regionprops

from egbm.minerals import BIOTITE, KFELDSPAR, PLAGIOCLASE, QUARTZ
from egbm.synth import (
    DEFAULT_COMPOSITIONS,
    TABLE1_THRESHOLDS,
    composition_of,
    generate_photo,
    load_truth,
    make_photo,
    truth_paths,
)
from egbm.synth.validation import photo_lab, segmentation_accuracy


@pytest.fixture(scope="module")
def full_photo():
    t0 = time.perf_counter()
    photo = make_photo(specimen=2, seed=3)
    print(f"\nfull-size photo (2400 px) generated in {time.perf_counter() - t0:.1f} s")
    return photo


@pytest.fixture(scope="module")
def small_photos():
    out = {}
    for spec in TABLE1_THRESHOLDS:
        t0 = time.perf_counter()
        out[spec] = make_photo(specimen=spec, seed=11, size_px=900)
        print(f"\nphoto {spec} (900 px) in {time.perf_counter() - t0:.1f} s")
    return out


def _valley(values, threshold, half_window=8.0):
    """Location of the smoothed-histogram minimum near ``threshold``, and the density at the
    threshold relative to the lower of the peaks on either side."""
    edges = np.arange(threshold - 30, threshold + 30.01, 0.5)
    hist, _ = np.histogram(values, bins=edges)
    smooth = gaussian_filter1d(hist.astype(float), 2.0)
    centres = 0.5 * (edges[:-1] + edges[1:])
    near = np.abs(centres - threshold) <= half_window
    valley_at = centres[near][np.argmin(smooth[near])]
    at = smooth[np.argmin(np.abs(centres - threshold))]
    left = smooth[centres < threshold].max()
    right = smooth[centres > threshold].max()
    return valley_at, at / min(left, right)


def test_same_seed_same_bytes_and_other_seed_differs(tmp_path):
    paths_a = generate_photo(out=tmp_path / "a" / "p.png", specimen=1, seed=5, size_px=320)
    paths_b = generate_photo(out=tmp_path / "b" / "p.png", specimen=1, seed=5, size_px=320)
    paths_c = generate_photo(out=tmp_path / "c" / "p.png", specimen=1, seed=6, size_px=320)
    for key in ("photo", "truth", "labels_png", "meta"):
        assert paths_a[key].read_bytes() == paths_b[key].read_bytes(), key
    assert paths_a["photo"].read_bytes() != paths_c["photo"].read_bytes()


def test_truth_files_beside_photo(tmp_path):
    import cv2

    paths = generate_photo(out=tmp_path / "specimen_3.png", specimen=3, seed=1, size_px=256)
    assert paths == {"photo": tmp_path / "specimen_3.png", **truth_paths(tmp_path / "specimen_3.png")}
    truth = load_truth(paths["photo"])
    rgb = cv2.imread(str(paths["photo"]), cv2.IMREAD_UNCHANGED)
    assert rgb.shape == (256, 256, 3) and rgb.dtype == np.uint8
    assert truth["labels"].dtype == np.uint8 and truth["grains"].dtype == np.int32
    assert set(np.unique(truth["labels"])) <= {1, 2, 3, 4}
    assert truth["pixel_size_m"] == pytest.approx(5e-5)
    png_labels = cv2.imread(str(paths["labels_png"]), cv2.IMREAD_UNCHANGED)
    np.testing.assert_array_equal(png_labels, truth["labels"])
    # each grain carries exactly one mineral
    g, lab = truth["grains"].ravel(), truth["labels"].ravel()
    per_grain = np.zeros(g.max() + 1, dtype=np.int64)
    per_grain[g] = lab
    np.testing.assert_array_equal(per_grain[g], lab)
    assert truth["params"]["thresholds_lab"] == [27.0, 58.0, 12.0]


@pytest.mark.parametrize("spec", sorted(TABLE1_THRESHOLDS))
def test_composition_within_one_point(small_photos, spec):
    got = composition_of(small_photos[spec].labels)
    for mineral, target in DEFAULT_COMPOSITIONS[spec].items():
        assert abs(got[mineral] - target) <= 0.01, (mineral, got[mineral], target)


def test_full_size_composition_and_custom_target(full_photo):
    got = composition_of(full_photo.labels)
    for mineral, target in DEFAULT_COMPOSITIONS[2].items():
        assert abs(got[mineral] - target) <= 0.01
    comp = {"quartz": 0.65, "kfeldspar": 0.18, "plagioclase": 0.11, "biotite": 0.06}
    other = make_photo(specimen=1, seed=2, size_px=700, composition=comp)
    got = composition_of(other.labels)
    for mineral, target in comp.items():
        assert abs(got[mineral] - target) <= 0.01


@pytest.mark.parametrize("spec", sorted(TABLE1_THRESHOLDS))
def test_thresholds_sit_in_histogram_valleys(small_photos, spec):
    lab = photo_lab(small_photos[spec].rgb)
    l1, l2, bthr = TABLE1_THRESHOLDS[spec]
    for values, thr in ((lab[..., 0], l1), (lab[..., 0], l2), (lab[..., 2], bthr)):
        where, depth = _valley(values.ravel(), thr)
        print(f"specimen {spec}: threshold {thr}, valley at {where}, depth ratio {depth:.2f}")
        assert abs(where - thr) <= 1.5
        assert depth <= 0.5


def test_thresholding_needs_the_median_filter(full_photo):
    t0 = time.perf_counter()
    acc = segmentation_accuracy(full_photo.rgb, full_photo.labels, TABLE1_THRESHOLDS[2], radius=5)
    print(f"\nspecimen 2 accuracy: {acc} ({time.perf_counter() - t0:.1f} s)")
    assert 0.85 <= acc["raw"] <= 0.96
    assert acc["majority"] >= 0.97
    assert acc["median_channels"] >= 0.97
    assert acc["majority"] - acc["raw"] >= 0.02


def test_grain_sizes_and_shapes_by_mineral(full_photo):
    props = regionprops(full_photo.grains)
    mineral = full_photo.labels
    size = {c: [] for c in (QUARTZ, KFELDSPAR, PLAGIOCLASE, BIOTITE)}
    elong = {c: [] for c in size}
    solidity = []
    for p in props:
        code = int(mineral[tuple(p.coords[0])])
        ecd_mm = 2 * np.sqrt(p.area / np.pi) * full_photo.pixel_size_m * 1e3
        size[code].append(ecd_mm)
        if p.axis_minor_length > 0:
            elong[code].append(p.axis_major_length / p.axis_minor_length)
        solidity.append(p.solidity)
    med = {c: np.median(v) for c, v in size.items()}
    print("\nmedian ECD (mm):", med, "median aspect:", {c: np.median(v) for c, v in elong.items()})
    assert med[KFELDSPAR] > med[PLAGIOCLASE] and med[KFELDSPAR] > med[QUARTZ]
    assert med[BIOTITE] < min(med[QUARTZ], med[PLAGIOCLASE])
    assert 2.0 <= med[QUARTZ] <= 6.0  # grains of several mm
    assert np.median(elong[BIOTITE]) > np.median(elong[QUARTZ]) + 0.3
    assert np.median(solidity) < 0.95  # irregular outlines, not convex Voronoi cells
    assert np.mean(np.asarray(solidity) < 0.85) > 0.1  # a good share clearly concave


def test_same_mineral_grains_cluster(full_photo):
    from egbm.synth.microstructure import grain_adjacency

    g = full_photo.grains
    lo, hi, length = grain_adjacency(g)
    per_grain = np.zeros(g.max() + 1, dtype=np.uint8)
    per_grain[g.ravel()] = full_photo.labels.ravel()
    same = (per_grain[lo] == per_grain[hi])
    observed = np.sum(length[same]) / np.sum(length)
    frac = np.array(list(composition_of(full_photo.labels).values()))
    random_mixing = float(np.sum(frac**2))
    print(f"\nsame-mineral boundary share {observed:.2f} vs {random_mixing:.2f} if mixed at random")
    assert observed > random_mixing + 0.1


@pytest.mark.parametrize("kwargs, match", [
    ({"specimen": 9}, "specimen"),
    ({"specimen": 1, "thresholds": (60, 50, 10)}, "thresholds"),
    ({"specimen": 1, "composition": {"quartz": 0.5, "kfeldspar": 0.5}}, "composition"),
    ({"specimen": 1, "composition": {"quartz": 0.6, "kfeldspar": 0.3, "plagioclase": 0.2,
                                     "biotite": 0.1}}, "sum to 1"),
    ({"specimen": 1, "size_px": 10}, "size_px"),
])
def test_bad_arguments_are_refused(kwargs, match):
    with pytest.raises(ValueError, match=match):
        make_photo(seed=0, **kwargs)


def test_bad_output_name_writes_nothing(tmp_path):
    photo = make_photo(specimen=1, seed=0, size_px=128)
    from egbm.synth import write_photo

    with pytest.raises(ValueError, match=".png"):
        write_photo(photo, tmp_path / "photo.jpg")
    assert list(tmp_path.iterdir()) == []
