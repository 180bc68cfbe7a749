"""The imaging stage's grain raster, ``grains.npz``: per pixel a grain id (int32, -1 for none)
and a mineral label (0 unclassified, egbm.minerals codes), the pixel size [m] and per grain its
mineral code. Numpy only."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from egbm.io import atomic_path

GRAIN_RASTER_KEYS = ("grains", "labels", "pixel_size_m")


def write_grains_npz(path: str | os.PathLike, *, grains, labels, pixel_size_m: float,
                     grain_mineral) -> Path:
    """Write a grain raster atomically (compressed NPZ)."""
    path = Path(path)
    with atomic_path(path, suffix=".npz") as tmp:
        with open(tmp, "wb") as fh:
            np.savez_compressed(fh, grains=np.asarray(grains).astype(np.int32),
                                labels=np.asarray(labels).astype(np.uint8),
                                pixel_size_m=np.float64(pixel_size_m),
                                grain_mineral=np.asarray(grain_mineral))
    return path


def read_grains_npz(path: str | os.PathLike) -> dict:
    """``grains`` (int32), ``labels`` (int8) and ``pixel_size_m`` [m] of a grain raster, and its
    ``source``. Raises FileNotFoundError or ValueError naming the file and the field."""
    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"{path}: grain raster not found")
    try:
        with np.load(path, allow_pickle=False) as z:
            for key in GRAIN_RASTER_KEYS:
                if key not in z:
                    raise ValueError(f"{path}: missing array {key!r}; expected "
                                     f"{', '.join(GRAIN_RASTER_KEYS)}")
            grains = z["grains"].astype(np.int32)
            labels = z["labels"].astype(np.int8)
            pixel_size = float(z["pixel_size_m"])
    except OSError as exc:
        raise ValueError(f"{path}: not a readable NPZ grain raster ({exc})") from None
    if grains.shape != labels.shape or grains.ndim != 2:
        raise ValueError(f"{path}: 'grains' {grains.shape} and 'labels' {labels.shape} must be "
                         "equal 2-D shapes")
    if not pixel_size > 0:
        raise ValueError(f"{path}: pixel_size_m must be > 0, got {pixel_size}")
    return {"grains": grains, "labels": labels, "pixel_size_m": pixel_size, "source": str(path)}
