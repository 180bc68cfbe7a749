"""Statistics of axial orientations (trace directions on [0, 180) degrees).

A trace at 179 degrees and one at 1 degree are 2 degrees apart, so the arithmetic mean and a
plain normal fit fail for populations centred near 0/180. Everything here works on doubled
angles (Mardia & Jupp 2000, section 9.3.1), whose mean direction comes from ``atan2``:

- circular mean and spread of the doubled angles, halved back;
- a von Mises fit of the doubled angles (scipy.stats.vonmises);
- the paper's normal fit (equation 3), done on the angles re-centred on the circular mean
  (each angle moved by a multiple of 180 degrees into [mean - 90, mean + 90)), so its mean is
  right wherever the population sits; and a wrapped-normal MLE with period 180 degrees, whose
  sigma is the one a generator that draws normal angles and wraps them modulo 180 used.
"""

from __future__ import annotations

import math

import numpy as np
from scipy import optimize, special, stats


def axial(angles_deg) -> np.ndarray:
    """Angles reduced to [0, 180) degrees."""
    return np.mod(np.asarray(angles_deg, dtype=float), 180.0)


def circular_mean_deg(angles_deg, weights=None) -> float:
    """Axial circular mean [deg, in [0, 180)] from the doubled angles; NaN if undefined."""
    doubled = np.radians(2.0 * axial(angles_deg))
    w = np.ones_like(doubled) if weights is None else np.asarray(weights, dtype=float)
    c, s = np.sum(w * np.cos(doubled)), np.sum(w * np.sin(doubled))
    if math.hypot(c, s) <= 1e-12 * max(np.sum(w), 1.0):
        return math.nan
    return float(np.mod(math.degrees(math.atan2(s, c)) / 2.0, 180.0))


def centre_on(angles_deg, centre_deg: float) -> np.ndarray:
    """Deviations from ``centre_deg`` [deg], each shifted by a multiple of 180 into [-90, 90)."""
    return np.mod(axial(angles_deg) - centre_deg + 90.0, 180.0) - 90.0


def _wrapped_normal_fit(deviations_deg: np.ndarray) -> tuple[float, float, float]:
    """MLE of a normal wrapped with period 180 deg fitted to deviations in [-90, 90)."""
    x = np.radians(deviations_deg)
    period = math.pi
    shifts = period * np.arange(-4, 5)

    def negative_ll(theta):
        mu, log_sigma = theta
        sigma = math.exp(log_sigma)
        z = (x[:, None] - mu + shifts[None, :]) / sigma
        dens = np.exp(-0.5 * z * z).sum(axis=1) / (sigma * math.sqrt(2 * math.pi))
        return -float(np.sum(np.log(np.maximum(dens, 1e-300))))

    start = np.array([np.mean(x), math.log(max(np.std(x), 1e-3))])
    res = optimize.minimize(negative_ll, start, method="Nelder-Mead",
                            options={"xatol": 1e-7, "fatol": 1e-9, "maxiter": 2000})
    return float(math.degrees(res.x[0])), float(math.degrees(math.exp(res.x[1]))), -float(res.fun)


def orientation_statistics(angles_deg, *, weights=None) -> dict:
    """Axial orientation statistics of trace directions.

    Parameters
    ----------
    angles_deg : (N,) array_like
        Trace orientations [deg], any range; taken modulo 180.
    weights : (N,) array_like, optional
        Weights of the circular mean and resultant length (e.g. trace lengths [m]); the fits
        are unweighted.

    Returns
    -------
    dict
        ``n``; ``circular_mean_deg`` in [0, 180); ``mean_resultant_length`` R of the doubled
        angles; ``circular_variance`` 1 - R; ``circular_sd_deg`` = sqrt(-2 ln R) / 2 in axial
        degrees; ``von_mises`` {``mu_deg``, ``kappa`` (of the doubled angles), ``sigma_equivalent_deg``};
        ``normal`` {``mu_deg``, ``sigma_deg``, ``centred_on_deg``} (the paper's equation 3 on
        data centred on the circular mean); ``wrapped_normal`` {``mu_deg``, ``sigma_deg``};
        ``naive_normal`` {``mu_deg``, ``sigma_deg``} (a plain fit of [0, 180) values, for
        comparison with the paper's way only).

    Raises
    ------
    ValueError
        If fewer than 2 finite angles are given.
    """
    theta = axial(angles_deg).ravel()
    if theta.size < 2 or not np.all(np.isfinite(theta)):
        raise ValueError(f"orientation statistics need at least 2 finite angles, got {theta.size}")
    doubled = np.radians(2.0 * theta)
    w = np.ones_like(doubled) if weights is None else np.asarray(weights, dtype=float).ravel()
    resultant = math.hypot(np.sum(w * np.cos(doubled)), np.sum(w * np.sin(doubled))) / np.sum(w)
    mean = circular_mean_deg(theta, w)
    if not math.isfinite(mean):  # perfectly isotropic: any centre is as good
        mean = 0.0
    circ_sd = math.degrees(math.sqrt(-2.0 * math.log(max(resultant, 1e-300)))) / 2.0

    kappa, loc2, _ = stats.vonmises.fit(doubled, fscale=1.0)
    a_kappa = special.i1e(kappa) / special.i0e(kappa)
    vm_sigma = math.degrees(math.sqrt(-2.0 * math.log(max(a_kappa, 1e-300)))) / 2.0

    deviations = centre_on(theta, mean)
    dev_mu, dev_sigma = stats.norm.fit(deviations)
    naive_mu, naive_sigma = stats.norm.fit(theta)
    if dev_sigma > 1e-9:
        wn_mu, wn_sigma, wn_ll = _wrapped_normal_fit(deviations)
        ks_normal = stats.kstest(deviations, stats.norm(dev_mu, dev_sigma).cdf).statistic
    else:  # all traces parallel: no spread to fit
        wn_mu, wn_sigma, wn_ll, ks_normal = dev_mu, 0.0, math.nan, math.nan
    return {
        "n": int(theta.size),
        "circular_mean_deg": mean,
        "mean_resultant_length": float(resultant),
        "circular_variance": float(1.0 - resultant),
        "circular_sd_deg": circ_sd,
        "von_mises": {"mu_deg": float(np.mod(math.degrees(loc2) / 2.0, 180.0)),
                      "kappa": float(kappa), "sigma_equivalent_deg": vm_sigma,
                      "fitted_on": "doubled angles"},
        "normal": {"mu_deg": float(np.mod(mean + dev_mu, 180.0)), "sigma_deg": float(dev_sigma),
                   "centred_on_deg": mean, "ks": float(ks_normal)},
        "wrapped_normal": {"mu_deg": float(np.mod(mean + wn_mu, 180.0)), "sigma_deg": wn_sigma,
                           "period_deg": 180.0, "log_likelihood": wn_ll},
        "naive_normal": {"mu_deg": float(naive_mu), "sigma_deg": float(naive_sigma)},
    }
