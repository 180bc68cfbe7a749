"""Grain size from grain areas: equivalent circular diameter (paper equation A1).

Used by the imaging stage on segmented grains and tested on the GrainSizeTools example data.
"""

from __future__ import annotations

import math

import numpy as np
from scipy import stats


def equivalent_diameter(areas_m2) -> np.ndarray:
    """Equivalent circular diameter D_e = sqrt(4 A / pi) [m] of areas [m^2] (equation A1)."""
    areas = np.asarray(areas_m2, dtype=float)
    if np.any(~np.isfinite(areas)) or np.any(areas < 0):
        raise ValueError("grain areas must be finite and >= 0 [m^2]")
    return np.sqrt(4.0 * areas / math.pi)


def ecd_statistics(areas_m2) -> dict:
    """Summary of the equivalent circular diameters of grains, with a lognormal fit.

    Parameters
    ----------
    areas_m2 : (N,) array_like
        Grain section areas [m^2], N >= 2, all > 0.

    Returns
    -------
    dict
        ``n``; ``mean_m``, ``geometric_mean_m``, ``median_m``, ``sd_m`` (ddof=1), ``iqr_m``,
        ``area_weighted_mean_m`` [m]; ``lognormal``: ``mu`` and ``sigma`` of ln(D_e / 1 m)
        (MLE, location 0, scipy.stats.lognorm), ``msd`` = exp(sigma) (multiplicative SD), and
        ``mu_ln_um`` = mu + ln(1e6) for comparison with tables in micrometres.
    """
    diameters = equivalent_diameter(np.ravel(areas_m2))
    if diameters.size < 2 or np.any(diameters <= 0):
        raise ValueError("ecd_statistics needs at least 2 grains with positive area")
    shape, _, scale = stats.lognorm.fit(diameters, floc=0.0)
    q1, median, q3 = np.percentile(diameters, [25, 50, 75])
    areas = np.ravel(np.asarray(areas_m2, dtype=float))
    return {
        "n": int(diameters.size),
        "mean_m": float(diameters.mean()),
        "geometric_mean_m": float(stats.gmean(diameters)),
        "median_m": float(median),
        "sd_m": float(diameters.std(ddof=1)),
        "iqr_m": float(q3 - q1),
        "area_weighted_mean_m": float(np.sum(areas * diameters) / np.sum(areas)),
        "lognormal": {"mu": float(math.log(scale)), "sigma": float(shape),
                      "msd": float(math.exp(shape)),
                      "mu_ln_um": float(math.log(scale) + math.log(1e6))},
    }
