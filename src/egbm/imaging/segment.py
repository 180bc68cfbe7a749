"""Threshold segmentation in L*a*b* (paper section 2.2) and automatic thresholds."""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import cv2
import numpy as np
from skimage.filters import threshold_multiotsu, threshold_otsu

from egbm.minerals import BIOTITE, KFELDSPAR, PLAGIOCLASE, QUARTZ


@dataclass(frozen=True)
class Thresholds:
    """The three thresholds of Table 1 (CIE L*a*b*, L* in 0-100).

    Attributes
    ----------
    L_biotite_quartz : float
        L* below this is biotite.
    L_quartz_feldspar : float
        L* from here up is feldspar (quartz in between).
    b_kfeldspar : float
        Among feldspars, b* from here up is K-feldspar, below it plagioclase.
    """

    L_biotite_quartz: float
    L_quartz_feldspar: float
    b_kfeldspar: float

    def __post_init__(self) -> None:
        for name in ("L_biotite_quartz", "L_quartz_feldspar", "b_kfeldspar"):
            value = getattr(self, name)
            if not isinstance(value, (int, float, np.floating, np.integer)) or not math.isfinite(value):
                raise ValueError(f"thresholds.{name}: {value!r}; expected a finite number")
        if not 0.0 < self.L_biotite_quartz < self.L_quartz_feldspar < 100.0:
            raise ValueError(
                f"thresholds: L_biotite_quartz={self.L_biotite_quartz}, "
                f"L_quartz_feldspar={self.L_quartz_feldspar}; expected "
                "0 < L_biotite_quartz < L_quartz_feldspar < 100 (L* scale)")
        if not -128.0 <= self.b_kfeldspar <= 128.0:
            raise ValueError(f"thresholds.b_kfeldspar: {self.b_kfeldspar}; expected -128 <= b* <= 128")

    @classmethod
    def parse(cls, text: str, *, where: str = "--thresholds") -> Thresholds:
        """Parse ``"L1,L2,B"`` (e.g. ``"28,55,10.5"``)."""
        parts = [p.strip() for p in str(text).split(",")]
        try:
            values = [float(p) for p in parts]
        except ValueError:
            values = []
        if len(values) != 3:
            raise ValueError(f"{where}: {text!r}; expected three numbers L1,L2,B such as 28,55,10.5")
        return cls(*values)

    @classmethod
    def from_mapping(cls, mapping: dict, *, where: str = "thresholds") -> Thresholds:
        """Build from a config mapping with the keys of the dataclass."""
        missing = [k for k in ("L_biotite_quartz", "L_quartz_feldspar", "b_kfeldspar") if k not in mapping]
        if missing:
            raise ValueError(f"{where}: missing {missing}; expected L_biotite_quartz, "
                             "L_quartz_feldspar, b_kfeldspar")
        return cls(float(mapping["L_biotite_quartz"]), float(mapping["L_quartz_feldspar"]),
                   float(mapping["b_kfeldspar"]))

    def as_dict(self) -> dict:
        return {k: float(v) for k, v in asdict(self).items()}


def classify(lightness: np.ndarray, b_star: np.ndarray, thresholds: Thresholds) -> np.ndarray:
    """Per-pixel mineral codes from L* and b* (paper section 2.2, no filtering).

    Parameters
    ----------
    lightness, b_star : (H, W) float ndarray
        L* (0-100) and b* channels.
    thresholds : Thresholds

    Returns
    -------
    labels : (H, W) uint8 ndarray
        Mineral codes (1 quartz, 2 K-feldspar, 3 plagioclase, 4 biotite).
    """
    return _assign(lightness < thresholds.L_biotite_quartz,
                   lightness < thresholds.L_quartz_feldspar,
                   b_star >= thresholds.b_kfeldspar)


def _assign(below_l1: np.ndarray, below_l2: np.ndarray, b_high: np.ndarray) -> np.ndarray:
    labels = np.full(below_l1.shape, QUARTZ, dtype=np.uint8)
    feldspar = ~below_l2
    labels[feldspar & b_high] = KFELDSPAR
    labels[feldspar & ~b_high] = PLAGIOCLASE
    labels[below_l1] = BIOTITE
    return labels


def _window_count(mask: np.ndarray, radius: int) -> np.ndarray:
    """Number of True pixels in the (2r+1)^2 window around each pixel, reflecting at the edges
    like ``scipy.ndimage`` mode ``"reflect"`` (edge pixel repeated)."""
    padded = np.pad(mask.astype(np.float32), radius, mode="symmetric")
    k = 2 * radius + 1
    summed = cv2.boxFilter(padded, cv2.CV_32F, (k, k), normalize=False, borderType=cv2.BORDER_CONSTANT)
    return summed[radius:-radius, radius:-radius]


def median_classify(lightness: np.ndarray, b_star: np.ndarray, thresholds: Thresholds,
                    radius_px: int) -> np.ndarray:
    """Classify the median-filtered L* and b* channels (kernel ``2 r + 1`` square).

    The median of a window lies below a threshold exactly when more than half of the window
    lies below it, so thresholding the median-filtered channel equals a majority vote of the
    thresholded pixels. That makes the filter exact and fast (three box sums) for any radius.

    Parameters
    ----------
    lightness, b_star : (H, W) float ndarray
    thresholds : Thresholds
    radius_px : int
        Filter radius r in pixels (0: no filter).

    Returns
    -------
    labels : (H, W) uint8 ndarray
        Same as ``classify(median(L*), median(b*))`` with scipy's ``median_filter`` of size 2r+1,
        mode ``"reflect"``.
    """
    radius_px = int(radius_px)
    if radius_px < 0:
        raise ValueError(f"median radius: {radius_px}; expected an integer >= 0 (px)")
    if radius_px == 0:
        return classify(lightness, b_star, thresholds)
    majority = ((2 * radius_px + 1) ** 2 + 1) // 2
    return _assign(_window_count(lightness < thresholds.L_biotite_quartz, radius_px) >= majority,
                   _window_count(lightness < thresholds.L_quartz_feldspar, radius_px) >= majority,
                   _window_count(b_star >= thresholds.b_kfeldspar, radius_px) >= majority)


def _gaussian_crossings(centres, weights, n_components, init_edges, *, iterations=300):
    """Fit a 1-D Gaussian mixture to a histogram by EM; return thresholds where adjacent
    weighted densities cross (the Bayes decision boundaries), or None if the fit degenerates."""
    bin_width = centres[1] - centres[0]
    bounds = np.concatenate(([-np.inf], np.sort(init_edges), [np.inf]))
    means, sds, priors = [], [], []
    for lo, hi in zip(bounds[:-1], bounds[1:], strict=True):
        sel = (centres >= lo) & (centres < hi)
        w = weights[sel]
        if w.sum() <= 0:
            return None
        m = np.average(centres[sel], weights=w)
        means.append(m)
        sds.append(max(math.sqrt(np.average((centres[sel] - m) ** 2, weights=w)), bin_width))
        priors.append(w.sum())
    means, sds, priors = np.array(means), np.array(sds), np.array(priors) / np.sum(priors)
    floor = bin_width
    for _ in range(iterations):
        logp = (np.log(priors)[:, None] - np.log(sds)[:, None]
                - 0.5 * ((centres[None, :] - means[:, None]) / sds[:, None]) ** 2)
        logp -= logp.max(axis=0, keepdims=True)
        resp = np.exp(logp)
        resp /= resp.sum(axis=0, keepdims=True)
        nk = resp @ weights
        if np.any(nk <= 1e-9):
            return None
        new_means = (resp @ (weights * centres)) / nk
        new_sds = np.sqrt((resp * (centres[None, :] - new_means[:, None]) ** 2) @ weights / nk)
        new_sds = np.maximum(new_sds, floor)
        converged = np.allclose(new_means, means, atol=1e-4) and np.allclose(new_sds, sds, atol=1e-4)
        means, sds, priors = new_means, new_sds, nk / nk.sum()
        if converged:
            break
    order = np.argsort(means)
    means, sds, priors = means[order], sds[order], priors[order]
    grid = np.linspace(centres[0], centres[-1], 20001)
    logd = (np.log(priors)[:, None] - np.log(sds)[:, None]
            - 0.5 * ((grid[None, :] - means[:, None]) / sds[:, None]) ** 2)
    cuts = []
    for k in range(n_components - 1):
        inside = (grid > means[k]) & (grid < means[k + 1])
        diff = logd[k, inside] - logd[k + 1, inside]
        change = np.nonzero((diff[:-1] > 0) & (diff[1:] <= 0))[0]
        if change.size == 0:
            return None
        cuts.append(float(grid[inside][change[0] + 1]))
    return cuts


def auto_thresholds(lightness: np.ndarray, b_star: np.ndarray, *, bins: int = 400) -> dict:
    """Automatic thresholds: a Gaussian mixture per channel, initialised by (multi-)Otsu.

    L* gets three components (biotite, quartz, feldspars) and its two Bayes boundaries; b* of the
    pixels above the feldspar threshold gets two (plagioclase, K-feldspar). Where a mixture does
    not converge to separated components the Otsu value is used instead; ``method`` says which.

    Parameters
    ----------
    lightness, b_star : (H, W) float ndarray
    bins : int
        Histogram bins over each channel's range.

    Returns
    -------
    dict
        ``thresholds`` (a :class:`Thresholds`), ``otsu`` (the Otsu values, dict) and ``method``
        (dict channel -> "gaussian-mixture" | "otsu").
    """
    L = np.asarray(lightness, dtype=np.float64).ravel()
    hist, edges = np.histogram(L, bins=bins, range=(0.0, 100.0))
    centres = 0.5 * (edges[:-1] + edges[1:])
    otsu_l = threshold_multiotsu(hist=(hist, centres), classes=3)
    cuts_l = _gaussian_crossings(centres, hist.astype(np.float64), 3, otsu_l)
    method = {}
    if cuts_l is None or not 0 < cuts_l[0] < cuts_l[1] < 100:
        cuts_l, method["L"] = [float(v) for v in otsu_l], "otsu"
    else:
        method["L"] = "gaussian-mixture"
    feldspar_b = np.asarray(b_star, dtype=np.float64).ravel()[L >= cuts_l[1]]
    if feldspar_b.size < 10:
        raise ValueError("auto thresholds: fewer than 10 pixels above the automatic feldspar L* "
                         "threshold; expected a photo with feldspars (pass --thresholds)")
    lo, hi = np.percentile(feldspar_b, [0.1, 99.9])
    if hi - lo < 1e-6:
        hi = lo + 1.0
    hist_b, edges_b = np.histogram(feldspar_b, bins=bins, range=(lo, hi))
    centres_b = 0.5 * (edges_b[:-1] + edges_b[1:])
    otsu_b = float(threshold_otsu(hist=(hist_b, centres_b)))
    cut_b = _gaussian_crossings(centres_b, hist_b.astype(np.float64), 2, [otsu_b])
    if cut_b is None:
        cut_b, method["b"] = [otsu_b], "otsu"
    else:
        method["b"] = "gaussian-mixture"
    thresholds = Thresholds(round(cuts_l[0], 2), round(cuts_l[1], 2), round(cut_b[0], 2))
    otsu = {"L_biotite_quartz": float(otsu_l[0]), "L_quartz_feldspar": float(otsu_l[1]),
            "b_kfeldspar": otsu_b}
    return {"thresholds": thresholds, "otsu": otsu, "method": method}
