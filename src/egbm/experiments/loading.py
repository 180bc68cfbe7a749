"""The loading-protocol fields the SCB and UCS experiments share (SI), with their defaults from
:class:`egbm.settings.RunSettings`: loading speed and the optional fast elastic phase, velocity
ramps and the post-peak stop rule."""

from __future__ import annotations

from dataclasses import dataclass

from egbm.dem.experiment import Experiment
from egbm.settings import RunSettings

_DEFAULT = RunSettings()


@dataclass
class LoadingProtocol(Experiment):
    """Base of the experiments' settings: ``rate`` [m/s], ``fast_rate`` [m/s] with its end
    (``switch_at``, ``switch_fraction``, ``peak_estimate`` [N]), ``ramp_transits`` (velocity
    ramps in wave transit times), and the stop rule (``stop_fraction`` of P_max after the peak,
    after ``min_cracks`` breaks; ``max_disp`` [m] travel at most). Each experiment documents
    what they mean for it."""

    rate: float = _DEFAULT.rate
    fast_rate: float | None = None
    switch_at: str = _DEFAULT.switch_at
    switch_fraction: float = _DEFAULT.switch_fraction
    peak_estimate: float | None = None
    ramp_transits: float = _DEFAULT.ramp_transits
    stop_fraction: float = _DEFAULT.stop_fraction
    max_disp: float = _DEFAULT.max_disp
    min_cracks: int = _DEFAULT.min_cracks
