"""numba kernels of the time loop: contact pass, force assembly, boundaries, integration.

Data layout. Particles are (N,) or (N, 2) float64 arrays in the engine's *internal* order
(a Morton order of the initial positions, so that the two particles of a contact usually
sit close in memory). Contacts are rows of two (C, k) float64 tables, ``kp`` (per-contact
constants) and ``kh`` (history), whose columns each law defines (:mod:`egbm.dem.laws`), so
that one contact's numbers share one or two cache lines. Contacts are grouped by law in the
registry's order, group ``k`` in ``[law_ptr[k], law_ptr[k + 1])`` (parallel bonds, smooth
joints, then linear contacts: model-file ones, then the neighbour search's), each group
sorted by particle; the kernels run one compiled loop per law (:func:`kernels_for`) and
never branch on the model. A law with ``respond`` (parallel bonds, smooth joints) runs in blocks
of contacts: gather, the block's geometry in one branch-free loop, then the responses
(:func:`_law_loop_blocked`); the others contact by contact through ``evaluate``.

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
from collections import namedtuple
from types import FunctionType

import numpy as np
from numba import prange

from egbm.dem import laws as law_registry
from egbm.dem._jit import inline, kernel
from egbm.dem.laws import linear as _linear
from egbm.dem.laws import pbond as _pbond
from egbm.dem.laws import sjoint as _sjoint

# the shared columns, re-exported for the engine and the static solver
from egbm.dem.laws.base import B_ENERGY as B_ENERGY
from egbm.dem.laws.base import B_FN as B_FN
from egbm.dem.laws.base import B_FS as B_FS
from egbm.dem.laws.base import B_M as B_M
from egbm.dem.laws.base import B_NX as B_NX
from egbm.dem.laws.base import B_NY as B_NY
from egbm.dem.laws.base import B_X as B_X
from egbm.dem.laws.base import B_Y as B_Y
from egbm.dem.laws.base import (
    BONDED,
    O_FX,
    O_FY,
    O_MI,
    O_MJ,
    OVERLAP_NEVER,
    OVERLAP_UNBONDED,
    cross,
    linear_update,
    pair_geometry,
)
from egbm.dem.laws.base import K_KN as K_KN
from egbm.dem.laws.base import K_KS as K_KS
from egbm.dem.laws.base import K_MU as K_MU
from egbm.dem.laws.base import KH_FNL as KH_FNL
from egbm.dem.laws.base import KH_FRIC as KH_FRIC
from egbm.dem.laws.base import KH_FS as KH_FS
from egbm.dem.laws.base import N_BRK as N_BRK
from egbm.dem.laws.base import N_COUT as N_COUT

# contact models (model-file codes) of the built-in laws
LINEAR, PBOND, SJOINT = _linear.CODE, _pbond.CODE, _sjoint.CODE
# the built-in laws' own columns (egbm.dem.laws.pbond, .sjoint), for diagnostics and tests
K_KNA, K_KSA, K_KNI, K_TENA, K_COHA, K_TAN, K_CM = (_pbond.K_KNA, _pbond.K_KSA, _pbond.K_KNI,
                                                    _pbond.K_TENA, _pbond.K_COHA, _pbond.K_TAN,
                                                    _pbond.K_CM)
K_SNX, K_SNY, K_SMU = _sjoint.K_SNX, _sjoint.K_SNY, _sjoint.K_SMU
KH_PFN, KH_PFS, KH_PM = _pbond.KH_PFN, _pbond.KH_PFS, _pbond.KH_PM
KH_SFN, KH_SFS, KH_SUN = _sjoint.KH_SFN, _sjoint.KH_SFS, _sjoint.KH_SUN
# columns of bpar (one row per boundary)
BP_TYPE, BP_X, BP_Y, BP_A, BP_B, BP_VX, BP_VY, BP_KN, BP_KS, BP_MU = range(10)
N_BPAR = 10
WALL, ROLLER = 0, 1
# error codes returned by run_steps
OK, NEEDS_REBUILD, BAD_PARTICLE, BAD_OVERLAP = 0, 1, 2, 3

#: the tables run_steps takes (internal order; see the module docstring)
Particles = namedtuple("Particles", "pos vel rot omg radius inv_mass inv_inertia fixed force "
                                    "moment pos0 damp_work fixed_work vel_prev omg_prev "
                                    "vel_ref omg_ref")
Contacts = namedtuple("Contacts", "ci cj cstate kp kh cout brk_step brk law_ptr overlap_rule "
                                  "adj_ptr adj_idx")
Boundaries = namedtuple("Boundaries", "bpar bc_p bc_b bc_fs bc_fn breact bfric bwork bdisp")


@inline
def _put_cout(cout, c, fx, fy, mi, mj):
    """Contact ``c``'s row of ``cout``: force on j, moments on i and j."""
    cout[c, O_FX] = fx
    cout[c, O_FY] = fy
    cout[c, O_MI] = mi
    cout[c, O_MJ] = mj


def _law_loop(lo, hi, step, dt_inc, pos, vel, omg, radius, ci, cj, cstate, kp, kh, brk_step,
              brk, overlap_limit, cout):
    """Every contact of one law's group [lo, hi) through the law's ``evaluate`` (a global
    of each compiled copy, see :func:`kernels_for`). Returns the count of bad overlaps."""
    nbad = 0
    for c_signed in prange(lo, hi):
        c = np.uintp(c_signed)  # unsigned: no negative-index wraparound in the law
        fx, fy, mi, mj, bad = evaluate(c, step, dt_inc, pos, vel, omg, radius, ci, cj,  # noqa: F821
                                       cstate, kp, kh, brk_step, brk, overlap_limit)
        _put_cout(cout, c, fx, fy, mi, mj)
        if bad:
            nbad += 1
    return nbad


#: contacts per block of :func:`_law_loop_blocked` (its scratch: 16 x 8 bytes per contact)
BLOCK = 256
# scratch rows of a block: the gathered pair data, then the geometry
_G_DX, _G_DY, _G_DVX, _G_DVY, _G_RI, _G_RJ, _G_WI, _G_WJ = range(8)
_G_DIST, _G_GAP, _G_NX, _G_NY, _G_MNX, _G_MNY, _G_VRX, _G_VRY = range(8, 16)


@inline
def _block_geometry(m, dt_inc, g):
    """:func:`egbm.dem.laws.base.pair_geometry` of the first ``m`` columns of the block
    scratch ``g``: a loop without indirect loads or branches, which the compiler
    pipelines."""
    for k in range(m):
        dist, gap, nx, ny, mnx, mny, vrx, vry = pair_geometry(
            g[_G_DX, k], g[_G_DY, k], g[_G_DVX, k], g[_G_DVY, k], g[_G_RI, k], g[_G_RJ, k],
            g[_G_WI, k], g[_G_WJ, k], dt_inc)
        g[_G_DIST, k] = dist
        g[_G_GAP, k] = gap
        g[_G_NX, k] = nx
        g[_G_NY, k] = ny
        g[_G_MNX, k] = mnx
        g[_G_MNY, k] = mny
        g[_G_VRX, k] = vrx
        g[_G_VRY, k] = vry


def _law_loop_blocked(lo, hi, step, dt_inc, pos, vel, omg, radius, ci, cj, cstate, kp, kh,
                      brk_step, brk, overlap_limit, cout):
    """:func:`_law_loop` for a law with ``respond`` (a global of each compiled copy): blocks
    of :data:`BLOCK` contacts, each gathered, then its geometry in one loop, then the law's
    responses. The same numbers as the per-contact loop."""
    nbad = 0
    nblocks = (hi - lo + BLOCK - 1) // BLOCK
    for b in prange(nblocks):
        first = lo + b * BLOCK
        m = min(hi - first, BLOCK)
        g = np.empty((16, BLOCK))
        for k in range(m):
            c = np.uintp(first + k)
            i = np.uintp(ci[c])
            j = np.uintp(cj[c])
            g[_G_DX, k] = pos[j, 0] - pos[i, 0]
            g[_G_DY, k] = pos[j, 1] - pos[i, 1]
            g[_G_DVX, k] = vel[j, 0] - vel[i, 0]
            g[_G_DVY, k] = vel[j, 1] - vel[i, 1]
            g[_G_RI, k] = radius[i]
            g[_G_RJ, k] = radius[j]
            g[_G_WI, k] = omg[i]
            g[_G_WJ, k] = omg[j]
        _block_geometry(m, dt_inc, g)
        for k in range(m):
            c = np.uintp(first + k)
            fx, fy, mi, mj, bad = respond(  # noqa: F821
                c, np.uintp(ci[c]), np.uintp(cj[c]), step, dt_inc, pos, omg, cstate, kp, kh,
                brk_step, brk, overlap_limit, g[_G_RI, k], g[_G_RJ, k], g[_G_DIST, k],
                g[_G_GAP, k], g[_G_NX, k], g[_G_NY, k], g[_G_MNX, k], g[_G_MNY, k],
                g[_G_VRX, k], g[_G_VRY, k])
            _put_cout(cout, c, fx, fy, mi, mj)
            if bad:
                nbad += 1
    return nbad


def _pass_link(k, step, dt_inc, pos, vel, omg, radius, ci, cj, cstate, kp, kh, brk_step, brk,
               law_ptr, overlap_limit, cout, parallel):
    """Law group ``k`` then the rest of the chain (globals ``loop_par``, ``loop_ser`` and
    ``rest`` of each compiled copy). Returns the count of bad overlaps."""
    if parallel:
        nbad = loop_par(law_ptr[k], law_ptr[k + 1], step, dt_inc, pos, vel, omg,  # noqa: F821
                        radius, ci, cj, cstate, kp, kh, brk_step, brk, overlap_limit, cout)
    else:
        nbad = loop_ser(law_ptr[k], law_ptr[k + 1], step, dt_inc, pos, vel, omg,  # noqa: F821
                        radius, ci, cj, cstate, kp, kh, brk_step, brk, overlap_limit, cout)
    return nbad + rest(k + 1, step, dt_inc, pos, vel, omg, radius, ci, cj, cstate,  # noqa: F821
                       kp, kh, brk_step, brk, law_ptr, overlap_limit, cout, parallel)


@kernel
def _pass_end(k, step, dt_inc, pos, vel, omg, radius, ci, cj, cstate, kp, kh, brk_step, brk,
              law_ptr, overlap_limit, cout, parallel):
    return 0


@kernel
def first_overlap(pos, radius, ci, cj, cstate, law_ptr, overlap_rule, overlap_limit):
    """The first contact (in contact order) whose overlap is beyond ``overlap_limit`` x the
    smaller radius, among those its law checks (``overlap_rule`` per law group: OVERLAP_*;
    a bond or joint while intact is not checked), or -1."""
    for g in range(law_ptr.shape[0] - 1):
        rule = overlap_rule[g]
        if rule == OVERLAP_NEVER:
            continue
        for c in range(law_ptr[g], law_ptr[g + 1]):
            if rule == OVERLAP_UNBONDED and cstate[c] == BONDED:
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
    for c_signed in range(ci.shape[0]):
        c = np.uintp(c_signed)
        i = np.uintp(ci[c])
        j = np.uintp(cj[c])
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
            c = np.uintp(e >> 1)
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
        moment[p] += cross(arm * nx, arm * ny, fx, fy)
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
    for p_signed in prange(n):
        p = np.uintp(p_signed)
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


def _twin(func, name, parallel, *, cache=True, **globals_):
    """Compile ``func`` under its own name, serial or parallel (prange), with its own cache
    entry; ``globals_`` replace module globals in this copy (a law's ``evaluate``, the next
    link of a chain)."""
    scope = func.__globals__ if not globals_ else {**func.__globals__, **globals_}
    twin = FunctionType(func.__code__, scope, name, func.__defaults__, func.__closure__)
    twin.__qualname__ = name
    twin.__doc__ = func.__doc__
    return kernel(twin, parallel=parallel, cache=cache)


# One compiled loop per law group. The prange-compiled loops run about 3x faster than the
# plain serial ones even on one thread (numba outlines a parfor body into its own function,
# which LLVM optimises much better here), so the engine uses them on one thread as well for
# all but small models, where the few microseconds of parfor start-up per loop dominate.
_LOOPS: dict = {}
_KERNELS: dict = {}


def _law_loops(law):
    if law.name not in _LOOPS:
        if law.respond is not None:
            template, own = _law_loop_blocked, {"respond": law.respond}
        else:
            template, own = _law_loop, {"evaluate": law.evaluate}
        _LOOPS[law.name] = tuple(
            _twin(template, f"law_loop_{kind}_{law.name}", kind == "par",
                  cache=law.jit_cache, **own) for kind in ("ser", "par"))
    return _LOOPS[law.name]


class LawKernels:
    """The kernels compiled for one sequence of laws (the registry's, at the time of the
    call): ``contact_pass`` and ``run_steps`` with the laws' loops chained in order."""

    def __init__(self, laws):
        self.laws = tuple(laws)
        cache = all(law.jit_cache for law in self.laws)
        link = _pass_end
        for k in range(len(self.laws) - 1, -1, -1):
            loop_ser, loop_par = _law_loops(self.laws[k])
            name = "pass_link_" + "_".join(law.name for law in self.laws[k:])
            link = _twin(_pass_link, name, False, cache=cache, loop_ser=loop_ser,
                         loop_par=loop_par, rest=link)
        suffix = "_".join(law.name for law in self.laws)
        self.contact_pass = _twin(_contact_pass, f"contact_pass_{suffix}", False, cache=cache,
                                  first_link=link)
        self.run_steps = _twin(_run_steps, f"run_steps_{suffix}", False, cache=cache,
                               contact_pass=self.contact_pass)
        self.overlap_rule = np.array([law.overlap_check for law in self.laws], np.int8)


def kernels_for(laws=None) -> LawKernels:
    """The :class:`LawKernels` of ``laws`` (default: the registry now), compiled once."""
    laws = tuple(law_registry.REGISTRY if laws is None else laws)
    key = tuple(id(law) for law in laws)
    if key not in _KERNELS:
        _KERNELS[key] = LawKernels(laws)
    return _KERNELS[key]


def _contact_pass(step, dt_inc, pos, vel, omg, radius, ci, cj, cstate, kp, kh, brk_step, brk,
                  law_ptr, overlap_rule, overlap_limit, cout, parallel):
    """Evaluate every contact once, law group by law group (``law_ptr``: group bounds); each
    writes only its own ``cout`` row. Returns the first contact (in contact order) whose
    checked overlap is beyond the limit, or -1."""
    nbad = first_link(0, step, dt_inc, pos, vel, omg, radius, ci, cj, cstate, kp,  # noqa: F821
                      kh, brk_step, brk, law_ptr, overlap_limit, cout, parallel)
    if nbad == 0:
        return -1
    return first_overlap(pos, radius, ci, cj, cstate, law_ptr, overlap_rule, overlap_limit)


integrate_ser = _twin(_integrate, "integrate_ser", False)
integrate_par = _twin(_integrate, "integrate_par", True)


@kernel
def move_boundaries(dt, bpar, breact, bwork, bdisp):
    for b in range(bpar.shape[0]):
        bwork[b] += (breact[b, 0] * bpar[b, BP_VX] + breact[b, 1] * bpar[b, BP_VY]) * dt
        bpar[b, BP_X] += bpar[b, BP_VX] * dt
        bpar[b, BP_Y] += bpar[b, BP_VY] * dt
        bdisp[b] += math.sqrt(bpar[b, BP_VX] ** 2 + bpar[b, BP_VY] ** 2) * dt


def _run_steps(nsteps, step0, dt, alpha, particles, contacts, boundaries, half_skin,
               speed_frac, overlap_limit, react_log, fresh, new_mask, new_vel, new_omg,
               parallel, gather, ref_rate):
    """Advance up to ``nsteps`` steps inside one compiled call.

    ``particles``, ``contacts``, ``boundaries``: the :data:`Particles`, :data:`Contacts` and
    :data:`Boundaries` tables (internal order, updated in place). Returns (code, steps_done,
    index): code OK, NEEDS_REBUILD (some particle or boundary moved more than half the skin
    since the last neighbour search; the caller rebuilds and calls again), BAD_PARTICLE
    (index = particle with non-finite or too large velocity) or BAD_OVERLAP (index =
    contact). ``react_log`` (nsteps, B, 2) receives the boundary reactions of every step. On
    the last step ``vel_prev`` / ``omg_prev`` (v^(n-1/2)) are stored. ``fresh``: the
    velocities were not produced by a previous step (start of a run), so the first contact
    evaluation takes no increment from them. Particles in ``new_mask`` get
    ``new_vel``/``new_omg`` after the first contact evaluation: a velocity set between calls
    acts on the coming move, while the increment of the move just made still uses the old
    one. ``parallel``: use the prange-compiled loops (they run on numba's current thread
    count, which may be 1); ``gather``: assemble forces per particle through the CSR
    adjacency (needed with threads) instead of the serial scatter. All four combinations give
    the same bits.
    """
    pos, vel, rot, omg = particles.pos, particles.vel, particles.rot, particles.omg
    radius, force, moment = particles.radius, particles.force, particles.moment
    ci, cj, cout = contacts.ci, contacts.cj, contacts.cout
    bpar, breact, bdisp = boundaries.bpar, boundaries.breact, boundaries.bdisp
    nb = bpar.shape[0]
    half_skin2 = half_skin * half_skin
    for s in range(nsteps):
        step = step0 + s
        last = s == nsteps - 1
        dt_inc = 0.0 if (fresh and s == 0) else dt
        bad_c = contact_pass(step, dt_inc, pos, vel, omg, radius, ci, cj,  # noqa: F821
                             contacts.cstate, contacts.kp, contacts.kh, contacts.brk_step,
                             contacts.brk, contacts.law_ptr, contacts.overlap_rule,
                             overlap_limit, cout, parallel)
        if bad_c >= 0:
            return BAD_OVERLAP, s, bad_c
        if s == 0 and new_mask.shape[0] > 0:
            for p in range(new_mask.shape[0]):
                if new_mask[p]:
                    vel[p, 0] = new_vel[p, 0]
                    vel[p, 1] = new_vel[p, 1]
                    omg[p] = new_omg[p]
        if gather:
            gather_par(contacts.adj_ptr, contacts.adj_idx, cout, force, moment)
        else:
            scatter_ser(ci, cj, cout, force, moment)
        boundary_pass(dt, pos, vel, omg, radius, bpar, boundaries.bc_p, boundaries.bc_b,
                      boundaries.bc_fs, boundaries.bc_fn, force, moment, breact,
                      boundaries.bfric)
        for b in range(nb):
            react_log[s, b, 0] = breact[b, 0]
            react_log[s, b, 1] = breact[b, 1]
        if parallel:
            far, bad_p = integrate_par(dt, alpha, pos, vel, rot, omg, particles.inv_mass,
                                       particles.inv_inertia, particles.fixed, force, moment,
                                       particles.pos0, half_skin2, particles.damp_work,
                                       particles.fixed_work, radius, speed_frac,
                                       particles.vel_prev, particles.omg_prev, last,
                                       particles.vel_ref, particles.omg_ref, ref_rate)
        else:
            far, bad_p = integrate_ser(dt, alpha, pos, vel, rot, omg, particles.inv_mass,
                                       particles.inv_inertia, particles.fixed, force, moment,
                                       particles.pos0, half_skin2, particles.damp_work,
                                       particles.fixed_work, radius, speed_frac,
                                       particles.vel_prev, particles.omg_prev, last,
                                       particles.vel_ref, particles.omg_ref, ref_rate)
        if bad_p >= 0:
            return BAD_PARTICLE, s + 1, bad_p
        move_boundaries(dt, bpar, breact, boundaries.bwork, bdisp)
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
def particle_stiffness(n, radius, ci, cj, k_normal, k_shear, k_rotation, bc_p, bc_b, bpar):
    """Per-particle translational and rotational stiffness sums (section 3 recommendation),
    from each contact's normal, shear and rotational stiffness (linear part plus its law's
    share, in contact order): K_t = sum(k_n + k_s), K_r = sum(k_r + k_s R^2), plus the
    boundary contacts."""
    kt = np.zeros(n)
    kr = np.zeros(n)
    for c in range(ci.shape[0]):
        i = ci[c]
        j = cj[c]
        knt = k_normal[c]
        kst = k_shear[c]
        krot = k_rotation[c]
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
