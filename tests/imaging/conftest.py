"""Small synthetic photographs with known minerals, for the imaging tests."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial import cKDTree
from skimage.color import lab2rgb
from skimage.measure import label as connected_components

from egbm.minerals import BIOTITE, KFELDSPAR, PLAGIOCLASE, QUARTZ

#: mineral -> (L*, a*, b*) inside the classes of thresholds 28, 55, 10.5
MINERAL_LAB = {BIOTITE: (15.0, 1.0, 3.0), QUARTZ: (42.0, 0.0, 2.0), PLAGIOCLASE: (74.0, 1.0, 4.0),
               KFELDSPAR: (70.0, 12.0, 18.0)}
THRESHOLDS = (28.0, 55.0, 10.5)


def make_photo(shape=(240, 300), n_seeds=60, seed=0, noise_rgb=10.0, n_specks=40, speck_px=2):
    """A noisy RGB 'photo' of a random Voronoi grain map.

    Returns (rgb uint8, truth labels uint8, truth grains int32 (4-connected regions of one mineral)).
    """
    rng = np.random.default_rng(seed)
    h, w = shape
    pts = rng.uniform([0, 0], [h, w], size=(n_seeds, 2))
    minerals = rng.choice([QUARTZ, KFELDSPAR, PLAGIOCLASE, BIOTITE], size=n_seeds, p=[0.4, 0.25, 0.2, 0.15])
    rows, cols = np.indices(shape)
    _, owner = cKDTree(pts).query(np.stack([rows.ravel() + 0.5, cols.ravel() + 0.5], -1))
    labels = minerals[owner].reshape(shape).astype(np.uint8)
    lab = np.zeros(shape + (3,))
    for code, value in MINERAL_LAB.items():
        lab[labels == code] = value
    # per-grain colour variation, smaller than the class margins
    jitter = rng.normal(0, 1.5, size=(n_seeds, 3))
    lab += jitter[owner].reshape(shape + (3,))
    rgb = lab2rgb(lab) * 255.0
    rgb += rng.normal(0, noise_rgb, size=rgb.shape)
    for _ in range(n_specks):  # stray dark and bright dots
        r, c = rng.integers(0, h - speck_px), rng.integers(0, w - speck_px)
        rgb[r:r + speck_px, c:c + speck_px] = 10.0 if rng.random() < 0.5 else 250.0
    rgb = np.clip(np.round(rgb), 0, 255).astype(np.uint8)
    grains = connected_components(labels, connectivity=1, background=0).astype(np.int32)
    return rgb, labels, grains


@pytest.fixture(scope="session")
def small_photo():
    return make_photo()
