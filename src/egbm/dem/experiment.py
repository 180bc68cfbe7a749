"""The experiment protocol that :func:`egbm.dem.driver.run_simulation` drives.

An experiment says what the boundaries do and what is measured; the driver owns the time loop,
the records, the checkpoints and the run files. Subclass :class:`Experiment` and override at
least ``boundaries``, ``measure`` and ``stop``; every other method has a default that does
nothing (or refuses clearly, for the features an experiment must opt into).
"""

from __future__ import annotations

import numpy as np


class Experiment:
    """Base class of the experiments (SCB, UCS). SI units throughout.

    Required: ``name`` (str), ``settings`` (dict, JSON-serialisable), :meth:`boundaries`,
    :meth:`measure`, :meth:`stop`. Optional overrides: :meth:`circles`,
    :meth:`fixed_particles`, :meth:`prepare`, :meth:`transit_time`, :meth:`control`,
    :meth:`step_load`, :meth:`summarise`, and for a static elastic phase
    ``supports_static_start = True`` with :meth:`static_loading`, :meth:`static_rows`,
    :meth:`static_rate` and :meth:`start_static`.
    """

    name = "experiment"
    #: True when the experiment can start from a static solution of its elastic phase
    supports_static_start = False

    @property
    def settings(self) -> dict:
        return {}

    def boundaries(self, model) -> list:
        """Walls and rollers with their initial velocities."""
        raise NotImplementedError(f"experiment {self.name!r}: boundaries() is required")

    def measure(self, sim, reactions: np.ndarray) -> dict:
        """History columns (``disp_m``, ``load_N``, ...) from the boundary reactions of every step
        of a record window, ``reactions`` (n, B, 2) [N]; an experiment averages over the window,
        because one step's reaction carries the chatter of the particles touching a boundary."""
        raise NotImplementedError(f"experiment {self.name!r}: measure() is required")

    def stop(self, history: list[dict]) -> str | None:
        """A stop reason given the rows recorded so far, or None to go on."""
        raise NotImplementedError(f"experiment {self.name!r}: stop() is required")

    def circles(self, model) -> list[dict]:
        """Measurement circles ``{id, column, x_m, y_m, radius_m}`` (default: none)."""
        return []

    def fixed_particles(self, model) -> np.ndarray | None:
        """(N,) bool mask of particles whose motion the experiment prescribes, or None."""
        return None

    def prepare(self, sim) -> None:
        """Called once the :class:`~egbm.dem.engine.Simulation` exists (e.g. to estimate time
        scales)."""

    def transit_time(self) -> float:
        """Wave transit time over the specimen [s], after :meth:`prepare`; needed for relative
        damping (``damping_memory_transits`` > 0)."""
        raise ValueError(f"experiment {self.name!r} has no transit_time(); relative damping "
                         "(damping_memory_transits > 0) needs one")

    def control(self, sim, history: list[dict], nsteps: int) -> None:
        """Called before every record window of ``nsteps`` steps; may change boundary velocities.
        It must depend only on ``sim`` and ``history``, so that a resumed run continues exactly."""

    def step_load(self, reactions: np.ndarray) -> np.ndarray:
        """The load at every step of a window [N], for the crack log: minus the y reaction of
        boundary 0."""
        return -reactions[:, 0, 1]

    def summarise(self, history, sim) -> dict:
        """Entries added to summary.json."""
        return {}

    def static_loading(self, sim):
        """The prescribed motion per metre of loading travel (static elastic phase)."""
        raise ValueError(f"experiment {self.name!r} has no static_loading(); a static start "
                         "(static_start_fraction) is available for SCB and UCS only")

    def start_static(self, info: dict | None = None) -> None:
        """The run continues from a static solution; ``info`` is its summary entry
        (:func:`egbm.dem.static.static_start`)."""
