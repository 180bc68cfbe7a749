"""egbm.cluster: job sizes for the Slurm executor, checked against the real packing and engine."""

import math

import numpy as np
import pytest

from egbm import cluster
from egbm.config import load_config

R_MIN = 0.36e-3
SCB = dict(radius=25e-3, notch_length=12.5e-3, notch_width=4 * R_MIN)


@pytest.fixture(scope="module")
def quick_packing():
    from egbm.specimen.genesis import make_packing

    return make_packing(r_min=R_MIN, r_max=2 * R_MIN, seed=11, **SCB)


def test_particle_estimate_matches_genesis(quick_packing):
    estimate = cluster.estimate_particle_count(r_min=R_MIN, size_ratio=2.0, **SCB)
    actual = len(quick_packing.radius)
    assert abs(estimate - actual) / actual < 0.05, (estimate, actual)


def test_step_bound_is_conservative_for_a_real_packing(quick_packing):
    from egbm.dem.engine import Simulation
    from egbm.dem.testmodels import bonded_pairs
    from egbm.specimen.genesis import contact_pairs

    ci, cj = contact_pairs(quick_packing.pos, quick_packing.radius, gap=0.05 * R_MIN)
    sim = Simulation(bonded_pairs(quick_packing.pos, quick_packing.radius, ci, cj,
                                  emod=64e9, pb_emod=64e9, density=2650.0), dt_safety=0.4)
    travel, rate = 0.5e-3, 0.2
    actual_steps = travel / (rate * sim.dt)
    bound = cluster.dem_step_bound(r_min=float(quick_packing.radius.min()),
                                   max_displacement=travel, rate=rate, dt_safety=0.4,
                                   density=2650.0, modulus=64e9)
    # An upper bound, but not a wild one (the queue punishes asking for far too much).
    assert actual_steps <= bound <= 2.0 * actual_steps


def test_step_bound_scaling():
    base = dict(r_min=1e-4, max_displacement=5e-4, rate=0.05, dt_safety=0.4, density=2650.0,
                modulus=64e9)
    n = cluster.dem_step_bound(**base)
    assert cluster.dem_step_bound(**{**base, "r_min": 5e-5}) == pytest.approx(2 * n, rel=1e-6)
    assert cluster.dem_step_bound(**base, density_scale=4.0) == pytest.approx(n / 2, rel=1e-6)
    assert cluster.dem_step_bound(**{**base, "rate": 0.1}) == pytest.approx(n / 2, rel=1e-6)


def test_dem_resources_grow_with_the_model_and_shrink_with_threads():
    small = cluster.dem_resources(n_particles=1_000, n_steps=3_000_000)
    large = cluster.dem_resources(n_particles=14_000, n_steps=3_000_000)
    assert large["mem_mb"] > small["mem_mb"] and large["runtime"] > small["runtime"]
    four = cluster.dem_resources(n_particles=14_000, n_steps=3_000_000, threads=4)
    assert four["runtime"] < large["runtime"] and four["mem_mb"] == large["mem_mb"]
    # The bound is the measured cost times the safety factor, in whole 5-minute blocks.
    expected_s = (cluster.RUNTIME_SAFETY * cluster.DEM_SECONDS_PER_PARTICLE_STEP
                  * 14_000 * 3_000_000)
    assert large["runtime"] % cluster.RUNTIME_STEP_MIN == 0
    assert expected_s / 60 <= large["runtime"] < expected_s / 60 + cluster.RUNTIME_STEP_MIN


def test_retry_asks_for_more_and_tiny_jobs_get_the_floor():
    first = cluster.dem_resources(n_particles=14_000, n_steps=3_000_000, attempt=1)
    second = cluster.dem_resources(n_particles=14_000, n_steps=3_000_000, attempt=2)
    assert second["mem_mb"] >= 2 * first["mem_mb"] - 1
    assert second["runtime"] >= 2 * first["runtime"] - cluster.RUNTIME_STEP_MIN
    tiny = cluster.dem_resources(n_particles=10, n_steps=10)
    assert tiny["runtime"] == cluster.MIN_RUNTIME_MIN
    assert all(isinstance(v, int) for v in tiny.values())


@pytest.mark.parametrize("kwargs, name", [
    (dict(n_particles=0, n_steps=10), "n_particles"),
    (dict(n_particles=10, n_steps=-1), "n_steps"),
    (dict(n_particles=10, n_steps=10, threads=0), "threads"),
    (dict(n_particles=10, n_steps=10, attempt=1.5), "attempt"),
])
def test_bad_sizes_are_refused_by_name(kwargs, name):
    with pytest.raises(ValueError, match=name):
        cluster.dem_resources(**kwargs)


def test_bad_physics_refused():
    with pytest.raises(ValueError, match="rate"):
        cluster.dem_step_bound(r_min=1e-4, max_displacement=5e-4, rate=0.0, dt_safety=0.4,
                               density=2650.0, modulus=64e9)
    with pytest.raises(ValueError, match="size_ratio"):
        cluster.estimate_particle_count(r_min=R_MIN, size_ratio=0.5, **SCB)


def test_scb_resources_use_the_model_file_when_it_exists(tmp_path):
    cfg = load_config("config/config.yaml", "config/profiles/quick.yaml")
    estimated = cluster.scb_resources(cfg)
    model = tmp_path / "model.npz"
    np.savez(model, particle_radius=np.full(50_000, R_MIN))
    from_file = cluster.scb_resources(cfg, model_path=model)
    assert cluster.model_particle_count(model) == 50_000
    assert from_file["mem_mb"] == math.ceil(cluster.BASE_MEMORY_MB
                                            + cluster.MEMORY_MB_PER_PARTICLE * 50_000)
    assert from_file["runtime"] > estimated["runtime"]
    missing = cluster.scb_resources(cfg, model_path=tmp_path / "not-yet.npz")
    assert missing == estimated
    np.savez(tmp_path / "other.npz", something=np.zeros(3))
    with pytest.raises(ValueError, match="particle_radius"):
        cluster.model_particle_count(tmp_path / "other.npz")


def test_paper_profile_needs_far_more_than_quick():
    paper = load_config("config/config.yaml")
    quick = load_config("config/config.yaml", "config/profiles/quick.yaml")
    assert cluster.scb_particle_count(paper) > 10 * cluster.scb_particle_count(quick)
    p, q = cluster.scb_resources(paper, threads=4), cluster.scb_resources(quick, threads=4)
    assert p["runtime"] > q["runtime"] and p["mem_mb"] > q["mem_mb"]
    assert cluster.packing_resources(paper)["mem_mb"] > cluster.packing_resources(quick)["mem_mb"]


def test_threads_only_where_the_parallel_kernels_run():
    assert cluster.dem_threads(n_particles=cluster.PARALLEL_MIN_PARTICLES - 1) == 1
    assert cluster.dem_threads(n_particles=14_000) == 4
    assert cluster.dem_threads(n_particles=1_000_000, max_threads=6) == 6
    small_1 = cluster.dem_resources(n_particles=1_000, n_steps=10_000_000, threads=1)
    small_4 = cluster.dem_resources(n_particles=1_000, n_steps=10_000_000, threads=4)
    assert small_1 == small_4  # serial kernels: more threads do not shorten the run
    quick = load_config("config/config.yaml", "config/profiles/quick.yaml")
    paper = load_config("config/config.yaml")
    assert cluster.scb_threads(quick) == 1 and cluster.scb_threads(paper) == 4
