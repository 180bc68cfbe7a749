"""Parallel bond on top of a linear contact (contact-laws.md section 1.3): model-file code 1.

Breaks inside a grain are intragranular cracks. Per-contact constants are what the update uses
directly (stiffness times area or inertia, strength times area), so a contact streams 10
numbers instead of the file's 10 raw parameters plus the geometry.
"""

from __future__ import annotations

import numpy as np

from egbm.dem._jit import inline, kernel
from egbm.dem.laws.base import (
    B_ENERGY,
    B_FN,
    B_FS,
    B_M,
    B_NX,
    B_NY,
    B_X,
    B_Y,
    BONDED,
    BROKEN_SHEAR,
    BROKEN_TENSION,
    K_KN,
    K_KS,
    K_MU,
    KH_FNL,
    KH_FRIC,
    KH_FS,
    OVERLAP_UNBONDED,
    ContactLaw,
    Field,
    StaticRows,
    evaluate_from,
    first_root,
    linear_update,
)

CODE = 1
# kp columns: kbar_n A, kbar_s A, kbar_n I, sigma_c A, c A, tan(phi), mcf Rbar A / I
K_KNA, K_KSA, K_KNI, K_TENA, K_COHA, K_TAN, K_CM = 3, 4, 5, 6, 7, 8, 9
# kh columns: bond normal force, shear force, moment
KH_PFN, KH_PFS, KH_PM = 3, 4, 5

FIELDS = {
    "pb_kn": Field(default=None, check="positive"),
    "pb_ks": Field(default=None, check="positive"),
    "pb_radius": Field(default=None, check="positive"),
    "pb_ten": Field(default=None, check="positive_or_inf"),
    "pb_coh": Field(default=None, check="positive_or_inf"),
    "pb_fa_deg": Field(default=None, check="angle"),
    "pb_mcf": Field(default=1.0, check="fraction"),
    "pb_ten_intact": Field(default="pb_ten"),
    "pb_coh_intact": Field(default="pb_coh"),
}


@inline
def update(dn, ds, dtheta, fn, fs, mom, kna, ksa, kni, ten_a, coh_a, tan_fa, cm):
    """Parallel bond increment and strength check, on per-contact constants.

    kna = kbar_n A [N/m], ksa = kbar_s A [N/m], kni = kbar_n I [N m/rad]; ten_a = sigma_c A,
    coh_a = c A [N]; tan_fa = tan(phi); cm = mcf Rbar A / I [1/m] (so that sigma_max A =
    -fn + cm |M|). Returns (fn [N], fs [N], moment [N m], state) with state BONDED or a break
    code; on a break the returned force and moment are zero.
    """
    fn = fn + kna * dn
    fs = fs - ksa * ds
    mom = mom - kni * dtheta
    if -fn + cm * abs(mom) >= ten_a:
        return 0.0, 0.0, 0.0, BROKEN_TENSION
    # tau_c A = c A - min(sigma, sigma_c) A tan(phi), sigma = -fn / A
    if abs(fs) >= coh_a - min(-fn, ten_a) * tan_fa:
        return 0.0, 0.0, 0.0, BROKEN_SHEAR
    return fn, fs, mom, BONDED


@inline
def respond(c, i, j, step, dt_inc, pos, omg, cstate, kp, kh, brk_step, brk, overlap_limit, ri,
            rj, dist, gap, nx, ny, mnx, mny, vrx, vry):
    """One parallel-bond contact (linear part plus bond) from the pair's kinematics
    (:func:`egbm.dem.laws.base.kinematics`). Returns (fx, fy, mi, mj, bad): force on j,
    moments on i and j, and whether a bond-free overlap is beyond the limit."""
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
        pfn, pfs, pm, state = update(dn, ds, dtheta, ofn, ofs, om, kp[c, K_KNA], kp[c, K_KSA],
                                     kp[c, K_KNI], kp[c, K_TENA], kp[c, K_COHA], kp[c, K_TAN],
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


#: one parallel-bond contact through the per-contact path (the block loop's reference)
evaluate = evaluate_from(respond, "pbond")


@inline
def bond_constants(kn, ks, rbar, thick, ten, coh, mcf):
    """(kna, ksa, kni, ten_a, coh_a, cm) of a parallel bond from its per-area stiffnesses
    [Pa/m], radius [m], thickness [m], strengths [Pa] and moment-contribution factor."""
    area = 2.0 * rbar * thick
    inertia = (2.0 / 3.0) * rbar * rbar * rbar * thick
    return kn * area, ks * area, kn * inertia, ten * area, coh * area, mcf * rbar * area / inertia


def constants(fields: dict, thickness: float, kp: np.ndarray) -> None:
    """The bond's kp columns from pb_kn, pb_ks [Pa/m], pb_radius [m], pb_ten, pb_coh [Pa],
    pb_fa_deg [deg] and pb_mcf."""
    rb = fields["pb_radius"]
    area = 2.0 * rb * thickness
    inertia = (2.0 / 3.0) * rb**3 * thickness
    kp[:, K_KNA] = fields["pb_kn"] * area
    kp[:, K_KSA] = fields["pb_ks"] * area
    kp[:, K_KNI] = fields["pb_kn"] * inertia
    kp[:, K_TENA] = fields["pb_ten"] * area
    kp[:, K_COHA] = fields["pb_coh"] * area
    kp[:, K_TAN] = np.tan(np.radians(fields["pb_fa_deg"]))
    kp[:, K_CM] = fields["pb_mcf"] * rb * area / inertia


def bond_radius(fields: dict) -> np.ndarray:
    return fields["pb_radius"]


def energy(kp, kh, bonded):
    """0.5 (fn^2 / kbar_n A + fs^2 / kbar_s A + M^2 / kbar_n I) of intact bonds [J]."""
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(bonded, 0.5 * kh[:, KH_PFN] ** 2 / kp[:, K_KNA]
                        + 0.5 * kh[:, KH_PFS] ** 2 / kp[:, K_KSA]
                        + 0.5 * kh[:, KH_PM] ** 2 / kp[:, K_KNI], 0.0)


def timestep_stiffness(kp, bonded):
    """An intact bond adds kbar_n A, kbar_s A and kbar_n I to its particles' sums."""
    zero = np.zeros(kp.shape[0])
    return (np.where(bonded, kp[:, K_KNA], zero), np.where(bonded, kp[:, K_KSA], zero),
            np.where(bonded, kp[:, K_KNI], zero))


def stiffness(kna, ksa, kni):
    """(k_normal [N/m], k_shear [N/m], k_bending [N m/rad]) of intact parallel bonds:
    kbar_n A, kbar_s A, kbar_n I (contact-laws.md section 1.3)."""

    return np.asarray(kna, float), np.asarray(ksa, float), np.asarray(kni, float)


def static_rows(geometry, kp, bonded):
    """Normal, shear and bending rows of the intact bonds (bilateral)."""
    from egbm.dem.laws.base import frame_rows

    nrm, tan = geometry["normal"], geometry["tangent"]
    bn, bs = frame_rows(tan, nrm, geometry["arm_i"], geometry["arm_j"])
    bt = np.zeros((kp.shape[0], 6))
    bt[:, 2], bt[:, 5] = -1.0, 1.0
    kbn, kbs, kbr = stiffness(kp[:, K_KNA], kp[:, K_KSA], kp[:, K_KNI])
    return [StaticRows(bonded, bn, kbn, 1.0, KH_PFN), StaticRows(bonded, bs, kbs, -1.0, KH_PFS),
            StaticRows(bonded, bt, kbr, -1.0, KH_PM)]


def break_factor(f_unit, f_offset, kp):
    """Load factor at which each intact bond reaches its strength, for bond forces that grow
    affinely with the load factor d: fn = fn0 + d fn1 [N] (compression positive), fs = fs0 +
    d fs1 [N], M = m0 + d m1 [N m] (columns 0, 1, 2 of ``f_unit``/``f_offset``).

    The criteria are those of :func:`update`: tension -fn + cm |M| >= sigma_c A (with the
    moment term of mcf = beta-bar), shear |fs| >= c A - sigma A tan(phi) with sigma A = -fn
    (below the tensile strength, the only range reached before a tensile break). Returns
    (d_break (C,), mode (C,) BROKEN_TENSION or BROKEN_SHEAR); inf where never.
    """
    return break_factor_of(f_unit[:, 0], f_unit[:, 1], f_unit[:, 2], f_offset[:, 0],
                           f_offset[:, 1], f_offset[:, 2], kp[:, K_TENA], kp[:, K_COHA],
                           kp[:, K_TAN], kp[:, K_CM])


def break_factor_of(fn1, fs1, m1, fn0, fs0, m0, ten_a, coh_a, tan_fa, cm):
    """:func:`break_factor` on separate arrays."""
    fn1, fs1, m1, fn0, fs0, m0 = (np.asarray(a, float) for a in (fn1, fs1, m1, fn0, fs0, m0))
    d_ten = np.full(fn1.shape, np.inf)
    d_shr = np.full(fn1.shape, np.inf)
    for sign in (1.0, -1.0):  # |M| = max(M, -M): each branch is affine in d
        d_ten = np.minimum(d_ten, first_root(-fn1 + sign * cm * m1,
                                             -fn0 + sign * cm * m0 - ten_a))
        d_shr = np.minimum(d_shr, first_root(sign * fs1 - fn1 * tan_fa,
                                             sign * fs0 - fn0 * tan_fa - coh_a))
    mode = np.where(d_ten <= d_shr, BROKEN_TENSION, BROKEN_SHEAR).astype(np.int8)
    return np.minimum(d_ten, d_shr), mode


@kernel
def single_pbond(dn, ds, dtheta, fn, fs, mom, kn, ks, rbar, thick, ten, coh, tan_fa, mcf):
    """One parallel-bond update from the model's raw parameters (for tests and diagnostics)."""
    kna, ksa, kni, ten_a, coh_a, cm = bond_constants(kn, ks, rbar, thick, ten, coh, mcf)
    return update(dn, ds, dtheta, fn, fs, mom, kna, ksa, kni, ten_a, coh_a, tan_fa, cm)


LAW = ContactLaw(
    name="pbond", code=CODE, crack_kind="intragranular", fields=FIELDS, starts_bonded=True,
    linear_part=True, overlap_check=OVERLAP_UNBONDED, n_kp=10, n_kh=6, evaluate=evaluate, respond=respond,
    constants=constants, bond_radius=bond_radius, energy=energy,
    timestep_stiffness=timestep_stiffness, static_rows=static_rows, break_factor=break_factor,
    history_names={"bond_fn": KH_PFN, "bond_fs": KH_PFS, "bond_moment": KH_PM},
    normal_force_column=KH_PFN,
    # a stronger bond breaks no sooner: tension -F_n + cm |M| >= sigma_c A; shear |F_s| >=
    # c A - min(sigma, sigma_c) A tan(phi), where sigma < sigma_c once tension has not fired
    strength_fields={"pb_ten": "pb_ten_intact", "pb_coh": "pb_coh_intact"},
    doc="parallel bond (pb_*) on a linear contact")
