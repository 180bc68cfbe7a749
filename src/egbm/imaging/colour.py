"""sRGB to CIE L*a*b* (D65) in floating point."""

from __future__ import annotations

import cv2
import numpy as np

# Exact sRGB decoding (IEC 61966-2-1) for every 8-bit level; OpenCV's own float sRGB path uses a
# coarser gamma approximation (errors up to ~0.3 L* in dark tones), so it only gets linear RGB.
_LEVELS = np.arange(256, dtype=np.float64) / 255.0
_SRGB_TO_LINEAR = np.where(_LEVELS <= 0.04045, _LEVELS / 12.92,
                           ((_LEVELS + 0.055) / 1.055) ** 2.4).astype(np.float32)


def srgb_to_lab(rgb: np.ndarray) -> np.ndarray:
    """Convert an 8-bit sRGB image to CIE L*a*b* (D65 white, 2 degree observer).

    Parameters
    ----------
    rgb : (H, W, 3) uint8 ndarray
        sRGB image, channels in R, G, B order.

    Returns
    -------
    lab : (H, W, 3) float32 ndarray
        L* in [0, 100], signed a* and b* (roughly -128..127); never OpenCV's 8-bit Lab scaling.
    """
    rgb = np.asarray(rgb)
    if rgb.dtype != np.uint8 or rgb.ndim != 3 or rgb.shape[2] != 3:
        raise ValueError(f"srgb_to_lab: expected an (H, W, 3) uint8 array, got {rgb.shape} {rgb.dtype}")
    linear = _SRGB_TO_LINEAR[rgb]
    return cv2.cvtColor(linear, cv2.COLOR_LRGB2Lab)
