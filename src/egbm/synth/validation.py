"""Reference checks of the stand-in photos: plain Table 1 thresholding against the truth.

This is not the imaging stage; it is the yardstick the stand-ins are tuned and tested with.
"""

from __future__ import annotations

import cv2
import numpy as np
from skimage.color import rgb2lab

from egbm.minerals import BIOTITE, KFELDSPAR, PLAGIOCLASE, QUARTZ


def photo_lab(rgb: np.ndarray) -> np.ndarray:
    """(rows, cols, 3) uint8 sRGB to float CIE L*a*b* (D65)."""
    return rgb2lab(rgb.astype(np.float32) / 255.0).astype(np.float32)


def threshold_labels(lab: np.ndarray, thresholds: tuple[float, float, float]) -> np.ndarray:
    """The paper's rule: L* < L1 biotite, L* < L2 quartz, else b* > B K-feldspar, else plagioclase."""
    l1, l2, bthr = thresholds
    lum, bb = lab[..., 0], lab[..., 2]
    out = np.full(lum.shape, PLAGIOCLASE, dtype=np.uint8)
    out[bb > bthr] = KFELDSPAR
    out[lum < l2] = QUARTZ
    out[lum < l1] = BIOTITE
    return out


def majority_filter(labels: np.ndarray, radius: int) -> np.ndarray:
    """Most frequent label in a (2r+1)^2 square window (the categorical analogue of a median)."""
    k = 2 * radius + 1
    codes = (QUARTZ, KFELDSPAR, PLAGIOCLASE, BIOTITE)
    counts = np.stack([cv2.boxFilter((labels == c).astype(np.float32), -1, (k, k), normalize=False,
                                     borderType=cv2.BORDER_REFLECT) for c in codes])
    return np.asarray(codes, dtype=np.uint8)[np.argmax(counts, axis=0)]


def median_channels(lab: np.ndarray, radius: int) -> np.ndarray:
    """Median-filter L* and b* (quantised to 0.5 units) in a (2r+1)^2 window before thresholding."""
    k = 2 * radius + 1
    out = lab.copy()
    lum = np.clip(np.rint(lab[..., 0] * 2.5), 0, 255).astype(np.uint8)
    bq = np.clip(np.rint(lab[..., 2] * 2.0 + 128), 0, 255).astype(np.uint8)
    out[..., 0] = cv2.medianBlur(lum, k).astype(np.float32) / 2.5
    out[..., 2] = (cv2.medianBlur(bq, k).astype(np.float32) - 128) / 2.0
    return out


def segmentation_accuracy(rgb: np.ndarray, truth: np.ndarray,
                          thresholds: tuple[float, float, float], radius: int = 5) -> dict:
    """Pixel accuracy of plain thresholding, of a label majority filter, and of channel medians."""
    lab = photo_lab(rgb)
    raw = threshold_labels(lab, thresholds)
    return {
        "raw": float(np.mean(raw == truth)),
        "majority": float(np.mean(majority_filter(raw, radius) == truth)),
        "median_channels": float(np.mean(threshold_labels(median_channels(lab, radius),
                                                          thresholds) == truth)),
    }
