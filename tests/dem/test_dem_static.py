"""Static solver of the elastic phase (egbm.dem.static) against independent calculations."""

import math

import numpy as np
import pytest

from egbm.dem.engine import Roller, Simulation
from egbm.dem.static import solve_static
from egbm.dem.testmodels import bonded_pairs, hex_lattice

R = 1e-4


def test_hex_lattice_strip_in_uniaxial_compression_matches_the_closed_form():
    # k_n = k_s: nu = 0, so the clamped ends do not restrain a lateral strain and the strip's
    # field is homogeneous; E = sqrt(3) k_n / t (references.md). The finite strip of nx
    # columns carries (2 nx - 1) diagonal bonds per row cut over a width of 2 R nx.
    nx, ny = 40, 30
    pos, rad, ci, cj = hex_lattice(nx, ny, R)
    # bonds only: the linear part is made negligible so that the lattice stays linear
    model = bonded_pairs(pos, rad, ci, cj, emod=1.0, ten=1e15, coh=1e15, pb_kratio=1.0)
    row = np.round(pos[:, 1] / (R * math.sqrt(3))).astype(int)
    bottom, top = row == 0, row == ny - 1
    sim = Simulation(model, fixed=bottom | top)
    unit = np.zeros((model.n_particles, 3))
    unit[top, 1] = -1.0
    sol = solve_static(sim, particle_unit=unit, target=lambda s: 1e-7)
    height = pos[top, 1].mean() - pos[bottom, 1].mean()
    stress = sol.load_unit / (nx * 2 * R * model.thickness)  # per unit strain x height
    e_static = stress * height
    kn = 64e9 / (2 * R) * (2 * R * model.thickness)
    e_ref = math.sqrt(3) * kn / model.thickness
    assert e_static == pytest.approx(e_ref, rel=0.015)
    # and the finite strip's own count of bonds gives it to round-off
    assert e_static == pytest.approx(e_ref * (2 * nx - 1) / (2 * nx), rel=1e-6)
    assert not sol.pinned.any()


def test_bonded_beam_in_three_point_bending_matches_castigliano():
    # a chain of 21 bonded disks on two frictionless support rollers, loaded at the middle by a
    # rough roller: statically determinate, so the midspan deflection relative to the supported
    # ends is sum over bonds of (M_b^2 / k_r + V_b^2 / k_s) / P with M_b = P x_b / 2, V_b = P / 2
    n = 21
    spacing = 2.02 * R  # a small gap: the linear parts stay open, only the bonds act
    pos = np.column_stack([np.arange(n) * spacing, np.zeros(n)])
    rad = np.full(n, R)
    ci, cj = np.arange(n - 1), np.arange(1, n)
    model = bonded_pairs(pos, rad, ci, cj, ten=1e15, coh=1e15, pb_kratio=2.0)
    rr = 1e-3
    mid = (n - 1) // 2
    rollers = [Roller("load", (pos[mid, 0], R + rr), rr, mu=0.5),
               Roller("left", (0.0, -R - rr), rr), Roller("right", (pos[-1, 0], -R - rr), rr)]
    sim = Simulation(model, rollers)
    bu = np.array([[0.0, -1.0], [0.0, 0.0], [0.0, 0.0]])
    sol = solve_static(sim, boundary_unit=bu, target=lambda s: 1e-7)
    u = sol.unit[sim._inv]  # per metre of roller travel, model order
    deflection = u[[0, -1], 1].mean() - u[mid, 1]
    area = 2 * R * model.thickness
    kbar = 64e9 / (2 * R)
    k_r = kbar * (2.0 / 3.0) * R**3 * model.thickness
    k_s = kbar / 2.0 * area
    span = pos[-1, 0]
    x_b = (np.arange(n - 1) + 0.5) * spacing
    arm = np.minimum(x_b, span - x_b)
    compliance = float(np.sum((arm / 2) ** 2 / k_r + 0.25 / k_s))  # deflection per unit P
    assert deflection / sol.load_unit == pytest.approx(compliance, rel=1e-3)


def _pair_and_debris():
    # a bonded pair pressed by a roller, plus a lone particle and a bonded pair far away
    pos = np.array([[0.0, 0.0], [2 * R, 0.0], [1.0e-2, 0.0], [1.0e-2 + 4 * R, 0.0],
                    [1.0e-2 + 6 * R, 0.0]])
    rad = np.full(5, R)
    return bonded_pairs(pos, rad, [0, 3], [1, 4], ten=1e15, coh=1e15)


def test_floating_particles_and_clusters_are_pinned_not_nan():
    model = _pair_and_debris()
    fixed = np.zeros(5, bool)
    fixed[0] = True
    unit = np.zeros((5, 3))
    sim = Simulation(model, [Roller("load", (2 * R, 2 * R), R)], fixed=fixed)
    sol = solve_static(sim, particle_unit=unit, boundary_unit=[[0.0, -1.0]],
                       target=lambda s: 1e-8)
    pinned = np.flatnonzero(sol.pinned[sim._inv])
    assert set(pinned) == {2, 3, 4}
    assert np.all(np.isfinite(sol.unit)) and sol.load_unit > 0


def test_rattler_clusters_are_those_fewer_than_two_contacts_hold():
    from egbm.dem.static import ROW_BOND, ROW_UNILATERAL_N, _rattlers, _Rows

    # particles 0-1 bonded (the body, 0 prescribed); 2 on two contacts, with 1 and 6; 6 only
    # on 2, so it rattles, and then so does 2; 3 on two contacts (0 and 1); the bonded pair
    # 4-5 on one contact with 3
    pairs = [(0, 1, ROW_BOND), (1, 2, ROW_UNILATERAL_N), (0, 3, ROW_UNILATERAL_N),
             (1, 3, ROW_UNILATERAL_N), (4, 5, ROW_BOND), (3, 4, ROW_UNILATERAL_N),
             (2, 6, ROW_UNILATERAL_N)]
    ni, nj, kind = (np.array(x) for x in zip(*pairs, strict=True))
    rows = _Rows(ni, nj, np.zeros((ni.size, 6)), np.ones(ni.size), np.zeros(ni.size),
                 kind.astype(np.int8))
    prescribed = np.zeros(7, bool)
    prescribed[0] = True
    rattler = _rattlers(rows, np.ones(ni.size, bool), prescribed, 7)
    assert np.flatnonzero(rattler).tolist() == [2, 4, 5, 6]
    # an open contact does not hold: with 0-3 open, 3 rattles as well
    active = np.ones(ni.size, bool)
    active[2] = False
    assert np.flatnonzero(_rattlers(rows, active, prescribed, 7)).tolist() == [2, 3, 4, 5, 6]


def test_the_static_solve_runs_with_small_pages_and_restores_the_setting():
    import numpy as np

    from egbm.dem.static import _small_pages

    flag = np._core.multiarray._set_madvise_hugepage
    seen = []

    @_small_pages
    def probe():
        previous = flag(False)
        seen.append(previous)
        raise RuntimeError("inside")

    before = flag(True)
    try:
        with pytest.raises(RuntimeError, match="inside"):
            probe()
        assert seen == [False]
        assert flag(True) is True  # restored after an exception too
    finally:
        flag(before)
