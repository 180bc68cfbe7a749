"""Shared helpers of the specimen tests (synthetic grain rasters, stats)."""


from __future__ import annotations

import numpy as np

PIXEL = 1e-4  # m
H, W = 600, 700  # px: a 70 mm x 60 mm photo
CELL_W, CELL_H = 100, 200  # px: rectangular grains
QUARTZ_PATTERN = np.array([1, 2, 1, 3, 4, 1, 2])  # mineral of each grain column


def synthetic_photo():
    """Rectangular grains (10 mm x 20 mm) on a 0.1 mm grid with straight boundaries."""
    rows, cols = np.arange(H), np.arange(W)
    gcol = cols[None, :] // CELL_W
    grow = rows[:, None] // CELL_H
    grains = (gcol + 10 * grow).astype(np.int32)
    labels = QUARTZ_PATTERN[(gcol + grow) % QUARTZ_PATTERN.size].astype(np.uint8)
    labels = np.broadcast_to(labels, (H, W)).copy()
    segs = [[c, 0, c, H] for c in range(CELL_W, W, CELL_W)] + [[0, r, W, r] for r in range(CELL_H, H, CELL_H)]
    return {"grains": grains, "labels": labels, "pixel_size_m": PIXEL}, np.asarray(segs, float)


def stats_dict(p21_per_mm=1.2):
    return {"minerals": {
        "quartz": {"p21_per_mm": p21_per_mm,
                   "length": {"lognormal": {"mu": float(np.log(0.6e-3)), "sigma": 0.5}},
                   "orientation": {"normal": {"mu_deg": 96.37, "sigma_deg": 41.87}, "circular_mean_deg": 96.0}},
        "kfeldspar": {"p21_per_mm": 0.5,
                      "length": {"lognormal": {"mu": float(np.log(0.5e-3)), "sigma": 0.4}},
                      "orientation": {"normal": {"mu_deg": 20.0, "sigma_deg": 30.0}}},
    }}


