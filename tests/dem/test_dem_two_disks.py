"""Verification 1: two bonded disks against the closed-form stiffness and strength."""

import math

import numpy as np
import pytest

from egbm.dem.engine import Simulation
from egbm.dem.testmodels import bonded_pairs

R = 1e-4
E = 64e9
T = 1.0
KN_LIN = 2 * R * T * E / (2 * R)          # 2 min(R) t E*/(R1+R2)
KBAR = E / (2 * R)                         # per unit area
AREA = 2 * R * T
INERT = 2 / 3 * R**3 * T


def pair(**kw):
    m = bonded_pairs([[0, 0], [2 * R, 0]], [R, R], [0], [1], **kw)
    return Simulation(m, damping=0.0, dt_safety=0.4, fixed=[True, True])


def drive(sim, velocity=(0.0, 0.0), spin=0.0, steps=100):
    sim.set_particle_velocity(1, velocity, spin)
    sim.run(steps)
    sim.set_particle_velocity(1, (0.0, 0.0), 0.0)
    sim.run(1)  # one step without motion: forces at the reached position
    return -sim.force[0], sim.moment  # force on particle 1 = -(force on 0)


@pytest.mark.parametrize("direction, expected", [
    (+1, KBAR * AREA),                # tension: the linear part carries no tension
    (-1, KBAR * AREA + KN_LIN),       # compression: bond and linear part in parallel
])
def test_normal_stiffness(direction, expected):
    sim = pair(ten=1e12, coh=1e12)
    v = 1e-4 * direction
    force, _ = drive(sim, (v, 0.0))
    delta = sim.pos[1, 0] - 2 * R
    np.testing.assert_allclose(-force[0] / delta, expected, rtol=1e-6)  # delta from positions


def test_shear_and_bending_stiffness():
    sim = pair(ten=1e12, coh=1e12)
    force, _ = drive(sim, (0.0, 1e-4))
    delta = sim.pos[1, 1]
    # linear part inactive at zero overlap; normal rotates by delta/2R: second order
    np.testing.assert_allclose(-force[1] / delta, KBAR * AREA, rtol=1e-6)
    sim = pair(ten=1e12, coh=1e12)
    _, moment = drive(sim, spin=1.0)
    theta = sim.rot[1]
    # moment on particle 1 = Mbar + lever-arm term, which vanishes for pure rotation of 1?
    # no: rotation of 1 shears the contact at its surface, so check the bond moment itself
    np.testing.assert_allclose(-sim.contact_history("bond_moment")[0] / theta, KBAR * INERT, rtol=1e-9)
    np.testing.assert_allclose(sim.contact_history("bond_fs")[0] / (R * theta), KBAR * AREA, rtol=1e-9)


def test_tensile_break_at_strength():
    ten = 39.1e6
    sim = pair(ten=ten, coh=1e12)
    v = 2e-2  # force increment per step 0.1 % of the strength
    sim.set_particle_velocity(1, (v, 0.0))
    forces = []
    for _ in range(3000):
        sim.run(10)
        forces.append(sim.contact_history("bond_fn")[0])
        if sim.broken_count():
            break
    assert sim.broken_count() == 1 and sim.cstate_p[0] == 1
    at_break = -sim.brk_p[5, 0]  # bond normal force (tension positive) at the break
    np.testing.assert_allclose(at_break / AREA, ten, rtol=5e-3)
    assert at_break / AREA >= ten
    # after the break the pair is open: no tension is carried
    sim.run(5)
    assert abs(sim.force[0, 0]) < 1e-9 * ten * AREA


@pytest.mark.parametrize("compression_mpa", [0.0, 20.0])
def test_shear_break_at_mohr_coulomb_and_friction_after(compression_mpa):
    coh, fa = 39.1e6, 30.0
    sim = pair(ten=1e12, coh=coh, fa_deg=fa)
    if compression_mpa:  # close the bond until sigma = -compression
        k = KBAR * AREA
        delta = compression_mpa * 1e6 * AREA / k
        steps = 200
        sim.set_particle_velocity(1, (-delta / (steps * sim.dt), 0.0))
        sim.run(steps)
    sim.set_particle_velocity(1, (0.0, 2e-2))
    for _ in range(3000):
        sim.run(10)
        if sim.broken_count():
            break
    assert sim.cstate_p[0] == 2
    sigma = -sim.brk_p[5, 0] / AREA
    expected = coh - sigma * math.tan(math.radians(fa))
    np.testing.assert_allclose(abs(sim.brk_p[6, 0]) / AREA, expected, rtol=5e-3)
    if compression_mpa:
        np.testing.assert_allclose(-sigma, compression_mpa * 1e6, rtol=5e-3)
        # the linear part slides on at its Coulomb limit
        sim.run(200)
        fn = sim.contact_history("linear_fn")[0]
        fs = sim.contact_history("linear_fs")[0]
        assert fn > 0
        np.testing.assert_allclose(abs(fs), 1.2 * fn, rtol=1e-9)
        assert sim.energies()["friction"] > 0
