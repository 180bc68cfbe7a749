"""What every contact law shares: state codes, the linear part's columns, the contact geometry
of a step, and the :class:`ContactLaw` description that the registry holds.

A law is one module under :mod:`egbm.dem.laws` that builds one :class:`ContactLaw`. The model
file's keys, the per-contact constants of the time loop, the kernels' dispatch (one loop per
law over its contiguous group of contacts), the time-step stiffness, the strain energy, the
static solver's stiffness rows and break factors and the crack log all come from it.

Sign conventions: normal force positive in compression, stress positive in tension,
increments ``dn`` positive when the balls close, ``ds`` along t = (-n_y, n_x).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from types import FunctionType

import numpy as np

from egbm.dem._jit import inline

#: bond/joint states (PFC ``pb_state``/``sj_state``)
NEVER_BONDED = 0
BROKEN_TENSION = 1
BROKEN_SHEAR = 2
BONDED = 3

# Columns of the per-contact constant table ``kp`` and history table ``kh`` that every law
# with a linear part (linear contacts, parallel bonds) shares; a law's own columns follow.
K_KN, K_KS, K_MU = 0, 1, 2
KH_FS, KH_FNL, KH_FRIC = 0, 1, 2
#: names of the shared linear-part history columns
LINEAR_HISTORY = {"linear_fs": KH_FS, "linear_fn": KH_FNL, "friction_work": KH_FRIC}

# columns of cout (force on particle j, moments on i and j)
O_FX, O_FY, O_MI, O_MJ = 0, 1, 2, 3
N_COUT = 4
# columns of the break record brk (step kept apart in brk_step)
B_X, B_Y, B_NX, B_NY, B_ENERGY, B_FN, B_FS, B_M = 0, 1, 2, 3, 4, 5, 6, 7
N_BRK = 8

# where a law's contacts are checked for an excessive overlap (the run stops there)
OVERLAP_NEVER, OVERLAP_ALWAYS, OVERLAP_UNBONDED = 0, 1, 2


@dataclass(frozen=True)
class Field:
    """One per-contact key of the model file (docs/model-format.md), SI units.

    ``default`` fills the key when a file leaves it out (``None``: required as soon as one
    contact uses the law; a string: copied from that key). ``check`` names the value rule
    applied to the law's own contacts: "positive", "positive_or_inf", "angle" ([0, 90)
    degrees), "fraction" ([0, 1]), "nonnegative", "unit_normal" (unit vectors with
    n.(x_j - x_i) > 0) or ``None``.
    """

    dtype: type = np.float64
    shape: tuple = ()
    default: object = 0.0
    check: str | None = None


@dataclass(frozen=True)
class StaticRows:
    """A law's rows for the static solver (see :mod:`egbm.dem.static`): for contacts ``sel``
    (bool over the law's contacts), ``b`` (n, 6) coefficients of (u_ix, u_iy, th_i, u_jx,
    u_jy, th_j), stiffness ``k`` [N/m or N m/rad]. The row's force in the law's own sign is
    ``sign`` x k x strain; ``history`` is the ``kh`` column it is handed to (or -1).

    ``kind``: "bond" (bilateral; its strain at the current state is ``sign`` x history / k,
    so a state with forces is linearised about those forces), or "normal"/"shear" for a
    unilateral contact the law keeps after a break (a broken joint: compression only, the
    shear row sliding at ``mu`` x the normal force); those give their current strain in
    ``offset`` (overlap positive, for the normal row)."""

    sel: np.ndarray
    b: np.ndarray
    k: np.ndarray
    sign: float
    history: int
    kind: str = "bond"
    offset: np.ndarray | None = None
    mu: np.ndarray | None = None


@dataclass(frozen=True)
class ContactLaw:
    """One contact law: everything the engine, the static solver and the model file need.

    Attributes
    ----------
    name, code
        Short name ("pbond") and the model file's ``contact_model`` code.
    crack_kind
        cracks.csv ``kind`` of a break ("intragranular", "intergranular"), ``None`` if the
        law never breaks.
    fields
        The model-file keys the law owns.
    starts_bonded
        Its contacts start in state BONDED (bonds and joints) or NEVER_BONDED.
    linear_part
        Its contacts carry the linear frictional part (columns ``K_KN``, ``K_KS``,
        ``K_MU``; model keys ``contact_kn``/``ks``/``mu``; unilateral in the static solve).
    overlap_check
        OVERLAP_* rule for the run's overlap limit.
    n_kp, n_kh
        Width of the law's ``kp``/``kh`` rows (shared linear columns included).
    respond
        Optional numba ``inline`` function ``(c, i, j, step, dt_inc, pos, omg, cstate, kp,
        kh, brk_step, brk, overlap_limit, ri, rj, dist, gap, nx, ny, mnx, mny, vrx, vry) ->
        (fx, fy, mi, mj, bad)``: ``evaluate`` after :func:`kinematics`, for a law that always
        needs the pair's geometry. The kernels then compute the geometry of a block of
        contacts in one loop of its own before the law's responses (the same numbers; the
        geometry loop has no indirect loads or branches, so the compiler pipelines its
        square roots and divisions: 21 against 28 ns per parallel bond). Such a law's
        ``evaluate`` is :func:`evaluate_from` its ``respond``.
    evaluate
        numba ``inline`` function ``(c, step, dt_inc, pos, vel, omg, radius, ci, cj, cstate,
        kp, kh, brk_step, brk, overlap_limit) -> (fx, fy, mi, mj, bad)``: one contact over
        one step (force on j, moments on i and j, overlap beyond the limit). The contact
        index ``c`` arrives as an unsigned ``np.uintp``, and the built-in laws turn ``ci[c]``,
        ``cj[c]`` into ``np.uintp`` too: numba then skips the negative-index wraparound of
        every array access (13 % of a parallel bond's time). Mixing them with signed
        integers in arithmetic gives floats in numba, so a law indexes with them only.
    constants
        ``(fields, thickness, kp)``: write the law's own ``kp`` columns (rows of its
        contacts) from its model-file arrays (``fields``: the law's keys, those rows), SI;
        the shared linear columns are already filled from ``contact_kn``/``ks``/``mu``.
    bond_radius
        ``fields -> (n,)`` radius of the bond or joint [m] (crack size), or ``None``.
    energy
        ``(kp, kh, bonded) -> (n,)`` strain energy the law itself holds [J] (the linear
        part is counted apart).
    timestep_stiffness
        ``(kp, bonded) -> (k_normal, k_shear, k_rotation)`` per contact, the law's share of
        the particles' stiffness sums for the critical time step (linear part excluded).
    static_rows
        ``(geometry, kp, bonded) -> list[StaticRows]`` of the intact bond or joint, and of
        what the law keeps of a broken one (geometry: dict of ``normal``, ``tangent`` (n, 2),
        ``arm_i``, ``arm_j`` (n,) and ``history``, the law's ``kh`` rows at the state).
    break_factor
        ``(f_unit, f_offset, kp) -> (d, mode)``: for forces (n, R) of its static rows that grow
        as f_offset + d f_unit, the load factor at which each contact breaks.
    static_history
        ``(kh, contacts, role, strain)``: optional extra history a static state sets (a
        joint's normal overlap).
    normal_force_column
        ``kh`` column of the law's own normal force [N] (added to the linear part's in
        snapshots), or -1.
    history_names
        Name -> ``kh`` column of the law's own history ("bond_fn", "joint_un", ...), for
        :meth:`egbm.dem.engine.Simulation.contact_history`.
    strength_fields
        Model keys that enter only the law's break checks, in such a way that a larger value
        never breaks a contact sooner (tensile strength, cohesion), each mapped to the key of
        its value before DFN weakening (an audit copy the run never reads) or ``None``. A model
        that differs from another only in these keys, by larger values, follows the other's
        trajectory exactly until one of the differing contacts breaks (:mod:`egbm.dem.branch`).
    jit_cache
        Whether numba may cache the compiled loop (a law defined outside the package, e.g. in
        a test, is compiled fresh so that its edits are never served stale).
    """

    name: str
    code: int
    crack_kind: str | None
    fields: Mapping[str, Field]
    starts_bonded: bool
    linear_part: bool
    overlap_check: int
    n_kp: int
    n_kh: int
    evaluate: object
    constants: Callable
    respond: object = None
    bond_radius: Callable | None = None
    energy: Callable | None = None
    timestep_stiffness: Callable | None = None
    static_rows: Callable | None = None
    break_factor: Callable | None = None
    static_history: Callable | None = None
    normal_force_column: int = -1
    history_names: Mapping[str, int] = field(default_factory=dict)
    strength_fields: Mapping[str, str | None] = field(default_factory=dict)
    jit_cache: bool = True
    doc: str = field(default="", compare=False)


# ------------------------------------------------------------------------ shared kernels
@inline
def cross(rx, ry, fx, fy):
    return rx * fy - ry * fx


@inline
def pair_geometry(dx, dy, dvx, dvy, ri, rj, omg_i, omg_j, dt_inc):
    """The pair's geometry at x^n and its relative contact velocity at x^(n-1/2), from the
    separation (dx, dy) = x_j - x_i [m], the velocity difference (dvx, dvy) = v_j - v_i
    [m/s], the radii [m] and spins [rad/s].

    The increments use the mid-step normal and lever arms (docs/decisions/dem.md): with the
    end-of-step normal the incremental laws drift at O(dt) whenever the pair rotates.
    Returns (dist, gap, nx, ny, mnx, mny, vrx, vry).
    """
    dist = math.sqrt(dx * dx + dy * dy)
    gap = dist - ri - rj
    nx = dx / dist
    ny = dy / dist
    mx = dx - 0.5 * dt_inc * dvx
    my = dy - 0.5 * dt_inc * dvy
    mdist = math.sqrt(mx * mx + my * my)
    mnx = mx / mdist
    mny = my / mdist
    arm_i = ri + 0.5 * (mdist - ri - rj)
    arm_j = arm_i - mdist  # (x_c - x_j) = arm_j * n
    # v_rel = (v_j + w_j x (x_c - x_j)) - (v_i + w_i x (x_c - x_i)); w x r = w(-r_y, r_x)
    spin = omg_j * arm_j - omg_i * arm_i
    vrx = dvx - spin * mny
    vry = dvy + spin * mnx
    return dist, gap, nx, ny, mnx, mny, vrx, vry


@inline
def kinematics(i, j, pos, vel, omg, radius, dt_inc):
    """:func:`pair_geometry` of particles ``i`` and ``j``. Returns (ri, rj, dist, gap, nx, ny,
    mnx, mny, vrx, vry)."""
    ri = radius[i]
    rj = radius[j]
    dist, gap, nx, ny, mnx, mny, vrx, vry = pair_geometry(
        pos[j, 0] - pos[i, 0], pos[j, 1] - pos[i, 1], vel[j, 0] - vel[i, 0],
        vel[j, 1] - vel[i, 1], ri, rj, omg[i], omg[j], dt_inc)
    return ri, rj, dist, gap, nx, ny, mnx, mny, vrx, vry


def _evaluate_via_respond(c, step, dt_inc, pos, vel, omg, radius, ci, cj, cstate, kp, kh,
                          brk_step, brk, overlap_limit):
    """One contact: the pair's :func:`kinematics`, then the law's ``respond`` (a global of
    each copy, see :func:`evaluate_from`)."""
    i = np.uintp(ci[c])
    j = np.uintp(cj[c])
    ri, rj, dist, gap, nx, ny, mnx, mny, vrx, vry = kinematics(i, j, pos, vel, omg, radius,
                                                                dt_inc)
    return respond(c, i, j, step, dt_inc, pos, omg, cstate, kp, kh, brk_step,  # noqa: F821
                   brk, overlap_limit, ri, rj, dist, gap, nx, ny, mnx, mny, vrx, vry)


def evaluate_from(respond, name: str):
    """The per-contact ``evaluate`` of a law given by its ``respond`` (kinematics, then
    respond), compiled under ``evaluate_<name>``: the reference the kernels' block loop is
    tested against, and the loop a law without blocks would use."""
    func = _evaluate_via_respond
    scope = {**func.__globals__, "respond": respond}
    copy = FunctionType(func.__code__, scope, f"evaluate_{name}", func.__defaults__,
                        func.__closure__)
    copy.__qualname__ = f"evaluate_{name}"
    copy.__doc__ = func.__doc__
    return inline(copy)


@inline
def linear_update(overlap, ds, fs, kn, ks, mu):
    """Linear frictional no-tension contact (contact-laws.md section 1.2).

    Parameters: overlap = -gap [m]; ds shear increment [m]; fs old shear force [N];
    kn, ks [N/m]; mu [-]. Returns (fn [N], fs [N], slip_work [J]).
    """
    if overlap <= 0.0:
        return 0.0, 0.0, 0.0
    fn = kn * overlap
    trial = fs - ks * ds
    limit = mu * fn
    if abs(trial) > limit:
        new = math.copysign(limit, trial)
        return fn, new, limit * (abs(trial) - limit) / ks
    return fn, trial, 0.0


# ------------------------------------------------------------------------ shared statics
def first_root(slope, value0):
    """Smallest d >= 0 with slope * d + value0 >= 0, per element (inf if never; 0 if already)."""

    slope = np.asarray(slope, float)
    value0 = np.asarray(value0, float)
    with np.errstate(divide="ignore", invalid="ignore"):
        root = np.where(slope > 0.0, -value0 / slope, np.inf)
    return np.where(value0 >= 0.0, 0.0, np.maximum(root, 0.0))


def frame_rows(t, m, ai, aj):
    """Closing and sliding coefficient rows (C, 6) along the law-frame normal ``m`` for
    contacts of tangent ``t`` and lever arms ``ai``, ``aj`` (x_c - x = a n)."""
    p = np.column_stack([-m[:, 1], m[:, 0]])
    tm = np.einsum("ij,ij->i", t, m)
    tp = np.einsum("ij,ij->i", t, p)
    bn = np.column_stack([m[:, 0], m[:, 1], tm * ai, -m[:, 0], -m[:, 1], -tm * aj])
    bs = np.column_stack([-p[:, 0], -p[:, 1], -tp * ai, p[:, 0], p[:, 1], tp * aj])
    return bn, bs
