"""Relative local damping (no drag on steady drift) and per-particle density scaling (the
time step set by a quantile, not by the smallest particle)."""

import math

import numpy as np
import pytest

from egbm.dem.driver import run_simulation
from egbm.dem.engine import Simulation
from egbm.dem.testmodels import bonded_pairs, hex_lattice, scb_lattice
from egbm.experiments.scb import SCBExperiment

RMAX = 0.2e-3


def drifting_block(seed=0, ratio=2.0):
    """A free bonded block of ~200 disks, radii in [Rmax/ratio, Rmax]."""
    pos, _, ci, cj = hex_lattice(16, 12, RMAX)
    rad = np.random.default_rng(seed).uniform(RMAX / ratio, RMAX, len(pos))
    return bonded_pairs(pos, rad, ci, cj, ten=1e15, coh=1e15)


def centre_of_mass_velocity(sim):
    mass = sim.model.particle_density * math.pi * sim.model.particle_radius ** 2
    return (mass[:, None] * sim.vel).sum(axis=0) / mass.sum()


def fluctuation_energy(sim):
    mass = sim.model.particle_density * math.pi * sim.model.particle_radius ** 2
    dv = sim.vel - centre_of_mass_velocity(sim)
    return 0.5 * float(np.sum(mass[:, None] * dv ** 2))


@pytest.mark.parametrize("memory_periods, drag_expected", [(0.0, True), (30.0, False)])
def test_relative_damping_damps_flicker_without_dragging_the_drift(memory_periods,
                                                                    drag_expected):
    model = drifting_block()
    rng = np.random.default_rng(3)
    v0 = np.array([0.05, 0.0])  # steady drift 10x the flicker
    vel = v0 + rng.normal(0.0, 5e-3, (model.n_particles, 2))
    sim = Simulation(model, damping=0.7, velocity=vel)
    if memory_periods:
        sim.set_damping_memory(memory_periods * sim.dt)
    e0 = fluctuation_energy(sim)
    sim.run(3000)
    v_end = centre_of_mass_velocity(sim)
    # the flicker is damped either way
    assert fluctuation_energy(sim) < 0.05 * e0
    lost = 1.0 - v_end[0] / v0[0]
    if drag_expected:  # classic local damping resists the drift itself
        assert lost > 0.05
    else:
        assert abs(lost) < 0.01


def test_zero_memory_is_classic_damping_bit_for_bit():
    model = drifting_block(seed=1)
    vel = np.random.default_rng(4).normal(0.0, 1e-2, (model.n_particles, 2))
    a = Simulation(model, damping=0.7, velocity=vel)
    b = Simulation(model, damping=0.7, velocity=vel)
    b.set_damping_memory(1e-6)
    b.set_damping_memory(0.0)
    a.run(500)
    b.run(500)
    assert np.array_equal(a.pos, b.pos) and np.array_equal(a.vel, b.vel)


def test_damping_memory_refuses_bad_values():
    sim = Simulation(drifting_block())
    for bad in (-1.0, math.inf, math.nan):
        with pytest.raises(ValueError, match="damping memory"):
            sim.set_damping_memory(bad)


def scb_peak(damping_memory_transits, rate):
    model = scb_lattice(ten=1e12, coh=1e12)  # unbreakable: purely elastic loading
    exp = SCBExperiment(rate=rate, ramp_transits=3, max_disp=5e-6, cap_half_width=0.6e-3,
                        roller_radius=1e-3)
    res = run_simulation(model, exp, dt_safety=0.8, damping=0.7, record_every=100,
                         circles=False, damping_memory_transits=damping_memory_transits)
    return res.summary["quasi_static"]["rel_diff"]


def test_relative_damping_makes_fast_scb_loading_quasi_static():
    """At 0.2 m/s on a 10 mm lattice SCB the classic law's drag leaves the supports short of
    the load (measured 1.6 %); the relative law removes most of it (measured 0.09 %)."""
    classic = scb_peak(0.0, 0.2)
    relative = scb_peak(3.0, 0.2)
    assert relative < 0.005
    assert classic > 5 * relative


def test_mass_scaling_sets_dt_at_the_quantile_and_reports_added_mass():
    pos, _, ci, cj = hex_lattice(20, 15, RMAX)
    rad = np.random.default_rng(0).uniform(RMAX / 4, RMAX, len(pos))
    model = bonded_pairs(pos, rad, ci, cj, ten=1e15, coh=1e15)
    plain = Simulation(model)
    dts = plain.particle_timesteps()
    scaled = Simulation(model, mass_scaling_quantile=0.5)
    target = float(np.quantile(dts, 0.5))
    assert scaled.dt_critical == pytest.approx(target, rel=1e-9)
    assert scaled.dt_critical > 1.5 * plain.dt_critical
    mass = model.particle_density * math.pi * rad ** 2 * model.thickness
    factor = np.maximum(1.0, (target / dts) ** 2)
    assert scaled.added_mass_fraction == pytest.approx(
        float(np.sum(mass * factor) / mass.sum() - 1.0), rel=1e-9)
    assert plain.added_mass_fraction == 0.0
    # stable at the larger step: undamped energy stays bounded
    rng = np.random.default_rng(1)
    sim = Simulation(model, damping=0.0, mass_scaling_quantile=0.5,
                     velocity=rng.normal(0, 1e-2, (len(rad), 2)))
    e = sim.energies()
    e0 = e["kinetic"] + e["strain"]
    sim.run(5000)
    e = sim.energies()
    assert abs((e["kinetic"] + e["strain"]) / e0 - 1.0) < 0.02


@pytest.mark.parametrize("bad", [0.0, -0.1, 1.5])
def test_mass_scaling_refuses_bad_quantile(bad):
    with pytest.raises(ValueError, match="mass_scaling_quantile"):
        Simulation(drifting_block(), mass_scaling_quantile=bad)


def test_circle_raster_prefilter_gives_the_same_bits():
    from egbm.dem.driver import CircleRaster, circle_stress

    model = scb_lattice(ten=1e12, coh=1e12)
    rad = model.particle_radius
    exp = SCBExperiment(rate=0.2, ramp_transits=3, max_disp=5e-6, cap_half_width=0.6e-3,
                        roller_radius=1e-3)
    sim = Simulation(model, exp.boundaries(model), fixed=exp.fixed_particles(model))
    sim.run(400)
    rng = np.random.default_rng(5)
    circles = [{"id": k, "column": "c", "x_m": float(x), "y_m": float(y), "radius_m": float(r)}
               for k, (x, y, r) in enumerate(zip(rng.uniform(-4e-3, 4e-3, 12),
                                                 rng.uniform(0.5e-3, 4e-3, 12),
                                                 rng.uniform(0.2e-3, 0.8e-3, 12)))]
    raster = CircleRaster(circles, margin=0.5 * float(rad.max() - rad.min()))
    plain = circle_stress(sim, circles)
    assert np.any(plain != 0)
    assert np.array_equal(plain, circle_stress(sim, circles, near=raster))
    # and the same bits as the formula written out per circle (contact point inside, sum of
    # F_j (x) (x_j - x_i) over the circle's volume), in contact order
    from egbm.dem import kernels as K

    pos, ci, cj = sim.pos, sim.ci, sim.cj
    fx, fy = sim.cout[K.O_FX], sim.cout[K.O_FY]
    branch = pos[cj] - pos[ci]
    dist = np.hypot(branch[:, 0], branch[:, 1])
    xc = pos[ci] + (sim.radius[ci] + 0.5 * (dist - sim.radius[ci] - sim.radius[cj]))[:, None] \
        * (branch / dist[:, None])
    for k, c in enumerate(circles):
        inside = (xc[:, 0] - c["x_m"]) ** 2 + (xc[:, 1] - c["y_m"]) ** 2 <= c["radius_m"] ** 2
        vol = np.pi * c["radius_m"] ** 2 * sim.thickness
        lx, ly, f_x, f_y = branch[inside, 0], branch[inside, 1], fx[inside], fy[inside]
        assert plain[k, 0] == -np.sum(f_x * lx) / vol
        assert plain[k, 1] == -np.sum(f_y * ly) / vol
        assert plain[k, 2] == -0.5 * np.sum(f_x * ly + f_y * lx) / vol
    with pytest.raises(ValueError, match="margin"):
        CircleRaster(circles, margin=-1.0)
