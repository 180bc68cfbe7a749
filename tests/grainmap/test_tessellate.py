"""Power-cell assignment: the regular-triangulation walk against the lifted k-d tree."""

import numpy as np
import pytest

from egbm.grainmap.tessellate import (
    power_assign,
    power_assign_kdtree,
    power_neighbours,
    raster_points,
)


def power_distance(points, seeds, weights, cell):
    return ((points - seeds[cell]) ** 2).sum(axis=1) - weights[cell]


@pytest.mark.parametrize("k, spread", [(4, 0.0), (60, 1.0), (1500, 1.5)])
def test_walk_finds_the_same_cells_as_the_kdtree(k, spread):
    rng = np.random.default_rng(k)
    seeds = rng.uniform(0.0, 0.06, (k, 2))
    # lognormal weights, a third of them zero: many empty cells when the spread is wide
    weights = rng.lognormal(np.log(1e-6), spread, k) * (rng.uniform(size=k) > 1 / 3)
    raster, _ = raster_points(-0.005, 0.065, -0.005, 0.04, 2e-4)
    scattered = rng.uniform(-0.01, 0.07, (5000, 2))  # no raster order, points outside the seeds' hull
    for points in (raster, scattered):
        walk = power_assign(points, seeds, weights)
        tree = power_assign_kdtree(points, seeds, weights)
        # equal power distance (a tie may go either way; with random seeds there are none)
        np.testing.assert_array_equal(walk, tree)
        np.testing.assert_allclose(power_distance(points, seeds, weights, walk),
                                   power_distance(points, seeds, weights, tree), rtol=0, atol=0)


def test_degenerate_seed_sets_fall_back_to_the_kdtree():
    collinear = np.column_stack([np.linspace(0, 1e-2, 6), np.zeros(6)])
    assert power_neighbours(collinear, np.zeros(6)) is None
    points = np.random.default_rng(0).uniform(-1e-3, 1.1e-2, (300, 2))
    np.testing.assert_array_equal(power_assign(points, collinear, np.zeros(6)),
                                  power_assign_kdtree(points, collinear, np.zeros(6)))
    three = np.array([[0.0, 0.0], [1e-3, 0.0], [0.0, 1e-3]])
    np.testing.assert_array_equal(power_assign(points, three, np.array([0.0, 1e-7, 0.0])),
                                  power_assign_kdtree(points, three, np.array([0.0, 1e-7, 0.0])))
