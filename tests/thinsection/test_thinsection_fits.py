import numpy as np
import pytest
from scipy import stats

from egbm.thinsection.fits import (
    _power_law_scan,
    _power_law_scan_reference,
    fit_lengths,
    fit_power_law,
    weibull_mle,
)


def test_lognormal_sample_is_recovered_and_preferred():
    rng = np.random.default_rng(11)
    x = rng.lognormal(-8.13, 0.65, 2000)
    f = fit_lengths(x, n_bootstrap=12, seed=1)
    ln = f["models"]["lognormal"]
    assert ln["mu"] == pytest.approx(-8.13, abs=0.04)
    assert ln["sigma"] == pytest.approx(0.65, abs=0.03)
    assert f["best_by_aic"] == "lognormal"
    ci = ln["ci"]["mu"]
    assert ci["low"] < ln["mu"] < ci["high"]
    assert ci["high"] - ci["low"] == pytest.approx(2 * 1.96 * 0.65 / np.sqrt(2000), rel=0.5)


def test_weibull_and_exponential_samples_are_recovered():
    rng = np.random.default_rng(5)
    w = fit_lengths(2e-4 * rng.weibull(1.7, 3000), n_bootstrap=0)
    assert w["models"]["weibull"]["shape"] == pytest.approx(1.7, rel=0.05)
    assert w["models"]["weibull"]["scale_m"] == pytest.approx(2e-4, rel=0.05)
    assert w["best_by_aic"] == "weibull"
    e = fit_lengths(rng.exponential(3e-4, 3000), n_bootstrap=0)
    assert e["models"]["exponential"]["lambda_per_m"] == pytest.approx(1 / 3e-4, rel=0.05)


@pytest.mark.parametrize("shape", [0.4, 1.7, 12.0])
def test_weibull_mle_is_the_likelihood_maximum(shape):
    # the likelihood's gradient in (k, lambda) vanishes at the root, and no other estimate
    # (scipy's Nelder-Mead search, a step either side) has a higher likelihood
    x = 3e-4 * np.random.default_rng(8).weibull(shape, 800)
    k, lam = weibull_mle(x)

    def loglik(kk, ll):
        return float(stats.weibull_min(kk, scale=ll).logpdf(x).sum())

    best = loglik(k, lam)
    c, _, s = stats.weibull_min.fit(x, floc=0.0)
    assert best >= loglik(c, s)
    assert (k, lam) == pytest.approx((c, s), rel=2e-4)
    for dk, dl in [(1e-6, 0), (-1e-6, 0), (0, 1e-6), (0, -1e-6)]:
        assert best >= loglik(k * (1 + dk), lam * (1 + dl))
    # the scale equation of the MLE: lambda^k = mean(x^k)
    assert lam ** k == pytest.approx(np.mean(x ** k), rel=1e-12)


def test_weibull_mle_refuses_equal_lengths():
    with pytest.raises(ValueError, match="all lengths are equal"):
        weibull_mle(np.full(5, 2e-4))


def test_power_law_cut_off_and_exponent_are_found():
    rng = np.random.default_rng(2)
    body = rng.uniform(1e-4, 1e-3, 1500)  # below the cut-off: not a power law
    tail = 1e-3 * (1 - rng.uniform(size=1500)) ** (-1 / (2.5 - 1))  # alpha 2.5 above 1 mm
    pl = fit_power_law(np.r_[body, tail])
    assert pl["alpha"] == pytest.approx(2.5, abs=0.15)
    assert pl["xmin_m"] == pytest.approx(1e-3, rel=0.3)


@pytest.mark.parametrize("convention", ["two_sided", "powerlaw_package"])
def test_pruned_power_law_scan_gives_the_full_tables_cut_off(convention):
    # resamples (many repeated values) and coarsely rounded lengths (ties between candidates'
    # distances): the pruned scan picks the same cut-off as the full table, with its alpha and
    # distance to the last bits where numpy's SIMD logarithms and sums round as the compiled
    # loop does (2026-12-20), within 4e-15 relative where they do not (AVX-512, 2026-12-24)
    rng = np.random.default_rng(21)
    base = 1e-4 * (1 + rng.pareto(1.6, 400))
    samples = [np.sort(base[rng.integers(0, base.size, base.size)]) for _ in range(20)]
    samples += [np.sort(np.round(rng.pareto(1.5, n), 1) + 0.1) for n in (10, 25, 300)]
    samples += [np.sort(rng.integers(1, 4, 60).astype(float))]
    for x in samples:
        best, alpha, distance = _power_law_scan(x, 10, convention)
        ref_best, ref_alpha, ref_distance = _power_law_scan_reference(x, 10, convention)
        assert best == ref_best
        assert alpha == pytest.approx(ref_alpha, rel=1e-13, abs=0)
        assert distance == pytest.approx(ref_distance, rel=1e-13, abs=0)


def test_bootstrap_is_reproducible_with_its_seed():
    x = np.random.default_rng(0).lognormal(0, 1, 200)
    a = fit_lengths(x, n_bootstrap=15, seed=4)
    b = fit_lengths(x, n_bootstrap=15, seed=4)
    c = fit_lengths(x, n_bootstrap=15, seed=5)
    assert a["models"]["weibull"]["ci"] == b["models"]["weibull"]["ci"]
    assert a["models"]["lognormal"]["ci"] != c["models"]["lognormal"]["ci"]


@pytest.mark.parametrize("bad", [[1.0], [1.0, 0.0, 2.0], [1.0, np.nan]])
def test_bad_lengths_are_refused(bad):
    with pytest.raises(ValueError):
        fit_lengths(bad)
