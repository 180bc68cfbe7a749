"""Verification 2 (lattice E and nu) and 3 (energy conservation, second order, damping)."""

import math

import numpy as np

from egbm.dem.engine import Simulation
from egbm.dem.testmodels import bonded_pairs, hex_lattice

R = 1e-4


def lattice_sim(nx, ny, *, spacing=None, damping=0.7, fixed=None, jitter=0.0, **kw):
    pos, rad, ci, cj = hex_lattice(nx, ny, R, spacing=spacing, jitter=jitter)
    # bonds only: the linear part is made negligible so that the lattice stays linear
    model = bonded_pairs(pos, rad, ci, cj, emod=1.0, ten=1e15, coh=1e15, pb_kratio=3.0)
    return model, Simulation(model, damping=damping, dt_safety=0.5, fixed=fixed, **kw)


def test_lattice_modulus_and_poisson_ratio():
    nx, ny = 16, 40
    pos, _, _, _ = hex_lattice(nx, ny, R)
    row = np.round(pos[:, 1] / (R * math.sqrt(3))).astype(int)
    fixed = (row == 0) | (row == ny - 1)
    model, sim = lattice_sim(nx, ny, fixed=fixed)
    top = row == ny - 1
    height = pos[:, 1].max()
    strain_rate = -2.0  # 1/s, compression
    steps = 3000
    sim.set_particle_velocity(np.flatnonzero(top), (0.0, strain_rate * height))
    sim.run(steps)
    sim.set_particle_velocity(np.flatnonzero(top), (0.0, 0.0))
    sim.run(12000)  # relax to static equilibrium
    # interior region away from the clamped ends and the free edges
    x0 = pos[:, 0]
    inner = ((row > ny // 4) & (row < 3 * ny // 4) & (x0 > 4 * R) & (x0 < 2 * R * (nx - 3)))
    disp = sim.pos - model.particle_pos
    design = np.column_stack([x0[inner], pos[inner, 1], np.ones(inner.sum())])
    gx, *_ = np.linalg.lstsq(design, disp[inner, 0], rcond=None)
    gy, *_ = np.linalg.lstsq(design, disp[inner, 1], rcond=None)
    exx, eyy = gx[0], gy[1]
    # stress: sum of F (x) L over contacts with both ends inside, area of the particles' cells
    ci, cj = sim.p_ci, sim.p_cj
    both = inner[ci] & inner[cj]
    branch = sim.pos[cj[both]] - sim.pos[ci[both]]
    f = sim.cout[:2, :sim.n_persistent][:, both].T  # force on j
    cell = 2 * math.sqrt(3) * R**2  # area per particle of a triangular lattice of spacing 2R
    # each interior particle has 3 contacts' worth of pairs; count pairs with both ends inside
    stress = -(f[:, :, None] * branch[:, None, :]).sum(0) / (cell * inner.sum())
    # correct for the pairs lost at the region's border: use the bond count ratio
    stress *= 3 * inner.sum() / both.sum()
    sxx, syy = stress[0, 0], stress[1, 1]
    # plane stress, isotropic: E exx + nu syy = sxx and E eyy + nu sxx = syy
    e_mod, nu = np.linalg.solve(np.array([[exx, syy], [eyy, sxx]]), np.array([sxx, syy]))
    kbar = 64e9 / (2 * R)
    area = 2 * R
    kn, ks = kbar * area, kbar * area / 3.0
    e_ref = 2 * math.sqrt(3) * kn * (kn + ks) / (1.0 * (3 * kn + ks))
    nu_ref = (kn - ks) / (3 * kn + ks)
    assert eyy < 0 < exx
    np.testing.assert_allclose(e_mod, e_ref, rtol=0.01)
    np.testing.assert_allclose(nu, nu_ref, rtol=0.01)


def _energy_run(dt_factor, steps, damping=0.0, seed=3):
    pos, rad, ci, cj = hex_lattice(6, 6, R, spacing=2.02 * R)  # bonds only, no contacts close
    model = bonded_pairs(pos, rad, ci, cj, ten=1e15, coh=1e15)
    rng = np.random.default_rng(seed)
    vel = rng.normal(0, 1e-3, (len(rad), 2))
    sim = Simulation(model, damping=damping, dt_safety=0.4, velocity=vel,
                     spin=rng.normal(0, 10.0, len(rad)))
    sim.set_dt(sim.dt * dt_factor)
    totals = []
    chunk = max(1, int(50 / dt_factor))
    for _ in range(steps // chunk):
        sim.run(chunk)
        e = sim.energies()
        totals.append(e["kinetic"] + e["strain"])
    return np.array(totals), sim


def test_energy_conserved_without_drift():
    totals, _ = _energy_run(0.5, 100_000)  # safety 0.2: (omega dt)^2 error below 0.1 %
    ref = totals[0]
    assert np.max(np.abs(totals - ref)) / ref < 1e-3
    # no secular growth: the last tenth does not sit above the first tenth
    tenth = len(totals) // 10
    assert abs(totals[-tenth:].mean() - totals[:tenth].mean()) / ref < 2e-4


def test_energy_error_second_order():
    steps = 20_000
    e1, _ = _energy_run(1.0, steps)
    e2, _ = _energy_run(0.5, 2 * steps)
    err1 = np.max(np.abs(e1 - e1[0]))
    err2 = np.max(np.abs(e2 - e2[0]))
    assert 3.0 < err1 / err2 < 5.0, err1 / err2


def test_damped_energy_falls_monotonically():
    totals, sim = _energy_run(1.0, 20_000, damping=0.7)
    assert np.all(np.diff(totals) <= 1e-12 * totals[0])
    assert totals[-1] < 0.05 * totals[0]
    e = sim.energies()
    np.testing.assert_allclose(e["kinetic"] + e["strain"] + e["damping"], _initial(sim),
                               rtol=1e-2)  # quadrature of the damping work


def _initial(sim):
    totals, _ = _energy_run(1.0, 50)
    return totals[0]
