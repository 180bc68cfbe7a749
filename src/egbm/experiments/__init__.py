"""Experiment definitions (SCB, UCS) driven by :func:`egbm.dem.driver.run_simulation`, and the
calibration search of paper section 5.1.

``get_experiment(name, **settings)`` builds an experiment from SI settings.
"""

from __future__ import annotations

from egbm.experiments.scb import SCBExperiment

__all__ = ["EXPERIMENTS", "SCBExperiment", "get_experiment"]


def _ucs(**settings):
    from egbm.experiments.ucs import UCSExperiment

    return UCSExperiment(**settings)


#: experiment name -> factory taking SI keyword settings
EXPERIMENTS = {"scb": SCBExperiment, "ucs": _ucs}


def get_experiment(name: str, **settings):
    """The experiment ``name`` ("scb" or "ucs") with ``settings`` (SI keyword arguments of its
    class, e.g. ``rate=0.05`` [m/s]); unknown names or settings raise ValueError."""
    try:
        factory = EXPERIMENTS[name]
    except KeyError:
        raise ValueError(f"unknown experiment {name!r}; expected one of {sorted(EXPERIMENTS)}") \
            from None
    try:
        return factory(**settings)
    except TypeError as exc:
        raise ValueError(f"experiment {name!r}: {exc}") from None
