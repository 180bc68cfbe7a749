"""CIE L*a*b* (D65, 2 degree observer) to sRGB in floating point, done by hand to stay float32."""

from __future__ import annotations

import numpy as np

#: D65 reference white (the one skimage and the imaging stage use)
WHITE_D65 = (0.95047, 1.0, 1.08883)
_XYZ_TO_LINEAR_SRGB = np.array([[3.2404542, -1.5371385, -0.4985314],
                                [-0.9692660, 1.8760108, 0.0415560],
                                [0.0556434, -0.2040259, 1.0572252]], dtype=np.float32)
_DELTA = 6.0 / 29.0


def _f_inverse(t: np.ndarray) -> np.ndarray:
    return np.where(t > _DELTA, t * t * t, 3 * _DELTA * _DELTA * (t - 4.0 / 29.0))


def lab_to_linear_rgb(lab: np.ndarray) -> np.ndarray:
    """(..., 3) L*a*b* (L* 0-100) to linear-light sRGB primaries, unclipped, float32."""
    lab = np.asarray(lab, dtype=np.float32)
    fy = (lab[..., 0] + 16.0) / 116.0
    fx = fy + lab[..., 1] / 500.0
    fz = fy - lab[..., 2] / 200.0
    xyz = np.stack([WHITE_D65[0] * _f_inverse(fx), WHITE_D65[1] * _f_inverse(fy),
                    WHITE_D65[2] * _f_inverse(fz)], axis=-1).astype(np.float32)
    return xyz @ _XYZ_TO_LINEAR_SRGB.T


def linear_to_srgb(linear: np.ndarray) -> np.ndarray:
    """Linear-light values (clipped to [0, 1]) to gamma-encoded sRGB in [0, 1], float32."""
    c = np.clip(linear, 0.0, 1.0).astype(np.float32)
    return np.where(c > 0.0031308, 1.055 * np.power(c, 1 / 2.4) - 0.055, 12.92 * c).astype(np.float32)
