"""Numerical safety on hard cases: wide radius range, stiffness contrast, every bond broken at
once, blow-up detection, and the internal particle order (outputs stay in model order)."""

import math

import numpy as np
import pytest

from egbm.dem.engine import Simulation, SimulationError
from egbm.dem.model_file import model_from_arrays
from egbm.dem.testmodels import bonded_pairs, hex_lattice

RMAX = 0.2e-3


def wide_radius_model(seed=0, ratio=4.0, nx=20, ny=15):
    """~300 disks on a triangular lattice of spacing 2 Rmax, radii uniform in
    [Rmax/ratio, Rmax], bonded to their lattice neighbours (bonds across gaps start at zero
    force, so the packing is in equilibrium)."""
    pos, _, ci, cj = hex_lattice(nx, ny, RMAX)
    rad = np.random.default_rng(seed).uniform(RMAX / ratio, RMAX, len(pos))
    return bonded_pairs(pos, rad, ci, cj, ten=1e15, coh=1e15)


def total(e):
    return e["kinetic"] + e["strain"] + e["friction"] + e["damping"] + e["bond_break"]


def test_radius_ratio_four_stable_and_dt_follows_smallest():
    model = wide_radius_model()
    rad = model.particle_radius
    assert rad.max() / rad.min() > 3.8 and model.n_particles == 300
    rng = np.random.default_rng(1)
    sim = Simulation(model, damping=0.0, velocity=rng.normal(0, 1e-2, (300, 2)),
                     spin=rng.normal(0, 50.0, 300))
    dts = sim.particle_timesteps()
    assert sim.dt_critical == pytest.approx(dts.min(), rel=0)
    # the limiting particle is one of the small ones
    assert rad[np.argmin(dts)] < 0.5 * RMAX
    e0 = total(sim.energies())
    for _ in range(10):
        sim.run(1000)
        e = sim.energies()
        assert all(math.isfinite(v) for v in e.values())
        assert abs(total(e) / e0 - 1) < 0.02  # undamped: bounded, no growth


def test_stiffness_contrast_100_dt_follows_stiffest():
    pos, rad, ci, cj = hex_lattice(16, 16, 1e-4, spacing=2.02e-4)  # bonds only
    soft = bonded_pairs(pos, rad, ci, cj, emod=0.64e9, pb_emod=0.64e9, ten=1e15, coh=1e15)
    # the same lattice with the left half 100x stiffer (quartz 64 GPa against 0.64 GPa)
    arrays = soft.arrays()
    stiff = pos[ci, 0] < pos[:, 0].mean()
    for key in ("contact_kn", "contact_ks", "pb_kn", "pb_ks"):
        arrays[key] = np.where(stiff, 100.0 * arrays[key], arrays[key])
    mixed = model_from_arrays(dict(arrays, meta_json="{}"))
    dt_soft = Simulation(soft).dt_critical
    sim = Simulation(mixed, damping=0.0, velocity=np.random.default_rng(2).normal(
        0, 1e-2, (len(rad), 2)))
    np.testing.assert_allclose(sim.dt_critical, dt_soft / 10.0, rtol=1e-9)  # sqrt(100)
    e0 = total(sim.energies())
    sim.run(10000)
    assert abs(total(sim.energies()) / e0 - 1) < 0.02


def test_every_bond_broken_at_once_stays_finite_and_bounded():
    pos, rad, ci, cj = hex_lattice(20, 15, 1e-4, spacing=1.98e-4)  # 1 % overlaps: locked in
    # strengths tiny (1 Pa) and no friction angle, so compression does not strengthen them
    model = bonded_pairs(pos, rad, ci, cj, ten=1.0, coh=1.0, fa_deg=0.0)
    rng = np.random.default_rng(3)
    sim = Simulation(model, damping=0.0, velocity=rng.normal(0, 1e-2, (len(rad), 2)))
    sim.run(1)  # step 0 takes no increment (fresh start): forces of the locked-in overlaps
    e0 = total(sim.energies())
    assert sim.energies()["strain"] > 0.9 * e0  # the 1 % overlaps hold most of the energy
    sim.run(1)  # every bond breaks in step 1
    assert sim.broken_count() == model.n_contacts
    assert np.all(sim.brk_step_p == 1)
    sim.run(5000)  # the overlapping disks push apart: linear contacts only
    e = sim.energies()
    assert all(math.isfinite(v) for v in e.values())
    assert np.all(np.isfinite(sim.pos)) and np.all(np.isfinite(sim.vel))
    # no energy created: what is left plus what friction took equals the start (the bonds
    # held nothing at installation, so bond_break is ~0)
    assert total(e) <= 1.01 * e0
    assert e["bond_break"] < 1e-6 * e0


def test_blow_up_names_step_and_model_particle():
    model = wide_radius_model(nx=10, ny=10)
    sim = Simulation(model, damping=0.7)
    assert not np.array_equal(sim._perm, np.arange(sim.n))  # reordered internally
    sim.run(10)
    sim.set_particle_velocity(37, (np.nan, 0.0))
    with pytest.raises(SimulationError, match=r"step 11: particle 37 .*non-finite"):
        sim.run(100)
    sim = Simulation(model, damping=0.7)
    sim.set_particle_velocity(12, (0.0, 1e5), 0.0)  # one step travels far beyond its radius
    with pytest.raises(SimulationError, match=r"step 1: particle 12 "):
        sim.run(100)


def test_internal_order_does_not_change_results():
    pos, rad, ci, cj = hex_lattice(24, 20, 1e-4, jitter=0.02e-4, seed=5)
    model = bonded_pairs(pos, rad, ci, cj, ten=1e15, coh=1e15)
    row = np.round(pos[:, 1] / (1e-4 * math.sqrt(3))).astype(int)
    runs = []
    for reorder in (False, True):
        # undamped: local damping switches with sign(v), which turns round-off near v = 0
        # into O(alpha F dt) differences (chaotic, not wrong)
        sim = Simulation(model, damping=0.0, fixed=row == 0, reorder=reorder)
        sim.set_particle_velocity(np.flatnonzero(row == row.max()), (0.3, -0.2), 0.0)
        sim.run(3000)
        runs.append(sim)
    a, b = runs
    assert not np.array_equal(b._perm, np.arange(b.n))
    # same physics; only the summation order of contact forces differs (round-off)
    np.testing.assert_allclose(a.pos, b.pos, rtol=0, atol=1e-12 * 1e-4)
    np.testing.assert_allclose(a.force, b.force, rtol=1e-6, atol=1e-9 * np.abs(a.force).max())
    # persistent contacts are stored grouped and in internal order: compare in model order
    ha = a.kh_p[np.argsort(a.p_order)]
    hb = b.kh_p[np.argsort(b.p_order)]
    np.testing.assert_allclose(ha, hb, rtol=1e-6, atol=1e-9 * np.abs(ha).max())
    np.testing.assert_array_equal(b.p_ci[np.argsort(b.p_order)], model.contact_i)
    np.testing.assert_array_equal(b.p_cj[np.argsort(b.p_order)], model.contact_j)
    np.testing.assert_array_equal(a.contact_state_model_order(),
                                  b.contact_state_model_order())
