"""Smooth random fields, made fast by drawing white noise on a coarse grid and upsampling."""

from __future__ import annotations

import cv2
import numpy as np
from scipy import ndimage


def smooth_field(rng: np.random.Generator, shape: tuple[int, int], scale_px: float) -> np.ndarray:
    """A stationary smooth random field with zero mean and unit standard deviation.

    Parameters
    ----------
    rng : numpy Generator
        Source of randomness (the only one).
    shape : (rows, cols)
        Output shape in pixels.
    scale_px : float
        Correlation length in pixels (the size of a typical blob); at least 1.

    Returns
    -------
    (rows, cols) float32 ndarray
    """
    rows, cols = shape
    scale_px = max(float(scale_px), 1.0)
    if scale_px < 3.0:
        field = ndimage.gaussian_filter(rng.standard_normal(shape).astype(np.float32), scale_px / 2)
    else:
        # coarse grid spacing of half the scale, blurred by one cell, then cubic upsampling
        step = scale_px / 2.0
        coarse = (int(np.ceil(rows / step)) + 3, int(np.ceil(cols / step)) + 3)
        white = rng.standard_normal(coarse).astype(np.float32)
        blurred = ndimage.gaussian_filter(white, 1.0, mode="wrap")
        big = cv2.resize(blurred, (int(round(coarse[1] * step)), int(round(coarse[0] * step))),
                         interpolation=cv2.INTER_CUBIC)
        off = int(round(step))
        field = big[off:off + rows, off:off + cols]
        if field.shape != (rows, cols):  # rounding at tiny sizes
            field = cv2.resize(big, (cols, rows), interpolation=cv2.INTER_CUBIC)
    field = field - field.mean()
    sd = field.std()
    return (field / sd if sd > 0 else field).astype(np.float32)
