import numpy as np
import pytest

from egbm.thinsection.orientation import centre_on, circular_mean_deg, orientation_statistics


def test_axial_mean_near_180_is_recovered_where_a_plain_normal_fit_fails():
    rng = np.random.default_rng(7)
    theta = np.mod(rng.normal(170.0, 20.0, 2000), 180.0)
    o = orientation_statistics(theta)
    error = abs(centre_on(o["circular_mean_deg"], 170.0))
    assert error <= 3.0
    assert abs(centre_on(o["normal"]["mu_deg"], 170.0)) <= 3.0
    assert abs(centre_on(o["von_mises"]["mu_deg"], 170.0)) <= 3.0
    assert o["normal"]["sigma_deg"] == pytest.approx(20.0, abs=2.0)
    # the plain fit on [0, 180) values is what the centring exists to avoid
    assert abs(centre_on(o["naive_normal"]["mu_deg"], 170.0)) > 20.0


@pytest.mark.parametrize("mean", [0.5, 45.0, 90.0, 179.5])
def test_circular_mean_wraps_at_zero(mean):
    rng = np.random.default_rng(int(mean * 10))
    theta = np.mod(rng.normal(mean, 10.0, 1000), 180.0)
    assert abs(centre_on(circular_mean_deg(theta), mean)) < 1.5


def test_doubled_angles_make_opposite_directions_equal():
    # 10 and 190 degrees are the same axis; 0 and 90 cancel
    assert circular_mean_deg([10.0, 190.0, 10.0]) == pytest.approx(10.0)
    assert circular_mean_deg([179.0, 1.0]) in (pytest.approx(0.0, abs=1e-9),
                                               pytest.approx(180.0, abs=1e-9))
    assert np.isnan(circular_mean_deg([0.0, 90.0]))


def test_wrapped_normal_recovers_the_generating_sigma_of_a_broad_population():
    rng = np.random.default_rng(3)
    theta = np.mod(rng.normal(96.37, 41.87, 4000), 180.0)
    o = orientation_statistics(theta)
    assert o["wrapped_normal"]["sigma_deg"] == pytest.approx(41.87, abs=2.0)
    # the normal fit of folded data is narrower: it cannot see the wrapped tails
    assert o["normal"]["sigma_deg"] < o["wrapped_normal"]["sigma_deg"]


def test_too_few_angles_is_an_error():
    with pytest.raises(ValueError, match="at least 2"):
        orientation_statistics([12.0])
