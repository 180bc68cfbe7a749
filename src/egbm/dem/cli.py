"""The DEM engine offers no command of its own: ``egbm simulate`` lives in
:mod:`egbm.experiments.cli` (experiment definitions belong to egbm.experiments)."""

from __future__ import annotations


def register(subparsers) -> None:
    """Registers nothing (kept so that ``egbm.cli``'s stage list stays valid)."""
    return None
