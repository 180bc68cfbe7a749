"""Contact detection, force assembly, the integrator and the boundary pass against the
plain-Python references of naive.py, on random inputs."""

import naive
import numpy as np
import pytest

from egbm.dem import kernels as K


@pytest.fixture
def cloud():
    rng = np.random.default_rng(7)
    n = 120
    pos = rng.uniform(0, 4e-3, (n, 2))
    radius = rng.uniform(1e-4, 2e-4, n)
    return pos, radius


def test_cell_pairs_find_every_pair_within_the_skin(cloud):
    pos, radius = cloud
    skin = 5e-5
    pi, pj = K.cell_pairs(pos, radius, skin, 2 * radius.max() + skin)
    assert list(zip(pi.tolist(), pj.tolist(), strict=True)) == naive.all_pairs(
        pos.tolist(), radius.tolist(), skin)


def test_serial_scatter_and_parallel_gather_sum_like_the_reference(cloud):
    pos, radius = cloud
    pi, pj = K.cell_pairs(pos, radius, 5e-5, 2 * radius.max() + 5e-5)
    ci, cj = pi.astype(np.int64), pj.astype(np.int64)
    cout = np.random.default_rng(3).normal(0, 1.0, (len(ci), K.N_COUT))
    f_ref, m_ref = naive.assemble(len(radius), ci.tolist(), cj.tolist(), cout.tolist())
    force, moment = np.zeros((len(radius), 2)), np.zeros(len(radius))
    K.scatter_ser(ci, cj, cout, force, moment)
    np.testing.assert_allclose(force, f_ref, rtol=0, atol=1e-12)
    np.testing.assert_allclose(moment, m_ref, rtol=0, atol=1e-12)
    ptr, idx = K.build_adjacency(len(radius), ci, cj)
    gforce, gmoment = np.zeros_like(force), np.zeros_like(moment)
    K.gather_par(ptr, idx, cout, gforce, gmoment)
    np.testing.assert_array_equal(gforce, force)  # same additions in the same order
    np.testing.assert_array_equal(gmoment, moment)


@pytest.mark.parametrize("integrate", [K.integrate_ser, K.integrate_par])
def test_integrator_is_the_damped_leapfrog(cloud, integrate):
    pos, radius = cloud
    n = len(radius)
    rng = np.random.default_rng(11)
    vel, omg = rng.normal(0, 1e-3, (n, 2)), rng.normal(0, 1.0, n)
    force, moment = rng.normal(0, 1.0, (n, 2)), rng.normal(0, 1e-4, n)
    rot = rng.normal(0, 1e-3, n)
    inv_mass, inv_inertia = 1 / rng.uniform(1e-4, 2e-4, n), 1 / rng.uniform(1e-12, 2e-12, n)
    fixed = rng.random(n) < 0.1
    dt, alpha = 1e-8, 0.7
    ref = naive.leapfrog(dt, alpha, pos.tolist(), vel.tolist(), rot.tolist(), omg.tolist(),
                         inv_mass.tolist(), inv_inertia.tolist(), fixed.tolist(),
                         force.tolist(), moment.tolist())
    p, v, r, w = pos.copy(), vel.copy(), rot.copy(), omg.copy()
    zeros2, zeros = np.zeros((n, 2)), np.zeros(n)
    far, bad = integrate(dt, alpha, p, v, r, w, inv_mass, inv_inertia, fixed, force, moment,
                         pos.copy(), 1.0, zeros.copy(), zeros.copy(), radius, 0.05,
                         zeros2.copy(), zeros.copy(), False, zeros2.copy(), zeros.copy(), 0.0)
    assert bad == -1 and far == 0
    for got, want in zip((p, v, r, w), ref, strict=True):
        np.testing.assert_allclose(got, np.asarray(want), rtol=1e-13, atol=0)


def test_boundary_pass_is_a_linear_contact_with_the_wall():
    rng = np.random.default_rng(5)
    n = 40
    radius = rng.uniform(1e-4, 2e-4, n)
    pos = np.column_stack([rng.uniform(0, 2e-3, n), rng.uniform(-1e-4, 3e-4, n)])
    vel, omg = rng.normal(0, 1e-2, (n, 2)), rng.normal(0, 10.0, n)
    normal = np.array([0.3, 1.0]) / np.hypot(0.3, 1.0)
    point, wall_vel, kn, ks, mu, dt = (0.0, 0.0), (1e-3, -2e-3), 1e8, 5e7, 0.4, 1e-7
    bpar = np.zeros((1, K.N_BPAR))
    bpar[0, [K.BP_TYPE, K.BP_X, K.BP_Y, K.BP_A, K.BP_B, K.BP_VX, K.BP_VY, K.BP_KN, K.BP_KS,
             K.BP_MU]] = [K.WALL, *point, *normal, *wall_vel, kn, ks, mu]
    bc_p, bc_b = np.arange(n, dtype=np.int64), np.zeros(n, np.int64)
    fs_old = rng.normal(0, 5.0, n)
    bc_fs, bc_fn = fs_old.copy(), np.zeros(n)
    force, moment, breact, bfric = np.zeros((n, 2)), np.zeros(n), np.zeros((1, 2)), np.zeros(1)
    K.boundary_pass(dt, pos, vel, omg, radius, bpar, bc_p, bc_b, bc_fs, bc_fn, force, moment,
                    breact, bfric)
    ref = [naive.wall_contact(pos[p], vel[p], omg[p], radius[p], point, normal, wall_vel,
                              fs_old[p], kn, ks, mu, dt) for p in range(n)]
    ref = np.array(ref)
    assert (ref[:, 0] != 0).sum() >= 5  # some disks touch the wall
    np.testing.assert_allclose(force, ref[:, :2], rtol=1e-12, atol=1e-15)
    # the moment is a difference of two products (fused multiply-adds in the kernel)
    np.testing.assert_allclose(moment, ref[:, 2], rtol=0, atol=1e-10 * np.abs(ref[:, 2]).max())
    np.testing.assert_allclose(bc_fs, ref[:, 3], rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(breact[0], ref[:, :2].sum(0), rtol=1e-12, atol=1e-15)


@pytest.mark.parametrize("law_name", ["pbond", "sjoint"])
@pytest.mark.parametrize("parallel", [False, True])
def test_blocked_law_loop_gives_the_per_contact_loops_bits(law_name, parallel):
    """The block loop (gather, geometry, respond) against the law's own per-contact
    ``evaluate``, on 700 random pairs over three blocks from an unaligned start, with bonds
    that break in tension and shear in this step."""
    from egbm.dem import laws

    law = next(law for law in laws.REGISTRY if law.name == law_name)
    rng = np.random.default_rng(5)
    n, nc = 400, 700
    ci = rng.integers(0, n, nc).astype(np.int32)
    cj = ((ci + rng.integers(1, n, nc)) % n).astype(np.int32)
    radius = rng.uniform(1e-4, 2e-4, n)
    pos = rng.uniform(0, 4e-3, (n, 2))
    # place each j near touching its i, overlapping or open
    angle = rng.uniform(0, 2 * np.pi, nc)
    dist = (radius[ci] + radius[cj]) * rng.uniform(0.995, 1.005, nc)
    pos[cj] = pos[ci] + dist[:, None] * np.c_[np.cos(angle), np.sin(angle)]
    vel, omg = rng.normal(0, 1e-2, (n, 2)), rng.normal(0, 10.0, n)
    kp = rng.uniform(0.5, 2.0, (nc, law.n_kp)) * 1e6
    if law_name == "pbond":
        kp[:, 2] = 0.5  # friction coefficient
        kp[:, 6:8] = rng.uniform(0.5, 3.0, (nc, 2))  # strengths x area [N], near the forces
        kp[:, 8] = 0.6  # tan(phi)
        kp[:, 9] = 1.0  # moment factor [1/m]
    else:
        normal = np.c_[np.cos(angle + 0.2), np.sin(angle + 0.2)]
        kp[:, 0], kp[:, 1] = normal[:, 0], normal[:, 1]
        kp[:, 2] = 0.5
        kp[:, 7] = 0.6
    kh = rng.normal(0, 1.0, (nc, law.n_kh))
    cstate = np.where(rng.random(nc) < 0.9, 3, 1).astype(np.int8)

    def run(loop):
        tables = [a.copy() for a in (cstate, kp, kh)]
        brk_step, brk = np.full(nc, -1, np.int64), np.zeros((nc, K.N_BRK))
        cout = np.zeros((nc, K.N_COUT))
        nbad = loop(5, nc, 17, 1e-8, pos, vel, omg, radius, ci, cj, tables[0], tables[1],
                    tables[2], brk_step, brk, 0.01, cout)
        return nbad, tables[0], tables[2], brk_step, brk, cout

    per_contact = K._twin(K._law_loop, f"test_per_contact_{law_name}", parallel, cache=False,
                          evaluate=law.evaluate)
    blocked = K._law_loops(law)[int(parallel)]
    ref, got = run(per_contact), run(blocked)
    assert np.count_nonzero(ref[1] != cstate) > 0  # some contacts broke in this step
    assert ref[0] == got[0]
    for a, b in zip(ref[1:], got[1:], strict=True):
        np.testing.assert_array_equal(a, b)
