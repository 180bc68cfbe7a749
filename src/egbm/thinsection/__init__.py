"""Thin-section microcrack statistics (paper section 3) and grain-size helpers (Appendix A3).

Stage function: :func:`microcrack_statistics` (the ``egbm stats`` command). Building blocks:
readers in :mod:`.traces` and :mod:`.areas`, fits in :mod:`.fits` and :mod:`.orientation`,
grain sizes in :mod:`.grainsize`. The output ``stats.json`` is documented in
``docs/stats-format.md``.
"""

from egbm.thinsection.areas import AreaTable, areas_from_raster, read_areas_csv, read_areas_geojson
from egbm.thinsection.fits import fit_lengths, fit_power_law
from egbm.thinsection.grainsize import ecd_statistics, equivalent_diameter
from egbm.thinsection.orientation import circular_mean_deg, orientation_statistics
from egbm.thinsection.stats import compute_statistics, microcrack_statistics, read_areas
from egbm.thinsection.traces import (
    Problem,
    TraceInputError,
    TraceTable,
    check_traces,
    raise_or_skip,
    read_traces,
)

__all__ = [
    "AreaTable", "Problem", "TraceInputError", "TraceTable", "areas_from_raster", "check_traces",
    "circular_mean_deg", "compute_statistics", "ecd_statistics", "equivalent_diameter",
    "fit_lengths", "fit_power_law", "microcrack_statistics", "orientation_statistics",
    "raise_or_skip", "read_areas", "read_areas_csv", "read_areas_geojson", "read_traces",
]
