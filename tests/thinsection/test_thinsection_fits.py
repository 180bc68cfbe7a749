import numpy as np
import pytest

from egbm.thinsection.fits import fit_lengths, fit_power_law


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


def test_power_law_cut_off_and_exponent_are_found():
    rng = np.random.default_rng(2)
    body = rng.uniform(1e-4, 1e-3, 1500)  # below the cut-off: not a power law
    tail = 1e-3 * (1 - rng.uniform(size=1500)) ** (-1 / (2.5 - 1))  # alpha 2.5 above 1 mm
    pl = fit_power_law(np.r_[body, tail])
    assert pl["alpha"] == pytest.approx(2.5, abs=0.15)
    assert pl["xmin_m"] == pytest.approx(1e-3, rel=0.3)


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
