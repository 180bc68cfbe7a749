"""numba kernels of the time loop: contact pass, force assembly, boundaries, integration.

Data layout. Particles are (N,) or (N, 2) float64 arrays in the engine's *internal* order
(a Morton order of the initial positions, so that the two particles of a contact usually
sit close in memory). Contacts are rows of two (C, k) float64 tables, ``kp`` (per-contact
constants, :data:`K_*` columns) and ``kh`` (history, :data:`KH_*` columns), so that one
contact's numbers share one or two cache lines. Contacts are grouped by law: parallel bonds
``[0, pb_end)``, smooth joints ``[pb_end, sj_end)``, linear contacts ``[sj_end, C)``
(model-file linear contacts, then the neighbour search's), each group sorted by particle;
the kernels loop over the groups and never branch on the model.

The constants are what the laws use directly (stiffness times area, strength times area),
so each contact streams 10 numbers instead of the 19 raw parameters of the model file.

One step (contact-laws.md section 3 and pitfall 1):

1. every contact is evaluated from the same kinematic state (positions x^n, velocities
   v^(n-1/2)); a break found here takes effect in this step (the broken bond's force is not
   applied) and can not trigger another break in the same step;
2. the forces reach the particles in contact order. Serial path: one pass scatters every
   contact's ``cout`` row onto its two particles. Threaded path: every particle gathers its
   contacts through a CSR adjacency, also in contact order. Both add the same numbers in the
   same order, so they agree bitwise; boundary contacts are added serially afterwards.
   (Fusing the scatter into the contact loop was measured 3x slower: see
   docs/decisions/dem.md);
3. leapfrog with local damping gives v^(n+1/2) and x^(n+1).
"""

from __future__ import annotations

import math
from types import FunctionType

import numpy as np
from numba import prange

from egbm.dem._jit import inline, kernel
from egbm.dem.laws import BONDED, linear_update, pbond_update, sjoint_update

# contact models (model-file codes)
LINEAR, PBOND, SJOINT = 0, 1, 2

# columns of kp (per-contact constants). Linear part (linear contacts and parallel bonds):
K_KN, K_KS, K_MU = 0, 1, 2
# parallel bond: kbar_n A, kbar_s A, kbar_n I, sigma_c A, c A, tan(phi), mcf Rbar A / I
K_KNA, K_KSA, K_KNI, K_TENA, K_COHA, K_TAN, K_CM = 3, 4, 5, 6, 7, 8, 9
# smooth joint (no linear part): joint normal, mu; k_n A, k_s A, sigma_c A, c A, tan(phi)
K_SNX, K_SNY, K_SMU = 0, 1, 2
N_KP = 10
# columns of kh (history). Linear part: shear force, normal force, friction work
KH_FS, KH_FNL, KH_FRIC = 0, 1, 2
# parallel bond: bond normal, shear force, moment; smooth joint: normal, shear force, u_n
KH_PFN, KH_PFS, KH_PM = 3, 4, 5
KH_SFN, KH_SFS, KH_SUN = 3, 4, 5
N_KH = 6
# columns of cout (force on particle j, moments on i and j)
O_FX, O_FY, O_MI, O_MJ = 0, 1, 2, 3
N_COUT = 4
# columns of the break record brk (step kept apart in brk_step)
B_X, B_Y, B_NX, B_NY, B_ENERGY, B_FN, B_FS, B_M = 0, 1, 2, 3, 4, 5, 6, 7
N_BRK = 8
# columns of bpar (one row per boundary)
BP_TYPE, BP_X, BP_Y, BP_A, BP_B, BP_VX, BP_VY, BP_KN, BP_KS, BP_MU = range(10)
N_BPAR = 10
WALL, ROLLER = 0, 1
# error codes returned by run_steps
OK, NEEDS_REBUILD, BAD_PARTICLE, BAD_OVERLAP = 0, 1, 2, 3


@inline
def _cross(rx, ry, fx, fy):
    return rx * fy - ry * fx


@inline
def _kinematics(i, j, pos, vel, omg, radius, dt_inc):
    """Geometry at x^n and the relative contact velocity at x^(n-1/2).

    The increments use the mid-step normal and lever arms (docs/decisions/dem.md): with the
    end-of-step normal the incremental laws drift at O(dt) whenever the pair rotates.
    Returns (ri, rj, dist, gap, nx, ny, mnx, mny, vrx, vry).
    """
    ri = radius[i]
    rj = radius[j]
    dx = pos[j, 0] - pos[i, 0]
    dy = pos[j, 1] - pos[i, 1]
    dist = math.sqrt(dx * dx + dy * dy)
    gap = dist - ri - rj
    nx = dx / dist
    ny = dy / dist
    dvx = vel[j, 0] - vel[i, 0]
    dvy = vel[j, 1] - vel[i, 1]
    mx = dx - 0.5 * dt_inc * dvx
    my = dy - 0.5 * dt_inc * dvy
    mdist = math.sqrt(mx * mx + my * my)
    mnx = mx / mdist
    mny = my / mdist
    arm_i = ri + 0.5 * (mdist - ri - rj)
    arm_j = arm_i - mdist  # (x_c - x_j) = arm_j * n
    # v_rel = (v_j + w_j x (x_c - x_j)) - (v_i + w_i x (x_c - x_i)); w x r = w(-r_y, r_x)
    spin = omg[j] * arm_j - omg[i] * arm_i
    vrx = dvx - spin * mny
    vry = dvy + spin * mnx
    return ri, rj, dist, gap, nx, ny, mnx, mny, vrx, vry


@inline
def _eval_pbond(c, step, dt_inc, pos, vel, omg, radius, ci, cj, cstate, kp, kh, brk_step, brk,
                overlap_limit):
    """One parallel-bond contact (linear part plus bond). Returns (fx, fy, mi, mj, bad):
    force on j, moments on i and j, and whether a bond-free overlap is beyond the limit."""
    i = ci[c]
    j = cj[c]
    ri, rj, dist, gap, nx, ny, mnx, mny, vrx, vry = _kinematics(i, j, pos, vel, omg, radius,
                                                                 dt_inc)
    ds = (-vrx * mny + vry * mnx) * dt_inc
    fn, fs, slip = linear_update(-gap, ds, kh[c, KH_FS], kp[c, K_KN], kp[c, K_KS], kp[c, K_MU])
    kh[c, KH_FS] = fs
    kh[c, KH_FNL] = fn
    if slip != 0.0:
        kh[c, KH_FRIC] += slip
    mom = 0.0
    bad = False
    if cstate[c] == BONDED:
        dn = -(vrx * mnx + vry * mny) * dt_inc
        dtheta = (omg[j] - omg[i]) * dt_inc
        ofn = kh[c, KH_PFN]
        ofs = kh[c, KH_PFS]
        om = kh[c, KH_PM]
        pfn, pfs, pm, state = pbond_update(dn, ds, dtheta, ofn, ofs, om,
                                           kp[c, K_KNA], kp[c, K_KSA], kp[c, K_KNI],
                                           kp[c, K_TENA], kp[c, K_COHA], kp[c, K_TAN],
                                           kp[c, K_CM])
        if state != BONDED:
            brk_step[c] = step
            brk[c, B_NX] = nx
            brk[c, B_NY] = ny
            brk[c, B_FN] = ofn + kp[c, K_KNA] * dn
            brk[c, B_FS] = ofs - kp[c, K_KSA] * ds
            brk[c, B_M] = om - kp[c, K_KNI] * dtheta
            # energy released: what the bond held before this step's increment (the trial
            # force of the breaking step never acted on the particles)
            brk[c, B_ENERGY] = 0.5 * (ofn * ofn / kp[c, K_KNA] + ofs * ofs / kp[c, K_KSA]
                                      + om * om / kp[c, K_KNI])
            brk[c, B_X] = pos[i, 0] + (ri + 0.5 * gap) * nx
            brk[c, B_Y] = pos[i, 1] + (ri + 0.5 * gap) * ny
            cstate[c] = state
        kh[c, KH_PFN] = pfn
        kh[c, KH_PFS] = pfs
        kh[c, KH_PM] = pm
        fn += pfn
        fs += pfs
        mom = pm
    else:
        bad = -gap > overlap_limit * min(ri, rj)
    fx = fn * nx - fs * ny
    fy = fn * ny + fs * nx
    # moments about the centres, lever arms to x_c at the current geometry; n x F = fs
    ai = ri + 0.5 * gap
    return fx, fy, -ai * fs - mom, (ai - dist) * fs + mom, bad


@inline
def _eval_sjoint(c, step, dt_inc, thick, pos, vel, omg, radius, ci, cj, cstate, kp, kh,
                 brk_step, brk):
    """One smooth-joint contact. Returns (fx, fy, mi, mj)."""
    i = ci[c]
    j = cj[c]
    ri, rj, dist, gap, nx, ny, mnx, mny, vrx, vry = _kinematics(i, j, pos, vel, omg, radius,
                                                                 dt_inc)
    snx = kp[c, K_SNX]
    sny = kp[c, K_SNY]
    dn = -(vrx * snx + vry * sny) * dt_inc
    ds = (-vrx * sny + vry * snx) * dt_inc
    ofn = kh[c, KH_SFN]
    ofs = kh[c, KH_SFS]
    kna = kp[c, K_KNA]
    ksa = kp[c, K_KSA]
    fn, fs, un, state, slip = sjoint_update(dn, ds, ofn, ofs, kh[c, KH_SUN], cstate[c], kna,
                                            ksa, kp[c, K_TENA], kp[c, K_COHA], kp[c, K_TAN],
                                            kp[c, K_SMU])
    if state != cstate[c]:
        brk_step[c] = step
        brk[c, B_NX] = snx
        brk[c, B_NY] = sny
        brk[c, B_FN] = ofn + kna * dn
        brk[c, B_FS] = ofs - ksa * ds
        brk[c, B_ENERGY] = 0.5 * (ofn * ofn / kna + ofs * ofs / ksa)
        brk[c, B_X] = pos[i, 0] + (ri + 0.5 * gap) * nx
        brk[c, B_Y] = pos[i, 1] + (ri + 0.5 * gap) * ny
        cstate[c] = state
    kh[c, KH_SFN] = fn
    kh[c, KH_SFS] = fs
    kh[c, KH_SUN] = un
    if slip != 0.0:
        kh[c, KH_FRIC] += slip
    fx = fn * snx - fs * sny
    fy = fn * sny + fs * snx
    ai = ri + 0.5 * gap
    aj = ai - dist
    return (fx, fy, -_cross(ai * nx, ai * ny, fx, fy), _cross(aj * nx, aj * ny, fx, fy))


@inline
def _eval_linear(c, dt_inc, pos, vel, omg, radius, ci, cj, kp, kh, overlap_limit):
    """One linear contact. Returns (active, fx, fy, mi, mj, bad); an open contact with no
    shear history is skipped early (active False, zero force)."""
    i = ci[c]
    j = cj[c]
    ri = radius[i]
    rj = radius[j]
    dx = pos[j, 0] - pos[i, 0]
    dy = pos[j, 1] - pos[i, 1]
    lim = ri + rj
    if dx * dx + dy * dy > lim * lim and kh[c, KH_FS] == 0.0:
        kh[c, KH_FNL] = 0.0
        return False, 0.0, 0.0, 0.0, 0.0, False
    ri, rj, dist, gap, nx, ny, mnx, mny, vrx, vry = _kinematics(i, j, pos, vel, omg, radius,
                                                                 dt_inc)
    ds = (-vrx * mny + vry * mnx) * dt_inc
    fn, fs, slip = linear_update(-gap, ds, kh[c, KH_FS], kp[c, K_KN], kp[c, K_KS], kp[c, K_MU])
    kh[c, KH_FS] = fs
    kh[c, KH_FNL] = fn
    if slip != 0.0:
        kh[c, KH_FRIC] += slip
    fx = fn * nx - fs * ny
    fy = fn * ny + fs * nx
    ai = ri + 0.5 * gap
    return True, fx, fy, -ai * fs, (ai - dist) * fs, -gap > overlap_limit * min(ri, rj)


def _pbond_loop(lo, hi, step, dt_inc, pos, vel, omg, radius, ci, cj, cstate, kp, kh, brk_step,
                brk, overlap_limit, cout):
    nbad = 0
    for c in prange(lo, hi):
        fx, fy, mi, mj, bad = _eval_pbond(c, step, dt_inc, pos, vel, omg, radius, ci, cj,
                                          cstate, kp, kh, brk_step, brk, overlap_limit)
        cout[c, O_FX] = fx
        cout[c, O_FY] = fy
        cout[c, O_MI] = mi
        cout[c, O_MJ] = mj
        if bad:
            nbad += 1
    return nbad


def _sjoint_loop(lo, hi, step, dt_inc, thick, pos, vel, omg, radius, ci, cj, cstate, kp, kh,
                 brk_step, brk, cout):
    for c in prange(lo, hi):
        fx, fy, mi, mj = _eval_sjoint(c, step, dt_inc, thick, pos, vel, omg, radius, ci, cj,
                                      cstate, kp, kh, brk_step, brk)
        cout[c, O_FX] = fx
        cout[c, O_FY] = fy
        cout[c, O_MI] = mi
        cout[c, O_MJ] = mj


def _linear_loop(lo, hi, dt_inc, pos, vel, omg, radius, ci, cj, kp, kh, overlap_limit, cout):
    nbad = 0
    for c in prange(lo, hi):
        active, fx, fy, mi, mj, bad = _eval_linear(c, dt_inc, pos, vel, omg, radius, ci, cj,
                                                   kp, kh, overlap_limit)
        cout[c, O_FX] = fx
        cout[c, O_FY] = fy
        cout[c, O_MI] = mi
        cout[c, O_MJ] = mj
        if active and bad:
            nbad += 1
    return nbad


@kernel
def first_overlap(pos, radius, ci, cj, cstate, pb_end, sj_end, overlap_limit):
    """The first contact (in contact order) without an intact bond or joint whose overlap is
    beyond ``overlap_limit`` x the smaller radius, or -1."""
    for c in range(ci.shape[0]):
        if c < pb_end and cstate[c] == BONDED or pb_end <= c < sj_end:
            continue
        i = ci[c]
        j = cj[c]
        dist = math.hypot(pos[j, 0] - pos[i, 0], pos[j, 1] - pos[i, 1])
        if radius[i] + radius[j] - dist > overlap_limit * min(radius[i], radius[j]):
            return c
    return -1


@kernel
def scatter_ser(ci, cj, cout, force, moment):
    """Serial force assembly: add every contact to its two particles, in contact order (the
    same additions in the same order as :func:`gather_par`)."""
    force[:, :] = 0.0
    moment[:] = 0.0
    for c in range(ci.shape[0]):
        i = ci[c]
        j = cj[c]
        fx = cout[c, O_FX]
        fy = cout[c, O_FY]
        force[i, 0] -= fx
        force[i, 1] -= fy
        moment[i] += cout[c, O_MI]
        force[j, 0] += fx
        force[j, 1] += fy
        moment[j] += cout[c, O_MJ]


@kernel(parallel=True)
def gather_par(adj_ptr, adj_idx, cout, force, moment):
    """Sum the contact forces onto particles in CSR order (entries: 2 * contact + side)."""
    n = force.shape[0]
    for p in prange(n):
        fx = 0.0
        fy = 0.0
        m = 0.0
        for k in range(adj_ptr[p], adj_ptr[p + 1]):
            e = adj_idx[k]
            c = e >> 1
            if e & 1:
                fx += cout[c, O_FX]
                fy += cout[c, O_FY]
                m += cout[c, O_MJ]
            else:
                fx -= cout[c, O_FX]
                fy -= cout[c, O_FY]
                m += cout[c, O_MI]
        force[p, 0] = fx
        force[p, 1] = fy
        moment[p] = m


@kernel
def boundary_pass(dt, pos, vel, omg, radius, bpar, bc_p, bc_b, bc_fs, bc_fn, force, moment,
                  breact, bfric):
    """Linear contacts between particles and rigid walls/rollers, added to ``force``/``moment``.

    ``breact`` (B, 2) receives the force each boundary exerts on the specimen this step.
    """
    breact[:, :] = 0.0
    for k in range(bc_p.shape[0]):
        p = bc_p[k]
        b = bc_b[k]
        r = radius[p]
        if bpar[b, BP_TYPE] == WALL:
            nx = bpar[b, BP_A]
            ny = bpar[b, BP_B]
            gap = (pos[p, 0] - bpar[b, BP_X]) * nx + (pos[p, 1] - bpar[b, BP_Y]) * ny - r
        else:
            dx = pos[p, 0] - bpar[b, BP_X]
            dy = pos[p, 1] - bpar[b, BP_Y]
            d = math.sqrt(dx * dx + dy * dy)
            nx = dx / d
            ny = dy / d
            gap = d - r - bpar[b, BP_A]
        if gap >= 0.0:
            bc_fs[k] = 0.0
            bc_fn[k] = 0.0
            continue
        arm = -(r + 0.5 * gap)  # x_c - x_p = arm * n
        vrx = vel[p, 0] - omg[p] * arm * ny - bpar[b, BP_VX]
        vry = vel[p, 1] + omg[p] * arm * nx - bpar[b, BP_VY]
        ds = (-vrx * ny + vry * nx) * dt
        fn, fs, slip = linear_update(-gap, ds, bc_fs[k], bpar[b, BP_KN], bpar[b, BP_KS],
                                     bpar[b, BP_MU])
        bc_fs[k] = fs
        bc_fn[k] = fn
        bfric[b] += slip
        fx = fn * nx - fs * ny
        fy = fn * ny + fs * nx
        force[p, 0] += fx
        force[p, 1] += fy
        moment[p] += _cross(arm * nx, arm * ny, fx, fy)
        breact[b, 0] += fx
        breact[b, 1] += fy


@inline
def _sign(v):
    """-1, 0 or 1 without a branch (velocity signs are unpredictable)."""
    return 1.0 * (v > 0.0) - 1.0 * (v < 0.0)


def _integrate(dt, alpha, pos, vel, rot, omg, inv_mass, inv_inertia, fixed, force, moment,
               pos0, half_skin2, damp_work, fixed_work, radius, speed_frac, vel_prev, omg_prev,
               store_prev, vel_ref, omg_ref, ref_rate):
    """Leapfrog with local damping. The damping sign is taken from the velocity relative to
    ``vel_ref``/``omg_ref``, a running mean of each particle's own velocity that relaxes by the
    fraction ``ref_rate`` (= dt / memory time) per step; ``ref_rate`` 0 with zero references is
    the classic local damping, bit for bit. Returns (particles beyond half the skin, first bad particle
    or -1). Fixed particles keep their prescribed velocity; their work is accumulated. A
    particle is bad when its velocity is non-finite or it would travel more than
    ``speed_frac`` x its radius (spin: ``speed_frac`` rad) in one step. ``store_prev``: keep
    v^(n-1/2) in ``vel_prev``/``omg_prev`` (for the energy at the integer step)."""
    n = pos.shape[0]
    far = 0
    nbad = 0
    spin_limit = speed_frac / dt
    for p in prange(n):
        fx = force[p, 0]
        fy = force[p, 1]
        m = moment[p]
        vx = vel[p, 0]
        vy = vel[p, 1]
        w = omg[p]
        if store_prev:
            vel_prev[p, 0] = vx
            vel_prev[p, 1] = vy
            omg_prev[p] = w
        if fixed[p]:
            fixed_work[p] += (fx * vx + fy * vy + m * w) * dt
        else:
            dfx = -alpha * abs(fx) * _sign(vx - vel_ref[p, 0])
            dfy = -alpha * abs(fy) * _sign(vy - vel_ref[p, 1])
            dm = -alpha * abs(m) * _sign(w - omg_ref[p])
            vx_new = vx + dt * (fx + dfx) * inv_mass[p]
            vy_new = vy + dt * (fy + dfy) * inv_mass[p]
            w_new = w + dt * (m + dm) * inv_inertia[p]
            damp_work[p] += (dfx * (vx + vx_new) + dfy * (vy + vy_new) + dm * (w + w_new)) * (
                0.5 * dt)
            vel[p, 0] = vx_new
            vel[p, 1] = vy_new
            omg[p] = w_new
            if ref_rate > 0.0:
                vel_ref[p, 0] += ref_rate * (vx_new - vel_ref[p, 0])
                vel_ref[p, 1] += ref_rate * (vy_new - vel_ref[p, 1])
                omg_ref[p] += ref_rate * (w_new - omg_ref[p])
            vx = vx_new
            vy = vy_new
            w = w_new
            # written so that NaN fails the test
            if not ((abs(vx) + abs(vy)) * dt <= speed_frac * radius[p] and abs(w) <= spin_limit):
                nbad += 1
        pos[p, 0] += dt * vx
        pos[p, 1] += dt * vy
        rot[p] += dt * w
        ddx = pos[p, 0] - pos0[p, 0]
        ddy = pos[p, 1] - pos0[p, 1]
        if ddx * ddx + ddy * ddy > half_skin2:
            far += 1
    if nbad > 0:
        for p in range(n):
            if not fixed[p] and not ((abs(vel[p, 0]) + abs(vel[p, 1])) * dt
                                     <= speed_frac * radius[p] and abs(omg[p]) <= spin_limit):
                return far, p
    return far, -1


def _twin(func, name, parallel):
    """Compile ``func`` under its own name, serial or parallel (prange), with its own cache."""
    twin = FunctionType(func.__code__, func.__globals__, name, func.__defaults__,
                        func.__closure__)
    twin.__qualname__ = name
    twin.__doc__ = func.__doc__
    return kernel(twin, parallel=parallel)


# one compiled function per law group. The prange-compiled loops run about 3x faster than the
# plain serial ones even on one thread (numba outlines a parfor body into its own function,
# which LLVM optimises much better here), so the engine uses them on one thread as well for
# all but small models, where the few microseconds of parfor start-up per loop dominate.
pbond_loop_ser = _twin(_pbond_loop, "pbond_loop_ser", False)
pbond_loop_par = _twin(_pbond_loop, "pbond_loop_par", True)
sjoint_loop_ser = _twin(_sjoint_loop, "sjoint_loop_ser", False)
sjoint_loop_par = _twin(_sjoint_loop, "sjoint_loop_par", True)
linear_loop_ser = _twin(_linear_loop, "linear_loop_ser", False)
linear_loop_par = _twin(_linear_loop, "linear_loop_par", True)


@kernel
def contact_pass(step, dt_inc, thick, pos, vel, omg, radius, ci, cj, cstate, kp, kh, brk_step,
                 brk, pb_end, sj_end, overlap_limit, cout, parallel):
    """Evaluate every contact once; each writes only its own ``cout`` row. Returns the first
    contact (in contact order) whose bond-free overlap is beyond the limit, or -1."""
    nc = ci.shape[0]
    if parallel:
        nbad = pbond_loop_par(0, pb_end, step, dt_inc, pos, vel, omg, radius, ci, cj, cstate,
                              kp, kh, brk_step, brk, overlap_limit, cout)
        sjoint_loop_par(pb_end, sj_end, step, dt_inc, thick, pos, vel, omg, radius, ci, cj,
                        cstate, kp, kh, brk_step, brk, cout)
        nbad += linear_loop_par(sj_end, nc, dt_inc, pos, vel, omg, radius, ci, cj, kp, kh,
                                overlap_limit, cout)
    else:
        nbad = pbond_loop_ser(0, pb_end, step, dt_inc, pos, vel, omg, radius, ci, cj, cstate,
                              kp, kh, brk_step, brk, overlap_limit, cout)
        sjoint_loop_ser(pb_end, sj_end, step, dt_inc, thick, pos, vel, omg, radius, ci, cj,
                        cstate, kp, kh, brk_step, brk, cout)
        nbad += linear_loop_ser(sj_end, nc, dt_inc, pos, vel, omg, radius, ci, cj, kp, kh,
                                overlap_limit, cout)
    if nbad == 0:
        return -1
    return first_overlap(pos, radius, ci, cj, cstate, pb_end, sj_end, overlap_limit)
integrate_ser = _twin(_integrate, "integrate_ser", False)
integrate_par = _twin(_integrate, "integrate_par", True)


@kernel
def move_boundaries(dt, bpar, breact, bwork, bdisp):
    for b in range(bpar.shape[0]):
        bwork[b] += (breact[b, 0] * bpar[b, BP_VX] + breact[b, 1] * bpar[b, BP_VY]) * dt
        bpar[b, BP_X] += bpar[b, BP_VX] * dt
        bpar[b, BP_Y] += bpar[b, BP_VY] * dt
        bdisp[b] += math.sqrt(bpar[b, BP_VX] ** 2 + bpar[b, BP_VY] ** 2) * dt


@kernel
def run_steps(nsteps, step0, dt, alpha, thick, pos, vel, rot, omg, radius, inv_mass,
              inv_inertia, fixed, ci, cj, cstate, kp, kh, cout, brk_step, brk, pb_end, sj_end,
              adj_ptr, adj_idx, bpar, bc_p, bc_b, bc_fs, bc_fn, breact, bfric, bwork, bdisp,
              force, moment, pos0, half_skin, damp_work, fixed_work, speed_frac, overlap_limit,
              react_log, vel_prev, omg_prev, fresh, new_mask, new_vel, new_omg, parallel,
              gather, vel_ref, omg_ref, ref_rate):
    """Advance up to ``nsteps`` steps inside one compiled call.

    Returns (code, steps_done, index): code OK, NEEDS_REBUILD (some particle or boundary moved
    more than half the skin since the last neighbour search; the caller rebuilds and calls
    again), BAD_PARTICLE (index = particle with non-finite or too large velocity) or
    BAD_OVERLAP (index = contact). ``react_log`` (nsteps, B, 2) receives the boundary
    reactions of every step. On the last step ``vel_prev`` / ``omg_prev`` (v^(n-1/2)) are
    stored. ``fresh``: the velocities were not produced by a
    previous step (start of a run), so the first contact evaluation takes no increment from
    them. Particles in ``new_mask`` get ``new_vel``/``new_omg`` after the first contact
    evaluation: a velocity set between calls acts on the coming move, while the increment of
    the move just made still uses the old one. ``parallel``: use the prange-compiled loops
    (they run on numba's current thread count, which may be 1); ``gather``: assemble forces
    per particle through the CSR adjacency (needed with threads) instead of the serial
    scatter. All four combinations give the same bits.
    """
    nb = bpar.shape[0]
    half_skin2 = half_skin * half_skin
    for s in range(nsteps):
        step = step0 + s
        last = s == nsteps - 1
        dt_inc = 0.0 if (fresh and s == 0) else dt
        bad_c = contact_pass(step, dt_inc, thick, pos, vel, omg, radius, ci, cj, cstate, kp, kh,
                             brk_step, brk, pb_end, sj_end, overlap_limit, cout, parallel)
        if bad_c >= 0:
            return BAD_OVERLAP, s, bad_c
        if s == 0 and new_mask.shape[0] > 0:
            for p in range(new_mask.shape[0]):
                if new_mask[p]:
                    vel[p, 0] = new_vel[p, 0]
                    vel[p, 1] = new_vel[p, 1]
                    omg[p] = new_omg[p]
        if gather:
            gather_par(adj_ptr, adj_idx, cout, force, moment)
        else:
            scatter_ser(ci, cj, cout, force, moment)
        boundary_pass(dt, pos, vel, omg, radius, bpar, bc_p, bc_b, bc_fs, bc_fn, force, moment,
                      breact, bfric)
        for b in range(nb):
            react_log[s, b, 0] = breact[b, 0]
            react_log[s, b, 1] = breact[b, 1]
        if parallel:
            far, bad_p = integrate_par(dt, alpha, pos, vel, rot, omg, inv_mass, inv_inertia,
                                       fixed, force, moment, pos0, half_skin2, damp_work,
                                       fixed_work, radius, speed_frac, vel_prev, omg_prev,
                                       last, vel_ref, omg_ref, ref_rate)
        else:
            far, bad_p = integrate_ser(dt, alpha, pos, vel, rot, omg, inv_mass, inv_inertia,
                                       fixed, force, moment, pos0, half_skin2, damp_work,
                                       fixed_work, radius, speed_frac, vel_prev, omg_prev,
                                       last, vel_ref, omg_ref, ref_rate)
        if bad_p >= 0:
            return BAD_PARTICLE, s + 1, bad_p
        move_boundaries(dt, bpar, breact, bwork, bdisp)
        bmax = 0.0
        for b in range(nb):
            bmax = max(bmax, bdisp[b])
        if far > 0 or bmax > half_skin:
            return NEEDS_REBUILD, s + 1, -1
    return OK, nsteps, -1


@kernel
def cell_pairs(pos, radius, skin, cell):
    """All pairs i < j with gap < skin, by a cell list of cell size ``cell``; sorted by (i, j)."""
    n = pos.shape[0]
    xmin = pos[0, 0]
    ymin = pos[0, 1]
    xmax = xmin
    ymax = ymin
    for p in range(n):
        xmin = min(xmin, pos[p, 0])
        ymin = min(ymin, pos[p, 1])
        xmax = max(xmax, pos[p, 0])
        ymax = max(ymax, pos[p, 1])
    nx = int((xmax - xmin) / cell) + 1
    ny = int((ymax - ymin) / cell) + 1
    cid = np.empty(n, np.int64)
    for p in range(n):
        cid[p] = int((pos[p, 1] - ymin) / cell) * nx + int((pos[p, 0] - xmin) / cell)
    order = np.argsort(cid, kind="mergesort")
    start = np.full(nx * ny + 1, 0, np.int64)
    for p in range(n):
        start[cid[p] + 1] += 1
    for k in range(nx * ny):
        start[k + 1] += start[k]
    cap = 8 * n + 16
    pi = np.empty(cap, np.int32)
    pj = np.empty(cap, np.int32)
    count = 0
    for i in range(n):
        cx = cid[i] % nx
        cy = cid[i] // nx
        for oy in range(-1, 2):
            yy = cy + oy
            if yy < 0 or yy >= ny:
                continue
            for ox in range(-1, 2):
                xx = cx + ox
                if xx < 0 or xx >= nx:
                    continue
                k = yy * nx + xx
                for q in range(start[k], start[k + 1]):
                    j = order[q]
                    if j <= i:
                        continue
                    dx = pos[j, 0] - pos[i, 0]
                    dy = pos[j, 1] - pos[i, 1]
                    lim = radius[i] + radius[j] + skin
                    if dx * dx + dy * dy < lim * lim:
                        if count == cap:
                            cap *= 2
                            ni = np.empty(cap, np.int32)
                            nj = np.empty(cap, np.int32)
                            ni[:count] = pi[:count]
                            nj[:count] = pj[:count]
                            pi = ni
                            pj = nj
                        pi[count] = i
                        pj[count] = j
                        count += 1
    key = pi[:count].astype(np.int64) * n + pj[:count]
    srt = np.argsort(key, kind="mergesort")
    return pi[:count][srt], pj[:count][srt]


@kernel
def build_adjacency(n, ci, cj):
    """CSR adjacency: for particle p, entries adj_idx[adj_ptr[p]:adj_ptr[p+1]] = 2*c + side
    (side 0: p is contact_i, 1: p is contact_j), in increasing contact order."""
    nc = ci.shape[0]
    ptr = np.zeros(n + 1, np.int64)
    for c in range(nc):
        ptr[ci[c] + 1] += 1
        ptr[cj[c] + 1] += 1
    for p in range(n):
        ptr[p + 1] += ptr[p]
    fill = ptr[:-1].copy()
    idx = np.empty(2 * nc, np.int64)
    for c in range(nc):
        idx[fill[ci[c]]] = 2 * c
        fill[ci[c]] += 1
        idx[fill[cj[c]]] = 2 * c + 1
        fill[cj[c]] += 1
    return ptr, idx


@kernel
def particle_stiffness(n, radius, ci, cj, cstate, kp, pb_end, sj_end, bc_p, bc_b, bpar):
    """Per-particle translational and rotational stiffness sums (section 3 recommendation).

    K_t = sum(k_n + kbar_n A + k_s + kbar_s A), K_r = sum(kbar_n I + (k_s + kbar_s A) R^2).
    """
    kt = np.zeros(n)
    kr = np.zeros(n)
    for c in range(ci.shape[0]):
        i = ci[c]
        j = cj[c]
        krot = 0.0
        if pb_end <= c < sj_end:
            knt = kp[c, K_KNA]
            kst = kp[c, K_KSA]
        else:
            knt = kp[c, K_KN]
            kst = kp[c, K_KS]
            if c < pb_end and cstate[c] == BONDED:
                knt += kp[c, K_KNA]
                kst += kp[c, K_KSA]
                krot = kp[c, K_KNI]
        kt[i] += knt + kst
        kt[j] += knt + kst
        kr[i] += krot + kst * radius[i] * radius[i]
        kr[j] += krot + kst * radius[j] * radius[j]
    for k in range(bc_p.shape[0]):
        p = bc_p[k]
        b = bc_b[k]
        kt[p] += bpar[b, BP_KN] + bpar[b, BP_KS]
        kr[p] += bpar[b, BP_KS] * radius[p] * radius[p]
    return kt, kr


@kernel
def morton_keys(pos, cell):
    """Morton (Z-order) keys of positions on a grid of size ``cell`` (21 bits per axis)."""
    n = pos.shape[0]
    xmin = pos[0, 0]
    ymin = pos[0, 1]
    for p in range(n):
        xmin = min(xmin, pos[p, 0])
        ymin = min(ymin, pos[p, 1])
    keys = np.empty(n, np.int64)
    for p in range(n):
        key = 0
        qx = min(int((pos[p, 0] - xmin) / cell), (1 << 21) - 1)
        qy = min(int((pos[p, 1] - ymin) / cell), (1 << 21) - 1)
        for b in range(21):
            key |= ((qx >> b) & 1) << (2 * b)
            key |= ((qy >> b) & 1) << (2 * b + 1)
        keys[p] = key
    return keys
