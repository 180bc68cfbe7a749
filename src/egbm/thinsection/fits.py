"""Maximum-likelihood fits of microcrack trace lengths (paper section 3.2, equation 2).

Four candidate models are fitted to lengths in metres: lognormal with location fixed at 0
(the paper's choice, parameters in natural log of metres), exponential (location 0), Weibull
(location 0) and a continuous power law above a fitted lower cut-off chosen, as in Clauset,
Shalizi & Newman (2009), by minimising the Kolmogorov-Smirnov distance of the tail. Every
parameter gets a seeded percentile bootstrap confidence interval.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit
from scipy import stats
from scipy.optimize import brentq

#: the smallest tail a power-law cut-off may leave (Clauset et al. warn that alpha is biased
#: for small tails; fewer than this many points are never considered)
MIN_POWER_LAW_TAIL = 10


def _ks_distance(sorted_x: np.ndarray, model_cdf: np.ndarray) -> float:
    """Two-sided KS distance between the empirical CDF of sorted data and model CDF values."""
    n = sorted_x.size
    upper = np.arange(1, n + 1) / n
    lower = np.arange(0, n) / n
    return float(max(np.max(upper - model_cdf), np.max(model_cdf - lower)))


def _aic(log_likelihood: float, n_params: int) -> float:
    return 2.0 * n_params - 2.0 * log_likelihood


def _lognormal_params(lengths: np.ndarray) -> dict:
    logs = np.log(lengths)
    # the MLE (ddof=0), as scipy.stats.lognorm.fit(floc=0)
    return {"mu": float(np.mean(logs)), "sigma": float(np.std(logs))}


def _exponential_params(lengths: np.ndarray) -> dict:
    scale = float(stats.expon.fit(lengths, floc=0.0)[1])
    return {"lambda_per_m": 1.0 / scale, "scale_m": scale}


def weibull_mle(lengths: np.ndarray) -> tuple[float, float]:
    """Weibull maximum-likelihood (shape k, scale lambda [m]) with location 0, to rounding.

    With the location fixed the scale has a closed form for each k, and the shape is the one
    root of the profile-likelihood equation
    ``g(k) = sum x^k ln x / sum x^k - 1/k - mean(ln x) = 0``; ``g`` is strictly increasing
    (its derivative is the variance of ln x under the weights x^k, plus 1/k^2), so a bracketed
    root finder (Brent) gives it to machine precision. ``scipy.stats.weibull_min.fit(floc=0)``
    maximises the same likelihood with a Nelder-Mead search (relative tolerance 1e-4) and is
    about 10x slower, which the bootstrap's hundreds of resamples per mineral feel.
    Logarithms are taken relative to the largest length (``g`` does not depend on the unit),
    so that x^k neither overflows nor underflows.
    """
    logs = np.log(np.asarray(lengths, dtype=float))
    top = float(logs.max())
    w = logs - top
    mean_w = float(w.mean())
    if not mean_w < 0.0:
        raise ValueError("weibull: all lengths are equal (the shape is unbounded)")

    def profile(k: float) -> float:
        e = np.exp(k * w)
        return float(e @ w) / float(e.sum()) - 1.0 / k - mean_w

    lo, hi = 1.0, 1.0
    while profile(lo) > 0.0:  # g(0+) = -inf
        lo *= 0.5
    while profile(hi) < 0.0:  # g(inf) = -mean_w > 0
        hi *= 2.0
        if hi > 1e6:
            raise ValueError("weibull: shape above 1e6 (lengths almost all equal)")
    shape = brentq(profile, lo, hi, xtol=1e-300, rtol=4.0 * np.finfo(float).eps, maxiter=200)
    scale = math.exp(top) * float(np.mean(np.exp(shape * w))) ** (1.0 / shape)
    return float(shape), float(scale)


def _weibull_params(lengths: np.ndarray) -> dict:
    shape, scale = weibull_mle(lengths)
    return {"shape": shape, "scale_m": scale}


def fit_lognormal(lengths: np.ndarray) -> dict:
    """Lognormal MLE with location 0: ``mu`` and ``sigma`` of ln(length / 1 m)."""
    params = _lognormal_params(lengths)
    mu, sigma = params["mu"], params["sigma"]
    dist = stats.lognorm(s=sigma, scale=math.exp(mu))
    ll = float(np.sum(dist.logpdf(lengths)))
    x = np.sort(lengths)
    return {**params, "mean_m": float(dist.mean()), "median_m": math.exp(mu),
            "log_likelihood": ll, "n_params": 2, "aic": _aic(ll, 2),
            "ks": _ks_distance(x, dist.cdf(x))}


def fit_exponential(lengths: np.ndarray) -> dict:
    """Exponential MLE with location 0: rate ``lambda_per_m`` = 1 / mean length."""
    params = _exponential_params(lengths)
    dist = stats.expon(loc=0.0, scale=params["scale_m"])
    ll = float(np.sum(dist.logpdf(lengths)))
    x = np.sort(lengths)
    return {**params, "log_likelihood": ll, "n_params": 1, "aic": _aic(ll, 1),
            "ks": _ks_distance(x, dist.cdf(x))}


def fit_weibull(lengths: np.ndarray) -> dict:
    """Weibull MLE with location 0: ``shape`` k and ``scale_m``."""
    params = _weibull_params(lengths)
    dist = stats.weibull_min(params["shape"], loc=0.0, scale=params["scale_m"])
    ll = float(np.sum(dist.logpdf(lengths)))
    x = np.sort(lengths)
    return {**params, "log_likelihood": ll, "n_params": 2, "aic": _aic(ll, 2),
            "ks": _ks_distance(x, dist.cdf(x))}


#: empirical-CDF conventions of the cut-off search: the full two-sided KS distance, or the
#: left-limit ECDF only (i/n at the i-th smallest point), as the ``powerlaw`` package
#: (Alstott et al. 2014) and hence fractopo compute it
KS_CONVENTIONS = ("two_sided", "powerlaw_package")


def _power_law_candidates(sorted_x: np.ndarray, min_tail: int):
    """Candidate cut-offs (indices into ``sorted_x``: distinct values leaving at least
    ``min_tail`` points at or above them) and the tail MLE alpha of each."""
    n = sorted_x.size
    logs = np.log(sorted_x)
    suffix_log_sum = np.cumsum(logs[::-1])[::-1]
    first_of_value = np.r_[True, sorted_x[1:] > sorted_x[:-1]]
    candidates = np.flatnonzero(first_of_value & (n - np.arange(n) >= min_tail))
    candidates = candidates[sorted_x[candidates] > 0]
    if candidates.size == 0:
        raise ValueError(f"power law: need at least {min_tail} positive lengths, got {n}")
    tail_n = n - candidates
    denom = suffix_log_sum[candidates] - tail_n * logs[candidates]
    with np.errstate(divide="ignore"):
        alphas = 1.0 + tail_n / denom
    return candidates, alphas


def _check_convention(ks_convention: str) -> None:
    if ks_convention not in KS_CONVENTIONS:
        raise ValueError(f"ks_convention {ks_convention!r}; expected one of {KS_CONVENTIONS}")


def _power_law_scan_reference(sorted_x: np.ndarray, min_tail: int,
                              ks_convention: str = "two_sided") -> tuple[int, float, float]:
    """:func:`_power_law_scan` in numpy, every candidate's whole tail (the candidates x
    points table's upper triangle in blocks of about 4 M entries); the tests' reference."""
    _check_convention(ks_convention)
    n = sorted_x.size
    candidates, alphas = _power_law_candidates(sorted_x, min_tail)
    tail_n = n - candidates
    best = (np.inf, -1, np.nan)
    block_entries = 4_000_000
    start = 0
    while start < candidates.size:
        stop = start + 1
        entries = n - candidates[start]
        while stop < candidates.size and entries + n - candidates[stop] <= block_entries:
            entries += n - candidates[stop]
            stop += 1
        idx = candidates[start:stop]
        alpha = alphas[start:stop]
        tn = tail_n[start:stop]
        # flat entries: row k holds the points idx[k] .. n - 1
        row = np.repeat(np.arange(idx.size), tn)
        offsets = np.r_[0, np.cumsum(tn)[:-1]]
        rank = np.arange(row.size) - offsets[row]
        col = idx[row] + rank
        model = 1.0 - (sorted_x[col] / sorted_x[idx][row]) ** (1.0 - alpha[row])
        lower = model - rank / tn[row]
        if ks_convention == "two_sided":
            gap = np.maximum((rank + 1) / tn[row] - model, lower)
        else:
            gap = np.abs(lower)
        dist = np.maximum.reduceat(gap, offsets)
        dist[~np.isfinite(alpha)] = np.inf
        j = int(np.argmin(dist))
        if dist[j] < best[0]:
            best = (float(dist[j]), int(idx[j]), float(alpha[j]))
        start = stop
    ks, index, alpha = best
    return index, alpha, ks


@njit(cache=True)
def _tail_ks(sorted_x, i, alpha, two_sided, bound, bound_inclusive):
    """KS distance of the tail sorted_x[i:] from its power law; stops early (returning a
    value at least ``bound``) once the running maximum exceeds ``bound``, or reaches it when
    ``bound_inclusive``: such a candidate can no longer be the best."""
    n = sorted_x.size
    tn = n - i
    xmin = sorted_x[i]
    exponent = 1.0 - alpha
    d = 0.0
    for r in range(tn):
        model = 1.0 - (sorted_x[i + r] / xmin) ** exponent
        lower = model - r / tn
        if two_sided:
            gap = max((r + 1) / tn - model, lower)
        else:
            gap = abs(lower)
        if gap > d:
            d = gap
            if d > bound or (bound_inclusive and d >= bound):
                return d
    return d


@njit(cache=True)
def _tail_ks_scan(sorted_x, candidates, alphas, two_sided):
    """Position (in ``candidates``) of the cut-off with the smallest tail KS distance, the
    first one on a tie, and that distance. A probe of every 16th candidate sets a bound
    first; every candidate's distance is then computed only as far as it can still win, so
    the result is that of the full table with a fraction of its entries."""
    m = candidates.size
    best_d = np.inf
    best = -1
    for phase in range(2):
        step = 16 if phase == 0 else 1
        for a in range(0, m, step):
            if phase == 1 and a % 16 == 0:
                continue  # the probe's candidates are done
            if not np.isfinite(alphas[a]):
                continue
            # a later candidate must beat the bound, an earlier one may tie it
            d = _tail_ks(sorted_x, candidates[a], alphas[a], two_sided, best_d, a > best)
            if d < best_d or (d == best_d and a < best):
                best_d = d
                best = a
    return best, best_d


def _power_law_scan(sorted_x: np.ndarray, min_tail: int,
                    ks_convention: str = "two_sided") -> tuple[int, float, float]:
    """Index of the best cut-off, its alpha and its tail KS distance.

    The same arithmetic per table entry as :func:`_power_law_scan_reference`, so the same
    cut-off, and alpha and distance bit for bit where numpy's logarithms and sums round as the
    compiled loop does (the 2026-12-20 machine) or within 4e-15 relative where its SIMD kernels
    do not (an AVX-512 machine, 2026-12-24); 16x faster on the study's quartz traces (2.3 against
    36 ms, 2026-12-20), where the bootstrap scans 500 resamples per mineral."""
    _check_convention(ks_convention)
    candidates, alphas = _power_law_candidates(sorted_x, min_tail)
    best, ks = _tail_ks_scan(sorted_x, candidates, alphas, ks_convention == "two_sided")
    if best < 0:  # no candidate with a finite alpha
        return -1, float("nan"), float("inf")
    return int(candidates[best]), float(alphas[best]), float(ks)


def fit_power_law(lengths: np.ndarray, *, min_tail: int = MIN_POWER_LAW_TAIL,
                  ks_convention: str = "two_sided") -> dict:
    """Continuous power law p(x) = (alpha-1)/x_min (x/x_min)^-alpha above a fitted cut-off.

    The cut-off ``xmin_m`` minimises the KS distance between the tail and its own MLE fit
    (Clauset et al. 2009, section 3.3). Log-likelihood, AIC and KS refer to the tail only
    (``n_tail`` points), so they are not comparable with the full-range models.
    ``ks_convention="powerlaw_package"`` selects the cut-off the way the ``powerlaw`` package
    does (left-limit empirical CDF), which reproduces fractopo's published values.
    """
    x = np.sort(np.asarray(lengths, dtype=float))
    index, alpha, ks = _power_law_scan(x, min_tail, ks_convention)
    xmin = float(x[index])
    tail = x[index:]
    ll = float(np.sum(np.log((alpha - 1.0) / xmin) - alpha * np.log(tail / xmin)))
    return {"alpha": alpha, "xmin_m": xmin, "n_tail": int(tail.size),
            "tail_fraction": tail.size / x.size, "alpha_se": (alpha - 1.0) / math.sqrt(tail.size),
            "log_likelihood": ll, "n_params": 2, "aic": _aic(ll, 2), "ks": ks,
            "compared_on": "tail (length >= xmin_m) only", "ks_convention": ks_convention}


FITTERS = {"lognormal": fit_lognormal, "exponential": fit_exponential, "weibull": fit_weibull,
           "power_law": fit_power_law}
#: the parameters that get a bootstrap interval, per model
BOOTSTRAP_PARAMS = {"lognormal": ("mu", "sigma"), "exponential": ("lambda_per_m",),
                    "weibull": ("shape", "scale_m"), "power_law": ("alpha", "xmin_m")}
#: models fitted to the whole sample, ranked against each other by AIC
FULL_RANGE_MODELS = ("lognormal", "exponential", "weibull")


#: the bootstrapped parameters of each model: for a resample the parameters alone (the numbers
#: its fitter starts from), without the likelihood, AIC and KS; the power law's scan is its fit
_PARAMS_OF = {"lognormal": _lognormal_params, "exponential": _exponential_params,
              "weibull": _weibull_params, "power_law": fit_power_law}


def _bootstrap(lengths: np.ndarray, n_bootstrap: int, seed: int, confidence: float) -> dict:
    rng = np.random.default_rng(seed)
    n = lengths.size
    draws = {model: {p: [] for p in params} for model, params in BOOTSTRAP_PARAMS.items()}
    for _ in range(n_bootstrap):
        sample = lengths[rng.integers(0, n, n)]
        for model, params in BOOTSTRAP_PARAMS.items():
            try:
                fit = _PARAMS_OF[model](sample)
            except ValueError:  # e.g. a resample with too few distinct values for a tail
                continue
            for p in params:
                draws[model][p].append(fit[p])
    tail = (1.0 - confidence) / 2.0
    out = {}
    for model, params in draws.items():
        out[model] = {}
        for p, values in params.items():
            values = np.asarray(values)
            if values.size == 0:
                out[model][p] = None
                continue
            lo, hi = np.quantile(values, [tail, 1.0 - tail])
            out[model][p] = {"low": float(lo), "high": float(hi), "se": float(np.std(values, ddof=1))
                             if values.size > 1 else None, "n": int(values.size)}
    return out


def fit_lengths(lengths_m, *, n_bootstrap: int = 200, seed: int = 0,
                confidence: float = 0.95) -> dict:
    """Fit all four length models, rank them and bootstrap their parameters.

    Parameters
    ----------
    lengths_m : (N,) array_like
        Trace lengths [m], all > 0.
    n_bootstrap : int
        Number of bootstrap resamples (0 disables the intervals).
    seed : int
        Seed of the bootstrap resampling; same data and seed give identical intervals.
    confidence : float
        Two-sided confidence level of the percentile intervals.

    Returns
    -------
    dict
        ``{"n", "models": {name: {params..., "log_likelihood", "aic", "ks", "ci": {param:
        {"low", "high", "se", "n"}}}}, "best_by_aic", "best_by_ks", "aic_rank"}``. AIC and KS
        rankings cover the full-range models (lognormal, exponential, Weibull); the power law is
        fitted to its tail and reported beside them. A model that cannot be fitted gets
        ``{"error": message}``.

    Raises
    ------
    ValueError
        If fewer than 2 lengths are given or any length is not finite and positive.
    """
    lengths = np.asarray(lengths_m, dtype=float).ravel()
    if lengths.size < 2:
        raise ValueError(f"length fits need at least 2 traces, got {lengths.size}")
    if not np.all(np.isfinite(lengths) & (lengths > 0)):
        raise ValueError("length fits need finite, positive lengths [m]")
    models = {}
    for name, fitter in FITTERS.items():
        try:
            models[name] = fitter(lengths)
        except ValueError as exc:
            models[name] = {"error": str(exc)}
    if n_bootstrap > 0:
        cis = _bootstrap(lengths, n_bootstrap, seed, confidence)
        for name, ci in cis.items():
            if "error" not in models[name]:
                models[name]["ci"] = ci
    ranked = sorted(FULL_RANGE_MODELS, key=lambda m: models[m]["aic"])
    best_ks = min(FULL_RANGE_MODELS, key=lambda m: models[m]["ks"])
    best_aic = models[ranked[0]]["aic"]
    for m in FULL_RANGE_MODELS:
        models[m]["delta_aic"] = models[m]["aic"] - best_aic
    out = {"n": int(lengths.size), "mean_m": float(lengths.mean()), "models": models,
            "aic_rank": ranked, "best_by_aic": ranked[0], "best_by_ks": best_ks,
            "bootstrap": {"n_resamples": int(n_bootstrap), "seed": int(seed),
                          "confidence": confidence, "method": "percentile"}}
    # The documented short path read by the DFN stage: length.lognormal.mu / .sigma (ln metres).
    if "error" not in models.get("lognormal", {"error": ""}):
        out["lognormal"] = {"mu": models["lognormal"]["mu"], "sigma": models["lognormal"]["sigma"]}
    return out
