"""Smooth joint (contact-laws.md section 2.2), dilation angle 0: model-file code 2.

A joint acts along its own normal (the grain boundary's), not the particles' branch vector,
and has no linear part. Breaks are intergranular cracks; a broken joint slides with friction.
"""

from __future__ import annotations

import math

import numpy as np

from egbm.dem._jit import inline, kernel
from egbm.dem.laws.base import (
    B_ENERGY,
    B_FN,
    B_FS,
    B_NX,
    B_NY,
    B_X,
    B_Y,
    BONDED,
    BROKEN_SHEAR,
    BROKEN_TENSION,
    KH_FRIC,
    OVERLAP_NEVER,
    ContactLaw,
    Field,
    StaticRows,
    cross,
    evaluate_from,
    first_root,
    frame_rows,
)

CODE = 2
# kp columns: joint normal, mu; k_n A, k_s A, sigma_c A, c A, tan(phi)
K_SNX, K_SNY, K_SMU = 0, 1, 2
K_KNA, K_KSA, K_TENA, K_COHA, K_TAN = 3, 4, 6, 7, 8
# kh columns: normal force, shear force, joint-normal overlap u_n
KH_SFN, KH_SFS, KH_SUN = 3, 4, 5

FIELDS = {
    "sj_kn": Field(default=None, check="positive"),
    "sj_ks": Field(default=None, check="positive"),
    "sj_radius": Field(default=None, check="positive"),
    "sj_ten": Field(default=None, check="positive_or_inf"),
    "sj_coh": Field(default=None, check="positive_or_inf"),
    "sj_fa_deg": Field(default=None, check="angle"),
    "sj_mu": Field(default=None, check="nonnegative"),
    "sj_normal": Field(shape=(2,), default=None, check="unit_normal"),
}


@inline
def update(dn, ds, fn, fs, un, state, kna, ksa, ten_a, coh_a, tan_fa, mu):
    """Smooth joint increment on per-contact constants.

    dn, ds: increments along and across the joint normal [m]; un joint-normal overlap [m];
    kna = k_n A, ksa = k_s A [N/m]; ten_a = sigma_c A, coh_a = c A [N]. Returns
    (fn, fs, un, state, slip_work [J]).
    """
    fn = fn + kna * dn
    trial = fs - ksa * ds
    un = un + dn
    if state == BONDED:
        if fn <= -ten_a:
            return 0.0, 0.0, un, BROKEN_TENSION, 0.0
        # tau_c A = c A + (fn / A) tan(phi) A
        if abs(trial) < coh_a + fn * tan_fa:
            return fn, trial, un, BONDED, 0.0
        state = BROKEN_SHEAR
    if un <= 0.0:
        return 0.0, 0.0, un, state, 0.0
    if fn < 0.0:
        fn = 0.0
    limit = mu * fn
    if abs(trial) >= limit:
        slip = (abs(trial) - limit) / ksa if ksa > 0.0 else 0.0
        return fn, math.copysign(limit, trial), un, state, limit * slip
    return fn, trial, un, state, 0.0


@inline
def respond(c, i, j, step, dt_inc, pos, omg, cstate, kp, kh, brk_step, brk, overlap_limit, ri,
            rj, dist, gap, nx, ny, mnx, mny, vrx, vry):
    """One smooth-joint contact from the pair's kinematics
    (:func:`egbm.dem.laws.base.kinematics`). Returns (fx, fy, mi, mj, bad) (never bad: a
    joint's overlap is its own business)."""
    snx = kp[c, K_SNX]
    sny = kp[c, K_SNY]
    dn = -(vrx * snx + vry * sny) * dt_inc
    ds = (-vrx * sny + vry * snx) * dt_inc
    ofn = kh[c, KH_SFN]
    ofs = kh[c, KH_SFS]
    kna = kp[c, K_KNA]
    ksa = kp[c, K_KSA]
    fn, fs, un, state, slip = update(dn, ds, ofn, ofs, kh[c, KH_SUN], cstate[c], kna, ksa,
                                     kp[c, K_TENA], kp[c, K_COHA], kp[c, K_TAN], kp[c, K_SMU])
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
    return (fx, fy, -cross(ai * nx, ai * ny, fx, fy), cross(aj * nx, aj * ny, fx, fy), False)


#: one smooth-joint contact through the per-contact path (the block loop's reference)
evaluate = evaluate_from(respond, "sjoint")


def constants(fields: dict, thickness: float, kp: np.ndarray) -> None:
    """The joint's kp columns from sj_normal, sj_mu, sj_kn, sj_ks [Pa/m], sj_radius [m],
    sj_ten, sj_coh [Pa] and sj_fa_deg [deg]."""
    sarea = 2.0 * fields["sj_radius"] * thickness
    kp[:, K_SNX] = fields["sj_normal"][:, 0]
    kp[:, K_SNY] = fields["sj_normal"][:, 1]
    kp[:, K_SMU] = fields["sj_mu"]
    kp[:, K_KNA] = fields["sj_kn"] * sarea
    kp[:, K_KSA] = fields["sj_ks"] * sarea
    kp[:, K_TENA] = fields["sj_ten"] * sarea
    kp[:, K_COHA] = fields["sj_coh"] * sarea
    kp[:, K_TAN] = np.tan(np.radians(fields["sj_fa_deg"]))


def bond_radius(fields: dict) -> np.ndarray:
    return fields["sj_radius"]


def energy(kp, kh, bonded):
    """0.5 (fn^2 / k_n A + fs^2 / k_s A) of every joint, bonded or sliding [J]."""
    with np.errstate(divide="ignore", invalid="ignore"):
        return 0.5 * kh[:, KH_SFN] ** 2 / kp[:, K_KNA] + 0.5 * kh[:, KH_SFS] ** 2 / kp[:, K_KSA]


def timestep_stiffness(kp, bonded):
    """A joint adds k_n A and k_s A whether bonded or not (it stays in contact)."""
    return kp[:, K_KNA].copy(), kp[:, K_KSA].copy(), np.zeros(kp.shape[0])


def stiffness(kna, ksa):
    """(k_normal, k_shear) [N/m] of bonded smooth joints along and across the joint normal
    (k_n A, k_s A). A bonded joint carries tension as well as compression."""

    return np.asarray(kna, float), np.asarray(ksa, float)


def static_rows(geometry, kp, bonded):
    """Rows along and across the joint's own normal: bilateral for the bonded joints; for a
    broken joint a unilateral normal row (the joint-normal overlap u_n, or the force's
    equivalent where it overlaps) and a shear row that slides at sj_mu (none where sj_mu is
    0: the broken joint slides freely)."""
    jbn, jbs = frame_rows(geometry["tangent"], kp[:, [K_SNX, K_SNY]], geometry["arm_i"],
                          geometry["arm_j"])
    kjn, kjs = stiffness(kp[:, K_KNA], kp[:, K_KSA])
    rows = [StaticRows(bonded, jbn, kjn, 1.0, KH_SFN), StaticRows(bonded, jbs, kjs, -1.0, KH_SFS)]
    kh = geometry.get("history")
    broken = ~bonded
    if kh is not None and np.any(broken):
        un, fn, fs = kh[:, KH_SUN], kh[:, KH_SFN], kh[:, KH_SFS]
        with np.errstate(divide="ignore", invalid="ignore"):
            overlap = np.where(un > 0.0, np.where(kjn > 0, fn / kjn, 0.0), un)
            shear = np.where(kjs > 0, -fs / kjs, 0.0)
        rows.append(StaticRows(broken, jbn, kjn, 1.0, KH_SFN, kind="normal", offset=overlap))
        rows.append(StaticRows(broken & (kp[:, K_SMU] > 0), jbs, kjs, -1.0, KH_SFS,
                               kind="shear", offset=shear, mu=kp[:, K_SMU]))
    return rows


def static_history(kh, contacts, role, strain):
    """A static state sets the joint-normal overlap u_n to the normal row's strain (role 0:
    bonded joints, 2: broken ones)."""
    if role in (0, 2):
        kh[contacts, KH_SUN] = strain


def break_factor(f_unit, f_offset, kp):
    """Load factor at which each bonded joint breaks (criteria of :func:`update`): tension
    fn <= -sigma_c A, shear |fs| >= c A + fn tan(phi), for fn = fn0 + d fn1, fs = fs0 + d fs1
    [N] (columns 0 and 1). Returns (d_break, mode) as the parallel bond's."""
    return break_factor_of(f_unit[:, 0], f_unit[:, 1], f_offset[:, 0], f_offset[:, 1],
                           kp[:, K_TENA], kp[:, K_COHA], kp[:, K_TAN])


def break_factor_of(fn1, fs1, fn0, fs0, ten_a, coh_a, tan_fa):
    """:func:`break_factor` on separate arrays."""
    fn1, fs1, fn0, fs0 = (np.asarray(a, float) for a in (fn1, fs1, fn0, fs0))
    d_ten = first_root(-fn1, -fn0 - ten_a)
    d_shr = np.minimum(first_root(fs1 - fn1 * tan_fa, fs0 - fn0 * tan_fa - coh_a),
                       first_root(-fs1 - fn1 * tan_fa, -fs0 - fn0 * tan_fa - coh_a))
    mode = np.where(d_ten <= d_shr, BROKEN_TENSION, BROKEN_SHEAR).astype(np.int8)
    return np.minimum(d_ten, d_shr), mode


@kernel
def single_sjoint(dn, ds, fn, fs, un, state, kn, ks, rbar, thick, ten, coh, tan_fa, mu):
    """One smooth-joint update from the model's raw parameters (for tests and diagnostics)."""
    area = 2.0 * rbar * thick
    return update(dn, ds, fn, fs, un, state, kn * area, ks * area, ten * area, coh * area,
                  tan_fa, mu)


LAW = ContactLaw(
    name="sjoint", code=CODE, crack_kind="intergranular", fields=FIELDS, starts_bonded=True,
    linear_part=False, overlap_check=OVERLAP_NEVER, n_kp=9, n_kh=6, evaluate=evaluate,
    respond=respond,
    constants=constants, bond_radius=bond_radius, energy=energy,
    timestep_stiffness=timestep_stiffness, static_rows=static_rows, break_factor=break_factor,
    history_names={"joint_fn": KH_SFN, "joint_fs": KH_SFS, "joint_un": KH_SUN,
                   "friction_work": KH_FRIC},
    normal_force_column=KH_SFN,
    # tension F_n <= -sigma_c A; shear |F_s| >= c A + F_n tan(phi): both later for larger values
    strength_fields={"sj_ten": None, "sj_coh": None},
    static_history=static_history, doc="smooth joint (sj_*) along a grain boundary")
