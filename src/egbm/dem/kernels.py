"""numba kernels of the time loop: contact pass, per-particle gather, boundaries, integration.

Data layout (structure of arrays): particles as (N,) or (N, 2) float64 arrays; contacts as
rows of two 2-D arrays, ``cpar`` (parameters, :data:`P_*` rows) and ``chist`` (history,
:data:`H_*` rows), each (rows, C) so that every field is contiguous over contacts.

One step (contact-laws.md section 3 and pitfall 1):

1. every contact is evaluated from the same kinematic state (positions x^n, velocities
   v^(n-1/2)); each writes only its own slots (force on j, moments on i and j, break record);
2. every particle gathers its contacts through a CSR adjacency in a fixed order, so the sum
   does not depend on the thread count; boundary contacts are added serially;
3. leapfrog with local damping gives v^(n+1/2) and x^(n+1).

A break found in step 1 takes effect in that same step (the broken bond's force is not
applied) and can not trigger another break in the same step.
"""

from __future__ import annotations

import math
from types import FunctionType

import numpy as np
from numba import prange

from egbm.dem._jit import inline, kernel
from egbm.dem.laws import BONDED, linear_update, pbond_update, sjoint_update

# contact models
LINEAR, PBOND, SJOINT = 0, 1, 2

# rows of cpar
P_KN, P_KS, P_MU = 0, 1, 2
P_PKN, P_PKS, P_PR, P_PTEN, P_PCOH, P_PTAN, P_PMCF = 3, 4, 5, 6, 7, 8, 9
P_SKN, P_SKS, P_SR, P_STEN, P_SCOH, P_STAN, P_SMU, P_SNX, P_SNY = 10, 11, 12, 13, 14, 15, 16, 17, 18
N_CPAR = 19
# rows of chist
H_FS, H_PFN, H_PFS, H_PM, H_SFN, H_SFS, H_SUN, H_FRIC, H_FNL = 0, 1, 2, 3, 4, 5, 6, 7, 8
N_CHIST = 9
# rows of cout (written each step)
O_FX, O_FY, O_MI, O_MJ = 0, 1, 2, 3
N_COUT = 4
# rows of the break record brk (step kept apart in brk_step)
B_X, B_Y, B_NX, B_NY, B_ENERGY, B_FN, B_FS = 0, 1, 2, 3, 4, 5, 6
N_BRK = 7
# columns of bpar (one row per boundary)
BP_TYPE, BP_X, BP_Y, BP_A, BP_B, BP_VX, BP_VY, BP_KN, BP_KS, BP_MU = range(10)
N_BPAR = 10
WALL, ROLLER = 0, 1
# error codes returned by run_steps
OK, NEEDS_REBUILD, BAD_PARTICLE, BAD_OVERLAP = 0, 1, 2, 3


@inline
def _cross(rx, ry, fx, fy):
    return rx * fy - ry * fx


def _contact_pass(step, dt, dt_inc, thick, pos, vel, omg, radius, ci, cj, cmodel, cstate, cpar, chist,
                 cout, brk_step, brk, overlap_limit):
    """Evaluate every contact once (see module docstring). Returns the first contact whose
    overlap exceeds ``overlap_limit`` times the smaller radius (not smooth joints), or -1."""
    nc = ci.shape[0]
    nbad = 0
    for c in prange(nc):
        i = ci[c]
        j = cj[c]
        ri = radius[i]
        rj = radius[j]
        dx = pos[j, 0] - pos[i, 0]
        dy = pos[j, 1] - pos[i, 1]
        dist = math.sqrt(dx * dx + dy * dy)
        gap = dist - ri - rj
        model = cmodel[c]
        if model == LINEAR and gap > 0.0 and chist[H_FS, c] == 0.0:
            chist[H_FNL, c] = 0.0
            cout[O_FX, c] = 0.0
            cout[O_FY, c] = 0.0
            cout[O_MI, c] = 0.0
            cout[O_MJ, c] = 0.0
            continue
        nx = dx / dist
        ny = dy / dist
        # mid-step geometry (x^(n-1/2)) for the increments: keeps the incremental laws
        # second-order accurate when the pair rotates
        dvx = vel[j, 0] - vel[i, 0]
        dvy = vel[j, 1] - vel[i, 1]
        mx = dx - 0.5 * dt_inc * dvx
        my = dy - 0.5 * dt_inc * dvy
        mdist = math.sqrt(mx * mx + my * my)
        mnx = mx / mdist
        mny = my / mdist
        arm_i = ri + 0.5 * (mdist - ri - rj)
        arm_j = arm_i - mdist  # (x_c - x_j) = arm_j * n
        wi = omg[i]
        wj = omg[j]
        # v_rel = (v_j + w_j x (x_c - x_j)) - (v_i + w_i x (x_c - x_i)); w x r = w(-r_y, r_x)
        vrx = dvx - (wj * arm_j - wi * arm_i) * mny
        vry = dvy + (wj * arm_j - wi * arm_i) * mnx
        fn = 0.0
        fs = 0.0
        mom = 0.0
        if model == SJOINT:
            snx = cpar[P_SNX, c]
            sny = cpar[P_SNY, c]
            dn = -(vrx * snx + vry * sny) * dt_inc
            ds = (-vrx * sny + vry * snx) * dt_inc
            fn, fs, un, state, slip = sjoint_update(
                dn, ds, chist[H_SFN, c], chist[H_SFS, c], chist[H_SUN, c], cstate[c],
                cpar[P_SKN, c], cpar[P_SKS, c], cpar[P_SR, c], thick, cpar[P_STEN, c],
                cpar[P_SCOH, c], cpar[P_STAN, c], cpar[P_SMU, c])
            if state != cstate[c]:
                area = 2.0 * cpar[P_SR, c] * thick
                brk_step[c] = step
                brk[B_NX, c] = snx
                brk[B_NY, c] = sny
                brk[B_FN, c] = chist[H_SFN, c] + cpar[P_SKN, c] * area * dn
                brk[B_FS, c] = chist[H_SFS, c] - cpar[P_SKS, c] * area * ds
                # energy released: what the joint held before this step's increment (the
                # trial force of the breaking step never acted on the particles)
                brk[B_ENERGY, c] = 0.5 * (chist[H_SFN, c] ** 2 / (cpar[P_SKN, c] * area)
                                          + chist[H_SFS, c] ** 2 / (cpar[P_SKS, c] * area))
                brk[B_X, c] = pos[i, 0] + (ri + 0.5 * gap) * nx
                brk[B_Y, c] = pos[i, 1] + (ri + 0.5 * gap) * ny
                cstate[c] = state
            chist[H_SFN, c] = fn
            chist[H_SFS, c] = fs
            chist[H_SUN, c] = un
            chist[H_FRIC, c] += slip
            fx = fn * snx - fs * sny
            fy = fn * sny + fs * snx
        else:
            ds = (-vrx * mny + vry * mnx) * dt_inc
            fl, fsl, slip = linear_update(-gap, ds, chist[H_FS, c], cpar[P_KN, c],
                                          cpar[P_KS, c], cpar[P_MU, c])
            chist[H_FS, c] = fsl
            chist[H_FNL, c] = fl
            chist[H_FRIC, c] += slip
            fn = fl
            fs = fsl
            if model == PBOND and cstate[c] == BONDED:
                dn = -(vrx * mnx + vry * mny) * dt_inc
                pfn, pfs, pm, state = pbond_update(
                    dn, ds, (wj - wi) * dt_inc, chist[H_PFN, c], chist[H_PFS, c], chist[H_PM, c],
                    cpar[P_PKN, c], cpar[P_PKS, c], cpar[P_PR, c], thick, cpar[P_PTEN, c],
                    cpar[P_PCOH, c], cpar[P_PTAN, c], cpar[P_PMCF, c])
                if state != BONDED:
                    rb = cpar[P_PR, c]
                    area = 2.0 * rb * thick
                    inert = (2.0 / 3.0) * rb * rb * rb * thick
                    efn = chist[H_PFN, c] + cpar[P_PKN, c] * area * dn
                    efs = chist[H_PFS, c] - cpar[P_PKS, c] * area * ds
                    brk_step[c] = step
                    brk[B_NX, c] = nx
                    brk[B_NY, c] = ny
                    brk[B_FN, c] = efn
                    brk[B_FS, c] = efs
                    ofn = chist[H_PFN, c]
                    ofs = chist[H_PFS, c]
                    om = chist[H_PM, c]
                    brk[B_ENERGY, c] = 0.5 * (ofn * ofn / (cpar[P_PKN, c] * area)
                                              + ofs * ofs / (cpar[P_PKS, c] * area)
                                              + om * om / (cpar[P_PKN, c] * inert))
                    brk[B_X, c] = pos[i, 0] + (ri + 0.5 * gap) * nx
                    brk[B_Y, c] = pos[i, 1] + (ri + 0.5 * gap) * ny
                    cstate[c] = state
                chist[H_PFN, c] = pfn
                chist[H_PFS, c] = pfs
                chist[H_PM, c] = pm
                fn += pfn
                fs += pfs
                mom = pm
            elif -gap > overlap_limit * min(ri, rj):
                nbad += 1
            fx = fn * nx - fs * ny
            fy = fn * ny + fs * nx
        # moments about the centres, lever arms to x_c at the current geometry
        ai = ri + 0.5 * gap
        aj = ai - dist
        cout[O_FX, c] = fx
        cout[O_FY, c] = fy
        cout[O_MI, c] = -_cross(ai * nx, ai * ny, fx, fy) - mom
        cout[O_MJ, c] = _cross(aj * nx, aj * ny, fx, fy) + mom
    if nbad == 0:
        return -1
    for c in range(nc):
        if cmodel[c] == SJOINT or (cmodel[c] == PBOND and cstate[c] == BONDED):
            continue
        i = ci[c]
        j = cj[c]
        dist = math.hypot(pos[j, 0] - pos[i, 0], pos[j, 1] - pos[i, 1])
        if radius[i] + radius[j] - dist > overlap_limit * min(radius[i], radius[j]):
            return c
    return -1


def _gather(adj_ptr, adj_idx, cout, force, moment):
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
                fx += cout[O_FX, c]
                fy += cout[O_FY, c]
                m += cout[O_MJ, c]
            else:
                fx -= cout[O_FX, c]
                fy -= cout[O_FY, c]
                m += cout[O_MI, c]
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


def _integrate(dt, alpha, pos, vel, rot, omg, mass, inertia, fixed, force, moment, pos0,
              half_skin2, damp_work, fixed_work, speed_limit, spin_limit):
    """Leapfrog with local damping. Returns (particles beyond half the skin, first bad particle
    or -1). Fixed particles keep their prescribed velocity; their work is accumulated."""
    n = pos.shape[0]
    far = 0
    nbad = 0
    for p in prange(n):
        fx = force[p, 0]
        fy = force[p, 1]
        m = moment[p]
        if fixed[p]:
            fixed_work[p] += (fx * vel[p, 0] + fy * vel[p, 1] + m * omg[p]) * dt
        else:
            vx = vel[p, 0]
            vy = vel[p, 1]
            w = omg[p]
            dfx = -alpha * abs(fx) * (1.0 if vx > 0.0 else (-1.0 if vx < 0.0 else 0.0))
            dfy = -alpha * abs(fy) * (1.0 if vy > 0.0 else (-1.0 if vy < 0.0 else 0.0))
            dm = -alpha * abs(m) * (1.0 if w > 0.0 else (-1.0 if w < 0.0 else 0.0))
            nvx = vx + dt * (fx + dfx) / mass[p]
            nvy = vy + dt * (fy + dfy) / mass[p]
            nw = w + dt * (m + dm) / inertia[p]
            damp_work[p] += (dfx * (vx + nvx) + dfy * (vy + nvy) + dm * (w + nw)) * 0.5 * dt
            vel[p, 0] = nvx
            vel[p, 1] = nvy
            omg[p] = nw
            if not (abs(nvx) + abs(nvy) <= speed_limit[p] and abs(nw) <= spin_limit[p]):
                nbad += 1
        pos[p, 0] += dt * vel[p, 0]
        pos[p, 1] += dt * vel[p, 1]
        rot[p] += dt * omg[p]
        ddx = pos[p, 0] - pos0[p, 0]
        ddy = pos[p, 1] - pos0[p, 1]
        if ddx * ddx + ddy * ddy > half_skin2:
            far += 1
    if nbad > 0:
        for p in range(n):
            if not fixed[p] and not (abs(vel[p, 0]) + abs(vel[p, 1]) <= speed_limit[p]
                                     and abs(omg[p]) <= spin_limit[p]):
                return far, p
    return far, -1


def _twin(func, name, parallel):
    """Compile ``func`` under its own name, serial or parallel (prange), with its own cache."""
    twin = FunctionType(func.__code__, func.__globals__, name, func.__defaults__,
                        func.__closure__)
    twin.__qualname__ = name
    twin.__doc__ = func.__doc__
    return kernel(twin, parallel=parallel)


contact_pass_ser = _twin(_contact_pass, "contact_pass_ser", False)
contact_pass_par = _twin(_contact_pass, "contact_pass_par", True)
gather_ser = _twin(_gather, "gather_ser", False)
gather_par = _twin(_gather, "gather_par", True)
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
def run_steps(nsteps, step0, dt, alpha, thick, pos, vel, rot, omg, radius, mass, inertia,
              fixed, ci, cj, cmodel, cstate, cpar, chist, cout, brk_step, brk, adj_ptr, adj_idx,
              bpar, bc_p, bc_b, bc_fs, bc_fn, breact, bfric, bwork, bdisp, force, moment, pos0,
              half_skin, damp_work, fixed_work, speed_limit, spin_limit, overlap_limit,
              react_log, vel_prev, omg_prev, fresh, new_mask, new_vel, new_omg, parallel):
    """Advance up to ``nsteps`` steps inside one compiled call.

    Returns (code, steps_done, index): code OK, NEEDS_REBUILD (some particle or boundary moved
    more than half the skin since the last neighbour search; the caller rebuilds and calls
    again), BAD_PARTICLE (index = particle with non-finite or too large velocity) or
    BAD_OVERLAP (index = contact). ``react_log`` (nsteps, B, 2) receives the boundary
    reactions of every step; ``vel_prev``/``omg_prev`` hold v^(n-1/2) of the last step.
    ``fresh``: the velocities were not produced by a previous step (start of a run), so the
    first contact evaluation takes no increment from them. Particles in ``new_mask`` get
    ``new_vel``/``new_omg`` after the first contact evaluation: a velocity set between calls
    acts on the coming move, while the increment of the move just made still uses the old one.
    """
    nb = bpar.shape[0]
    half_skin2 = half_skin * half_skin
    for s in range(nsteps):
        step = step0 + s
        dt_inc = 0.0 if (fresh and s == 0) else dt
        if parallel:
            bad_c = contact_pass_par(step, dt, dt_inc, thick, pos, vel, omg, radius, ci, cj,
                                     cmodel, cstate, cpar, chist, cout, brk_step, brk,
                                     overlap_limit)
        else:
            bad_c = contact_pass_ser(step, dt, dt_inc, thick, pos, vel, omg, radius, ci, cj,
                                     cmodel, cstate, cpar, chist, cout, brk_step, brk,
                                     overlap_limit)
        if bad_c >= 0:
            return BAD_OVERLAP, s, bad_c
        if s == 0 and new_mask.shape[0] > 0:
            for p in range(new_mask.shape[0]):
                if new_mask[p]:
                    vel[p, 0] = new_vel[p, 0]
                    vel[p, 1] = new_vel[p, 1]
                    omg[p] = new_omg[p]
        if parallel:
            gather_par(adj_ptr, adj_idx, cout, force, moment)
        else:
            gather_ser(adj_ptr, adj_idx, cout, force, moment)
        boundary_pass(dt, pos, vel, omg, radius, bpar, bc_p, bc_b, bc_fs, bc_fn, force, moment,
                      breact, bfric)
        for b in range(nb):
            react_log[s, b, 0] = breact[b, 0]
            react_log[s, b, 1] = breact[b, 1]
        vel_prev[:, :] = vel
        omg_prev[:] = omg
        if parallel:
            far, bad_p = integrate_par(dt, alpha, pos, vel, rot, omg, mass, inertia, fixed,
                                       force, moment, pos0, half_skin2, damp_work, fixed_work,
                                       speed_limit, spin_limit)
        else:
            far, bad_p = integrate_ser(dt, alpha, pos, vel, rot, omg, mass, inertia, fixed,
                                       force, moment, pos0, half_skin2, damp_work, fixed_work,
                                       speed_limit, spin_limit)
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
def particle_stiffness(n, radius, ci, cj, cmodel, cstate, cpar, thick, bc_p, bc_b, bpar):
    """Per-particle translational and rotational stiffness sums (section 3 recommendation).

    K_t = sum(k_n + kbar_n A + k_s + kbar_s A), K_r = sum(kbar_n I + (k_s + kbar_s A) R^2).
    """
    kt = np.zeros(n)
    kr = np.zeros(n)
    for c in range(ci.shape[0]):
        i = ci[c]
        j = cj[c]
        if cmodel[c] == SJOINT:
            area = 2.0 * cpar[P_SR, c] * thick
            knt = cpar[P_SKN, c] * area
            kst = cpar[P_SKS, c] * area
            krot = 0.0
        else:
            knt = cpar[P_KN, c]
            kst = cpar[P_KS, c]
            krot = 0.0
            if cmodel[c] == PBOND and cstate[c] == BONDED:
                rb = cpar[P_PR, c]
                area = 2.0 * rb * thick
                knt += cpar[P_PKN, c] * area
                kst += cpar[P_PKS, c] * area
                krot = cpar[P_PKN, c] * (2.0 / 3.0) * rb * rb * rb * thick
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
