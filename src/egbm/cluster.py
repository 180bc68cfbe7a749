"""Job sizes for a cluster scheduler: memory and wall time of the heavy steps from the model size.

Snakemake passes a rule's ``threads`` and ``resources: mem_mb, runtime`` to the Slurm executor
(``sbatch --cpus-per-task/--mem/-t``), so every heavy rule declares them from the functions here.
A job that asks too little is killed; one that asks far too much waits long in the queue. The
estimates are upper bounds built from measured costs times a safety factor, and grow with
Snakemake's ``attempt`` so that the profile's retry gets more.

Measured costs (2-core machine, numba kernels, one thread; see docs/slurm.md):

* DEM step: 1.25e-7 s per particle per step on SCB packings of 851 and 13,588 particles.
* Critical time step of a carved SCB packing: ``C r_min sqrt(rho / E)`` with C = 0.43 (851
  particles) and 0.39 (13,588); :data:`DT_CRITICAL_COEFFICIENT` takes 0.35 (more steps: safe).
* Packing genesis: 2.1 s for 875 particles, 13.5 s for 3,471, 50 s for 13,633 (~3.7 ms each);
  peak memory about 240 MB at every size (the Python process dominates).

Units: SI inside (m, s, Pa, kg/m^3); :func:`scb_resources` and :func:`packing_resources` read the
workflow's config, which speaks the paper's units, and convert at that edge.
"""

from __future__ import annotations

import math
import os
from collections.abc import Mapping

#: Seconds per particle per DEM step on one thread (measured 1.25e-7, rounded up).
DEM_SECONDS_PER_PARTICLE_STEP = 1.5e-7
#: Critical time step coefficient C in dt_crit = C r_min sqrt(rho/E) (measured 0.39-0.43).
DT_CRITICAL_COEFFICIENT = 0.35
#: Seconds per particle of packing genesis (measured 2.4-3.9e-3).
GENESIS_SECONDS_PER_PARTICLE = 4.0e-3
#: Fraction of ideal speed-up each thread past the first adds (numba prange loops).
PARALLEL_EFFICIENCY = 0.7
#: Below this many particles the DEM runs its serial kernels whatever the thread count
#: (docs/decisions/dem.md), so extra threads buy nothing.
PARALLEL_MIN_PARTICLES = 4000
#: Particles per thread below which another thread is not worth its share of the queue.
PARTICLES_PER_THREAD = 3000
#: Multiplier on the measured run time: boundary contacts, bond breaking, recording, checkpoints,
#: slower or shared cluster cores.
RUNTIME_SAFETY = 3.0
#: Memory of one egbm process before any model is loaded [MB] (interpreter, numpy, numba, pandas).
BASE_MEMORY_MB = 1000
#: Memory per particle [MB]: arrays of particles, ~2 contacts each, histories and crack log
#: (measured ~6 KB per particle for the kernels' arrays, taken x3).
MEMORY_MB_PER_PARTICLE = 0.02
#: Shortest wall time asked for [min] (job start-up, numba cache loading, writing outputs).
MIN_RUNTIME_MIN = 10
#: Wall times are rounded up to a multiple of this many minutes.
RUNTIME_STEP_MIN = 5


def _check_positive(**values: float) -> None:
    for name, value in values.items():
        if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
            raise ValueError(f"{name} must be a positive finite number, got {value!r}")


def _check_count(name: str, value: int, minimum: int = 1) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value < minimum:
        raise ValueError(f"{name} must be an integer >= {minimum}, got {value!r}")
    return value


def _minutes(seconds: float) -> int:
    """Wall time in whole minutes: at least MIN_RUNTIME_MIN, rounded up to RUNTIME_STEP_MIN."""
    minutes = max(MIN_RUNTIME_MIN, math.ceil(seconds / 60.0))
    return int(math.ceil(minutes / RUNTIME_STEP_MIN) * RUNTIME_STEP_MIN)


def estimate_particle_count(*, radius: float, notch_length: float, notch_width: float,
                            r_min: float, size_ratio: float, porosity: float = 0.16) -> int:
    """Expected number of particles in a carved SCB packing (before the model file exists).

    Parameters
    ----------
    radius : float
        SCB radius R [m].
    notch_length, notch_width : float
        Notch length and slot width [m] (the notch area is removed).
    r_min : float
        Minimum particle radius [m]; radii are uniform in [r_min, size_ratio r_min].
    size_ratio : float
        R_max / R_min, >= 1.
    porosity : float
        Porosity of the packing, in [0, 1) (genesis default 0.16).

    Returns
    -------
    int
        Particle count; within 2 % of genesis for r_min = 0.09 and 0.36 mm.
    """
    _check_positive(radius=radius, notch_length=notch_length, notch_width=notch_width,
                    r_min=r_min, size_ratio=size_ratio)
    if size_ratio < 1:
        raise ValueError(f"size_ratio must be >= 1, got {size_ratio}")
    if not 0 <= porosity < 1:
        raise ValueError(f"porosity must lie in [0, 1), got {porosity}")
    area = 0.5 * math.pi * radius**2 - notch_length * notch_width
    r_max = size_ratio * r_min
    # E[r^2] for r uniform on [r_min, r_max] (the limit r_min^2 when they coincide).
    mean_r2 = ((r_max**3 - r_min**3) / (3 * (r_max - r_min)) if r_max > r_min else r_min**2)
    return max(1, round((1 - porosity) * area / (math.pi * mean_r2)))


def model_particle_count(path: str | os.PathLike) -> int:
    """Number of particles in an egbm model or packing NPZ (reads only ``particle_radius``)."""
    from egbm.formats import particle_count

    return particle_count(path)


def dem_step_bound(*, r_min: float, max_displacement: float, rate: float, dt_safety: float,
                   density: float, modulus: float, density_scale: float = 1.0) -> int:
    """Upper bound on the DEM steps of a displacement-controlled test.

    The run stops at the latest when the loading roller has travelled ``max_displacement``;
    the step is ``dt_safety x C r_min sqrt(density_scale density / modulus)``.

    Parameters
    ----------
    r_min : float
        Smallest particle radius [m].
    max_displacement : float
        Hard stop on roller travel [m].
    rate : float
        Roller velocity [m/s].
    dt_safety : float
        Fraction of the critical time step, in (0, 1].
    density : float
        Lightest mineral density [kg/m^3] (lighter means a smaller step).
    modulus : float
        Stiffest contact or bond modulus [Pa] (stiffer means a smaller step).
    density_scale : float
        Uniform mass scaling factor (the step grows with its square root).

    Returns
    -------
    int
        Number of steps.
    """
    _check_positive(r_min=r_min, max_displacement=max_displacement, rate=rate,
                    dt_safety=dt_safety, density=density, modulus=modulus,
                    density_scale=density_scale)
    dt = dt_safety * DT_CRITICAL_COEFFICIENT * r_min * math.sqrt(density_scale * density / modulus)
    return int(math.ceil(max_displacement / (rate * dt)))


def dem_resources(*, n_particles: int, n_steps: int, threads: int = 1,
                  attempt: int = 1) -> dict[str, int]:
    """Slurm job size of one DEM run.

    Parameters
    ----------
    n_particles : int
        Particles in the model.
    n_steps : int
        Steps the run may take (e.g. :func:`dem_step_bound`).
    threads : int
        Threads the rule runs with (its ``threads``).
    attempt : int
        Snakemake's attempt number (1 on the first try); memory and time scale with it.

    Returns
    -------
    dict
        ``{"mem_mb": int, "runtime": int}``: memory [MB] and wall time [min].
    """
    _check_count("n_particles", n_particles)
    _check_count("n_steps", n_steps)
    _check_count("threads", threads)
    _check_count("attempt", attempt)
    speedup = 1 + PARALLEL_EFFICIENCY * (threads - 1) if n_particles >= PARALLEL_MIN_PARTICLES else 1
    seconds = RUNTIME_SAFETY * DEM_SECONDS_PER_PARTICLE_STEP * n_particles * n_steps / speedup
    mem_mb = BASE_MEMORY_MB + MEMORY_MB_PER_PARTICLE * n_particles
    return {"mem_mb": int(math.ceil(mem_mb * attempt)), "runtime": _minutes(seconds * attempt)}


def dem_threads(*, n_particles: int, max_threads: int = 8) -> int:
    """Threads worth asking for a DEM run of ``n_particles``: 1 below
    :data:`PARALLEL_MIN_PARTICLES` (serial kernels), else one per :data:`PARTICLES_PER_THREAD`
    particles, at most ``max_threads``."""
    _check_count("n_particles", n_particles)
    _check_count("max_threads", max_threads)
    if n_particles < PARALLEL_MIN_PARTICLES:
        return 1
    return max(1, min(max_threads, n_particles // PARTICLES_PER_THREAD))


def genesis_resources(*, n_particles: int, attempt: int = 1) -> dict[str, int]:
    """Slurm job size of packing genesis (single-threaded FIRE relaxation).

    Returns ``{"mem_mb": int, "runtime": int}`` (MB, minutes), scaled by ``attempt``.
    """
    _check_count("n_particles", n_particles)
    _check_count("attempt", attempt)
    seconds = RUNTIME_SAFETY * GENESIS_SECONDS_PER_PARTICLE * n_particles
    mem_mb = BASE_MEMORY_MB + MEMORY_MB_PER_PARTICLE * n_particles
    return {"mem_mb": int(math.ceil(mem_mb * attempt)), "runtime": _minutes(seconds * attempt)}


def _stiffest_and_lightest(config: Mapping) -> tuple[float, float]:
    """(largest modulus [Pa], smallest density [kg/m^3]) over the configured minerals."""
    minerals = config["microparameters"]["minerals"]
    modulus = max(max(m["contact_modulus_gpa"], m["pb_modulus_gpa"]) for m in minerals.values())
    density = min(m["density_kg_m3"] for m in minerals.values())
    return modulus * 1e9, float(density)


def scb_particle_count(config: Mapping) -> int:
    """Expected particles of the SCB model from the workflow config (paper units)."""
    scb, particles = config["scb"], config["particles"]
    return estimate_particle_count(
        radius=0.5 * scb["diameter_mm"] * 1e-3, notch_length=scb["notch_length_mm"] * 1e-3,
        notch_width=scb["notch_width_mm"] * 1e-3, r_min=particles["r_min_mm"] * 1e-3,
        size_ratio=particles["size_ratio"])


def _scb_particles(config: Mapping, model_path) -> int:
    if model_path is not None and os.path.exists(model_path):
        return model_particle_count(model_path)
    return scb_particle_count(config)


def scb_threads(config: Mapping, *, model_path: str | os.PathLike | None = None,
                max_threads: int = 8) -> int:
    """Threads for one SCB simulation (see :func:`dem_threads`), from the config (paper units)
    or, when it exists, the model file."""
    return dem_threads(n_particles=_scb_particles(config, model_path), max_threads=max_threads)


def scb_resources(config: Mapping, *, model_path: str | os.PathLike | None = None,
                  threads: int = 1, attempt: int = 1) -> dict[str, int]:
    """Job size of one SCB simulation from the workflow config (paper units).

    Parameters
    ----------
    config : mapping
        The validated workflow config (keys scb, particles, microparameters, dem, loading).
    model_path : path, optional
        The model file; when it exists its particle count is used, else the estimate.
    threads, attempt : int
        The rule's threads and Snakemake's attempt.

    Returns
    -------
    dict
        ``{"mem_mb": int, "runtime": int}`` (MB, minutes).
    """
    n_particles = _scb_particles(config, model_path)
    modulus, density = _stiffest_and_lightest(config)
    n_steps = dem_step_bound(
        r_min=config["particles"]["r_min_mm"] * 1e-3,
        max_displacement=config["loading"]["max_displacement_mm"] * 1e-3,
        rate=config["loading"]["rate_m_s"], dt_safety=config["dem"]["timestep_safety"],
        density=density, modulus=modulus, density_scale=config["dem"]["density_scale"])
    return dem_resources(n_particles=n_particles, n_steps=n_steps, threads=threads,
                         attempt=attempt)


def packing_resources(config: Mapping, *, attempt: int = 1) -> dict[str, int]:
    """Job size of the packing genesis for the configured particle size (paper units)."""
    return genesis_resources(n_particles=scb_particle_count(config), attempt=attempt)


# ------------------------------------------------------------------ job priorities
# Scheduling only: no job's output depends on them (docs/decisions/workflow.md). On two cores a
# study ends when its last long run ends, so the runs go first and the longest chains first; the
# cheap jobs that unlock runs go before the runs, and the analyses, movies, tables and figures
# (seconds each) fill the cores whenever no run is ready.

#: the calibration and the jobs it waits for (its photo, segmentation, model build, the packing and
#: the thin-section statistics): every study model waits for the calibration
PRIORITY_CALIBRATION_PATH = 40
#: the other model builds with the photos, segmentations and grain maps they wait for, the
#: calibrated study models and their variants (1-10 s each): every run waits for one
PRIORITY_UNLOCKS_RUN = 30
#: a run with more work behind it: a DFN-on run whose DFN-off run waits for its branch point,
#: that DFN-off run, and the alpha_m variants (explicit runs from zero)
PRIORITY_RUN_CHAIN = 20
#: a DFN-on run with nothing after it
PRIORITY_RUN = 10


def run_priority(variant: str, specimen_variants) -> int:
    """Snakemake priority of the run of ``variant``, given every variant the study runs of the
    same specimen (``specimen_variants``, e.g. ["dfn-on", "dfn-off"])."""
    if variant != "dfn-on" or len(list(specimen_variants)) > 1:
        return PRIORITY_RUN_CHAIN
    return PRIORITY_RUN
