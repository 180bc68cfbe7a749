"""Verification 4 (smooth joint), 5 (hardest time step) and 6 (determinism, threads)."""

import math
from pathlib import Path

import numba
import numpy as np
import pytest

from egbm.dem.engine import Simulation, SimulationError
from egbm.dem.model_file import MODEL_SJOINT
from egbm.dem.testmodels import bonded_pairs, hex_lattice

R = 1e-4
KBAR = 64e9 / (2 * R)
AREA = 2 * R


def joint_pair(normal, offset, **kw):
    pos = np.array([[0.0, 0.0], offset])
    return bonded_pairs(pos, [R, R], [0], [1], model=MODEL_SJOINT, sj_normal=[normal], **kw)


@pytest.mark.parametrize("offset", [(2 * R, 0.0), (1.6 * R, 1.2 * R), (0.3 * R, 1.95 * R)])
def test_joint_force_follows_joint_normal(offset):
    ang = math.radians(35.0)
    nrm = np.array([math.cos(ang), math.sin(ang)])
    tan = np.array([-nrm[1], nrm[0]])
    model = joint_pair(nrm, offset, ten=1e15, coh=1e15)
    for direction, k_expected in ((-nrm, 0.6 * KBAR * AREA), (tan, 0.8 * KBAR * AREA)):
        sim = Simulation(model, damping=0.0, fixed=[True, True])
        sim.set_particle_velocity(1, direction * 1e-3)
        sim.run(50)
        sim.set_particle_velocity(1, (0.0, 0.0))
        sim.run(1)
        force = -sim.force[0]  # on particle 1
        moved = sim.pos[1] - model.particle_pos[1]
        along = moved @ direction
        np.testing.assert_allclose(force @ direction, -k_expected * along, rtol=1e-6)
        other = tan if direction is not tan else nrm
        assert abs(force @ other) < 1e-9 * abs(force @ direction)


def test_broken_joint_slides_at_coulomb_limit():
    nrm = np.array([0.0, 1.0])
    model = joint_pair(nrm, (0.5 * R, 1.9 * R), ten=14e6, coh=13e6, sj_mu=1.2)
    sim = Simulation(model, damping=0.0, fixed=[True, True])
    sim.set_particle_velocity(1, (0.0, -1e-3))  # compress across the joint
    sim.run(300)
    sim.set_particle_velocity(1, (2e-2, 0.0))  # then shear along it
    for _ in range(2000):
        sim.run(10)
        if sim.broken_count():
            break
    assert sim.cstate_p[0] == 2
    fn_break, fs_break = sim.brk_p[5, 0], sim.brk_p[6, 0]
    expected = (13e6 + fn_break / AREA * math.tan(math.radians(30))) * AREA
    np.testing.assert_allclose(abs(fs_break), expected, rtol=5e-3)
    sim.run(500)
    fn, fs = sim.contact_history("joint_fn")[0], sim.contact_history("joint_fs")[0]
    assert fn > 0
    np.testing.assert_allclose(abs(fs), 1.2 * fn, rtol=1e-12)


def test_joint_disks_pass_through_each_other():
    nrm = np.array([0.0, 1.0])
    model = joint_pair(nrm, (-2.5 * R, 1.95 * R), ten=1e3, coh=1e3, sj_mu=0.3)
    sim = Simulation(model, damping=0.0, dt_safety=0.4, fixed=[True, False],
                     velocity=[[0, 0], [5.0, -0.01]])
    energy0 = 0.5 * sim.mass[1] * (5.0**2 + 0.01**2)
    sim.run(20000)  # particle 1 slides across and through particle 0
    assert sim.cstate_p[0] in (1, 2)
    assert sim.pos[1, 0] > 2.5 * R  # it went past the centre of particle 0
    e = sim.energies()
    total = e["kinetic"] + e["strain"] + e["friction"] + e["bond_break"]
    assert total < 1.01 * energy0 + 1e-3 * energy0  # no energy created


def hardest_model(kratio=1.0):
    """The stiffest time-step case of the study: a quartz R_min ball with six R_min bonded
    neighbours (the most a ball of the smallest radius can have)."""
    r = 0.09e-3
    ang = np.arange(6) * math.pi / 3
    pos = np.vstack([[0.0, 0.0], np.column_stack([2 * r * np.cos(ang), 2 * r * np.sin(ang)])])
    ci = np.zeros(6, np.int32)
    cj = np.arange(1, 7, dtype=np.int32)
    return bonded_pairs(pos, np.full(7, r), ci, cj, kratio=kratio, pb_kratio=kratio,
                        ten=1e15, coh=1e15, density=2650.0)


def _config_safety():
    import yaml

    cfg = Path(__file__).resolve().parents[2] / "config" / "config.yaml"
    return float(yaml.safe_load(cfg.read_text())["dem"]["timestep_safety"])


@pytest.mark.parametrize("safety", sorted({0.4, _config_safety()}))
def test_hardest_timestep_stable_at_default_safety(safety):
    model = hardest_model()
    fixed = np.ones(7, bool)
    fixed[0] = False
    rng = np.random.default_rng(0)
    sim = Simulation(model, damping=0.0, dt_safety=safety, fixed=fixed)
    # the estimate reproduces contact-laws.md: rotation limits, below the translational value
    assert sim.dt_critical < 1.2e-8
    sim.set_particle_velocity(0, rng.normal(0, 1e-3, 2), 50.0)
    sim.run(20)
    e0 = sim.energies()
    sim.run(20000)
    e1 = sim.energies()
    # no damping: what the linear parts' friction took plus what is left equals the start
    total0 = e0["kinetic"] + e0["strain"] + e0["friction"]
    total1 = e1["kinetic"] + e1["strain"] + e1["friction"]
    assert abs(total1 / total0 - 1) < 0.02


def test_safety_above_limit_refused_and_blowup_detected():
    model = hardest_model()
    with pytest.raises(ValueError, match="dt_safety"):
        Simulation(model, dt_safety=1.5)
    fixed = np.ones(7, bool)
    fixed[0] = False
    sim = Simulation(model, damping=0.0, fixed=fixed)
    with pytest.raises(ValueError, match="critical"):
        sim.set_dt(2.5 * sim.dt_critical)
    # the estimate counts the linear parts' shear stiffness, which carries nothing at zero
    # overlap; the true limit of this cluster is 2 sqrt(2) x the estimate, so go above it
    sim.set_dt(3.5 * sim.dt_critical, unsafe=True)
    sim.set_particle_velocity(0, (1e-4, 0.0), 1.0)
    with pytest.raises(SimulationError, match=r"step \d+: particle 0"):
        sim.run(5000)


def _loaded_lattice(parallel):
    pos, rad, ci, cj = hex_lattice(30, 30, R, jitter=0.02 * R, seed=1)
    model = bonded_pairs(pos, rad, ci, cj, ten=5e6, coh=5e6)
    row = np.round(pos[:, 1] / (R * math.sqrt(3))).astype(int)
    fixed = (row == 0) | (row == 29)
    sim = Simulation(model, damping=0.7, fixed=fixed, parallel=parallel)
    sim.set_particle_velocity(np.flatnonzero(row == 29), (0.0, 0.5))
    sim.run(3000)
    return sim


def test_same_inputs_same_outputs_any_thread_count():
    a = _loaded_lattice(False)
    b = _loaded_lattice(False)
    assert a.broken_count() > 0  # the comparison covers bond breaks
    np.testing.assert_array_equal(a.pos, b.pos)
    old = numba.get_num_threads()
    try:
        numba.set_num_threads(min(2, numba.config.NUMBA_NUM_THREADS))
        c = _loaded_lattice(True)
    finally:
        numba.set_num_threads(old)
    np.testing.assert_array_equal(a.cstate_p, c.cstate_p)
    np.testing.assert_allclose(a.pos, c.pos, rtol=0, atol=1e-15 * R)
    np.testing.assert_array_equal(a.brk_step_p, c.brk_step_p)
