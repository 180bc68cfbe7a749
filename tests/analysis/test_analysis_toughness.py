import numpy as np
import pytest

from egbm.analysis.toughness import (
    LAB_K_IC,
    scb_fracture_toughness,
    scb_geometry_factor,
    scb_peak_load_for_toughness,
)

# references.md, ISRM table: (s/2R, beta) -> Y'
TABLE = {
    (0.5, 0.4): 2.9050,
    (0.5, 0.5): 3.6796,
    (0.5, 0.6): 4.8196,
    (0.6, 0.4): 3.7488,
    (0.6, 0.5): 4.6684,
    (0.6, 0.6): 6.0223,
    (0.7, 0.4): 4.5925,
    (0.7, 0.5): 5.6572,
    (0.7, 0.6): 7.2249,
    (0.8, 0.4): 5.4362,
    (0.8, 0.5): 6.6460,
    (0.8, 0.6): 8.4275,
}

NUMERICAL = dict(radius=25e-3, thickness=1.0, notch=12.5e-3, span=30e-3)  # paper Table 3


@pytest.mark.parametrize(("ratios", "expected"), sorted(TABLE.items()))
def test_geometry_factor_matches_isrm_table(ratios, expected):
    assert scb_geometry_factor(*ratios) == pytest.approx(expected, abs=5e-5)


def test_numerical_specimen_y_prime_is_4_6684():
    unit = scb_fracture_toughness(1.0, **NUMERICAL)
    y_prime = unit * 2 * 25e-3 * 1.0 / np.sqrt(np.pi * 12.5e-3)
    assert y_prime == pytest.approx(4.6684, abs=5e-5)


def test_paper_peak_load_range_maps_to_lab_toughness():
    # paper: K_IC = 1.279 MPa m^0.5 on the 2-D model needs "about 66.3-71 kN"
    peak = scb_peak_load_for_toughness(LAB_K_IC, **NUMERICAL)
    assert 66.3e3 <= peak <= 71e3
    assert scb_fracture_toughness(peak, **NUMERICAL) == pytest.approx(LAB_K_IC)


def test_laboratory_specimen_gives_paper_toughness_within_formula_error():
    # D = 84 mm, B = 33.6 mm, a = 21 mm, s = 50 mm, P_max = 3.1 kN -> paper 1.279 MPa m^0.5
    k = scb_fracture_toughness(3.1e3, radius=42e-3, thickness=33.6e-3, notch=21e-3, span=50e-3)
    assert k == pytest.approx(1.279e6, rel=0.03)


def test_array_input_is_linear_in_load():
    k = scb_fracture_toughness(np.array([0.0, 1e4, 2e4]), **NUMERICAL)
    assert k.shape == (3,)
    assert k[0] == 0.0
    assert k[2] == pytest.approx(2 * k[1])


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        (dict(NUMERICAL, notch=5e-3), "a/R"),
        (dict(NUMERICAL, span=45e-3), "s/2R"),
        (dict(NUMERICAL, thickness=0.0), "thickness"),
        (dict(NUMERICAL, radius=-1.0), "radius"),
    ],
)
def test_out_of_range_geometry_is_refused(kwargs, message):
    with pytest.raises(ValueError, match=message):
        scb_fracture_toughness(1e4, **kwargs)


def test_negative_or_nan_load_is_refused():
    with pytest.raises(ValueError, match="peak_load"):
        scb_fracture_toughness(-1.0, **NUMERICAL)
    with pytest.raises(ValueError, match="peak_load"):
        scb_fracture_toughness(np.array([1.0, np.nan]), **NUMERICAL)
