"""The jitted contact laws against the plain-Python references in naive.py."""

import math

import numpy as np
import pytest

from egbm.dem import laws


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_linear_matches_naive(seed, naive):
    rng = np.random.default_rng(seed)
    for _ in range(300):  # open, stuck and slipping contacts
        args = (rng.uniform(-1e-6, 1e-6), rng.uniform(-1e-6, 1e-6), rng.uniform(-1e4, 1e4),
                6.4e10, rng.uniform(3e10, 6.4e10), rng.uniform(0, 1.5))
        fn, fs, _ = laws.single_linear(*args)
        ref = naive.linear(*args)
        np.testing.assert_allclose([fn, fs], ref, rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_pbond_matches_naive(seed, naive):
    rng = np.random.default_rng(seed)
    states = set()
    for _ in range(500):
        fa = rng.uniform(0, 40)
        args = [rng.uniform(-3e-8, 3e-8), rng.uniform(-3e-8, 3e-8), rng.uniform(-3e-4, 3e-4),
                rng.uniform(-6e3, 6e3), rng.uniform(-4e3, 4e3), rng.uniform(-0.1, 0.1),
                3.5e14, 2e14, 9e-5, 1.0, 39.1e6, 39.1e6, fa, rng.choice([0.0, 1.0])]
        ref = naive.pbond(*args)
        args[12] = math.tan(math.radians(fa))
        got = laws.single_pbond(*args)
        states.add(got[3])
        assert got[3] == ref[3]
        np.testing.assert_allclose(got[:3], ref[:3], rtol=1e-12, atol=1e-12)
    assert states == {1, 2, 3}  # the sample exercised intact, tensile and shear outcomes


@pytest.mark.parametrize("seed", [0, 1])
def test_sjoint_matches_naive(seed, naive):
    rng = np.random.default_rng(seed)
    states = set()
    for _ in range(500):
        fa = 30.0
        args = [rng.uniform(-3e-8, 3e-8), rng.uniform(-3e-8, 3e-8), rng.uniform(-3e3, 3e3),
                rng.uniform(-3e3, 3e3), rng.uniform(-1e-8, 1e-8), int(rng.choice([2, 3])),
                2e14, 1.6e14, 9e-5, 1.0, 14e6, 13e6, fa, 1.2]
        ref = naive.sjoint(*args)
        args[12] = math.tan(math.radians(fa))
        got = laws.single_sjoint(*args)
        states.add(got[3])
        assert got[3] == ref[3]
        np.testing.assert_allclose(got[:3], ref[:3], rtol=1e-12, atol=1e-15)
    assert {1, 2, 3} <= states
