"""Mode-I fracture toughness of a semi-circular bend (SCB) specimen (ISRM suggested method).

Equations 4 and 5 of the paper, after Kuruppu et al. (2014):

    K_IC = Y' P_max sqrt(pi a) / (2 R B)
    Y'   = -1.297 + 9.516 (s/2R) - (0.47 + 16.457 (s/2R)) beta + (1.071 + 34.401 (s/2R)) beta^2,

with beta = a/R. The fit is recommended for 0.4 <= beta <= 0.6 and 0.5 <= s/2R <= 0.8; outside
that range it is refused rather than extrapolated.
"""

from __future__ import annotations

import numpy as np

from egbm.settings import ClassificationSettings

#: laboratory fracture toughness of the Kowloon granite specimen [Pa m^0.5] (paper section 5.1),
#: the default normalisation of the classification (config classification.k_ic_lab_mpa_sqrt_m)
LAB_K_IC = ClassificationSettings.lab_k_ic

BETA_RANGE = (0.4, 0.6)
SPAN_RATIO_RANGE = (0.5, 0.8)
_TOL = 1e-9


def _check_range(name: str, value: float, bounds: tuple[float, float]) -> None:
    lo, hi = bounds
    if not (lo - _TOL <= value <= hi + _TOL):
        raise ValueError(
            f"SCB geometry: {name} = {value:.4g} is outside the range {lo} <= {name} <= {hi} "
            "where the ISRM formula for Y' holds"
        )


def scb_geometry_factor(span_ratio: float, beta: float) -> float:
    """Non-dimensional stress intensity factor Y' of an SCB specimen (paper equation 5).

    Parameters
    ----------
    span_ratio : float
        s / 2R, support span over specimen diameter [-]; 0.5 <= s/2R <= 0.8.
    beta : float
        a / R, notch length over radius [-]; 0.4 <= beta <= 0.6.

    Returns
    -------
    float
        Y' [-].

    Raises
    ------
    ValueError
        If a ratio is out of range; the message gives the ratio and the range.
    """
    span_ratio = float(span_ratio)
    beta = float(beta)
    _check_range("s/2R", span_ratio, SPAN_RATIO_RANGE)
    _check_range("a/R", beta, BETA_RANGE)
    return (
        -1.297
        + 9.516 * span_ratio
        - (0.47 + 16.457 * span_ratio) * beta
        + (1.071 + 34.401 * span_ratio) * beta**2
    )


def scb_fracture_toughness(
    peak_load, *, radius: float, thickness: float, notch: float, span: float
):
    """Mode-I fracture toughness from a semi-circular bend test (paper equation 4).

    Parameters
    ----------
    peak_load : float or (K,) ndarray
        Peak load P_max [N]; must be >= 0 and finite.
    radius, thickness : float
        Specimen radius R and thickness B [m]; both > 0.
    notch : float
        Notch length a [m]; requires 0.4 <= a/R <= 0.6.
    span : float
        Support span s [m]; requires 0.5 <= s/(2R) <= 0.8.

    Returns
    -------
    k_ic : float or (K,) ndarray
        Fracture toughness [Pa m^0.5].

    Raises
    ------
    ValueError
        If a length is not positive, a load is negative or not finite, or a ratio is out of range.
    """
    for name, value in (
        ("radius", radius),
        ("thickness", thickness),
        ("notch", notch),
        ("span", span),
    ):
        if not np.isfinite(value) or value <= 0:
            raise ValueError(f"SCB geometry: {name} must be a positive length in m, got {value!r}")
    y_prime = scb_geometry_factor(span / (2.0 * radius), notch / radius)
    load = np.asarray(peak_load, dtype=float)
    if not np.all(np.isfinite(load)) or np.any(load < 0):
        raise ValueError(f"peak_load must be finite and >= 0 N, got {peak_load!r}")
    k_ic = y_prime * load * np.sqrt(np.pi * notch) / (2.0 * radius * thickness)
    return float(k_ic) if k_ic.ndim == 0 else k_ic


def scb_peak_load_for_toughness(
    k_ic: float, *, radius: float, thickness: float, notch: float, span: float
) -> float:
    """The peak load [N] that equation 4 maps to a given K_IC [Pa m^0.5] (inverse of the above)."""
    unit = scb_fracture_toughness(1.0, radius=radius, thickness=thickness, notch=notch, span=span)
    return float(k_ic) / unit
