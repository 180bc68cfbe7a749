"""A test-only fourth contact law: a tension-softening bond on a linear contact.

It shows what adding a law takes (this module plus ``egbm.dem.laws.register`` or
``egbm --contact-law softbond_law``): model keys ``sb_kn`` [Pa/m], ``sb_radius`` [m],
``sb_ten`` [Pa] and ``sb_wc`` [m]; the bond carries a normal force only, elastic up to the
tensile strength at opening u_peak = sigma_c A / (k_n A), then softening linearly to zero over a
further opening ``sb_wc``, where it breaks ("softening" cracks).
"""

from __future__ import annotations

import numpy as np

from egbm.dem._jit import inline
from egbm.dem.laws.base import (
    B_ENERGY,
    B_FN,
    B_NX,
    B_NY,
    B_X,
    B_Y,
    BONDED,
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
    first_root,
    frame_rows,
    kinematics,
    linear_update,
)

CODE = 9
K_KNA, K_TENA, K_WC = 3, 4, 5
KH_BFN, KH_OPEN = 3, 4


def bond_force(opening, kna, ten_a, wc):
    """Plain-Python reference: the bond's normal force [N] (compression positive) at an
    opening [m], and whether it has broken."""
    u_peak = ten_a / kna
    if opening <= u_peak:
        return -kna * opening, False
    if opening < u_peak + wc:
        return -ten_a * (1.0 - (opening - u_peak) / wc), False
    return 0.0, True


@inline
def evaluate(c, step, dt_inc, pos, vel, omg, radius, ci, cj, cstate, kp, kh, brk_step, brk,
             overlap_limit):
    i = ci[c]
    j = cj[c]
    ri, rj, dist, gap, nx, ny, mnx, mny, vrx, vry = kinematics(i, j, pos, vel, omg, radius,
                                                                dt_inc)
    ds = (-vrx * mny + vry * mnx) * dt_inc
    fn, fs, slip = linear_update(-gap, ds, kh[c, KH_FS], kp[c, K_KN], kp[c, K_KS], kp[c, K_MU])
    kh[c, KH_FS] = fs
    kh[c, KH_FNL] = fn
    if slip != 0.0:
        kh[c, KH_FRIC] += slip
    bad = False
    if cstate[c] == BONDED:
        dn = -(vrx * mnx + vry * mny) * dt_inc
        opening = kh[c, KH_OPEN] - dn
        kna = kp[c, K_KNA]
        ten_a = kp[c, K_TENA]
        wc = kp[c, K_WC]
        u_peak = ten_a / kna
        if opening <= u_peak:
            bfn = -kna * opening
        elif opening < u_peak + wc:
            bfn = -ten_a * (1.0 - (opening - u_peak) / wc)
        else:
            brk_step[c] = step
            brk[c, B_NX] = nx
            brk[c, B_NY] = ny
            brk[c, B_FN] = kh[c, KH_BFN]
            brk[c, B_ENERGY] = 0.5 * ten_a * (u_peak + wc)
            brk[c, B_X] = pos[i, 0] + (ri + 0.5 * gap) * nx
            brk[c, B_Y] = pos[i, 1] + (ri + 0.5 * gap) * ny
            cstate[c] = BROKEN_TENSION
            bfn = 0.0
        kh[c, KH_OPEN] = opening
        kh[c, KH_BFN] = bfn
        fn += bfn
    else:
        bad = -gap > overlap_limit * min(ri, rj)
    fx = fn * nx - fs * ny
    fy = fn * ny + fs * nx
    ai = ri + 0.5 * gap
    return fx, fy, -ai * fs, (ai - dist) * fs, bad


def constants(fields, thickness, kp):
    area = 2.0 * fields["sb_radius"] * thickness
    kp[:, K_KNA] = fields["sb_kn"] * area
    kp[:, K_TENA] = fields["sb_ten"] * area
    kp[:, K_WC] = fields["sb_wc"]


def energy(kp, kh, bonded):
    return np.where(bonded, 0.5 * kh[:, KH_BFN] ** 2 / kp[:, K_KNA], 0.0)


def timestep_stiffness(kp, bonded):
    zero = np.zeros(kp.shape[0])
    return np.where(bonded, kp[:, K_KNA], zero), zero, zero


def static_rows(geometry, kp, bonded):
    bn, _ = frame_rows(geometry["tangent"], geometry["normal"], geometry["arm_i"],
                       geometry["arm_j"])
    return [StaticRows(bonded, bn, kp[:, K_KNA].copy(), 1.0, KH_BFN)]


def break_factor(f_unit, f_offset, kp):
    """The end of the elastic range (the peak): tension -fn >= sigma_c A."""
    d = first_root(-f_unit[:, 0], -f_offset[:, 0] - kp[:, K_TENA])
    return d, np.full(d.shape, BROKEN_TENSION, np.int8)


LAW = ContactLaw(
    name="softbond", code=CODE, crack_kind="softening",
    fields={"sb_kn": Field(default=None, check="positive"),
            "sb_radius": Field(default=None, check="positive"),
            "sb_ten": Field(default=None, check="positive"),
            "sb_wc": Field(default=None, check="positive")},
    starts_bonded=True, linear_part=True, overlap_check=OVERLAP_UNBONDED, n_kp=6, n_kh=5,
    evaluate=evaluate, constants=constants, bond_radius=lambda f: f["sb_radius"],
    energy=energy, timestep_stiffness=timestep_stiffness, static_rows=static_rows,
    break_factor=break_factor, normal_force_column=KH_BFN,
    history_names={"softbond_fn": KH_BFN, "softbond_opening": KH_OPEN}, jit_cache=False,
    doc="test-only tension-softening bond")
