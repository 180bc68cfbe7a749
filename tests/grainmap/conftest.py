from __future__ import annotations

import json

import pytest
from grainmap_helpers import VGBM_1

from egbm.synth.grainmap import generate_grain_map


@pytest.fixture(scope="session")
def small_map(tmp_path_factory):
    """A small stand-in grain map (16 x 11 mm, finer crystals so that each mineral has dozens)."""
    out = tmp_path_factory.mktemp("grainmap")
    laws = {"quartz": (0.8, 0.45), "kfeldspar": (1.0, 0.5), "plagioclase": (0.9, 0.45), "biotite": (0.6, 0.4)}
    paths = generate_grain_map(out_dir=out, name="S", composition_pct=VGBM_1, seed=11, laws_mm=laws,
                               width_mm=16.0, height_mm=11.0, pixel_size_mm=0.05, margin_mm=2.5, passes=30)
    paths["truth_data"] = json.loads(paths["truth"].read_text())
    return paths
