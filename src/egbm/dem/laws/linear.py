"""Linear frictional no-tension contact (contact-laws.md section 1.2): model-file code 0.

The neighbour search's contacts use it too (with constants from the minerals' moduli). It has
no columns of its own beyond the shared linear part (``K_KN``, ``K_KS``, ``K_MU``) and holds
only that part's energy, so its own energy and time-step share are zero.
"""

from __future__ import annotations

import numpy as np

from egbm.dem._jit import inline, kernel
from egbm.dem.laws.base import (
    K_KN,
    K_KS,
    K_MU,
    KH_FNL,
    KH_FRIC,
    KH_FS,
    OVERLAP_ALWAYS,
    ContactLaw,
    kinematics,
    linear_update,
)

CODE = 0


@inline
def evaluate(c, step, dt_inc, pos, vel, omg, radius, ci, cj, cstate, kp, kh, brk_step, brk,
             overlap_limit):
    """One linear contact; an open contact with no shear history is skipped early (zero
    force). Returns (fx, fy, mi, mj, bad)."""
    i = np.uintp(ci[c])
    j = np.uintp(cj[c])
    ri = radius[i]
    rj = radius[j]
    dx = pos[j, 0] - pos[i, 0]
    dy = pos[j, 1] - pos[i, 1]
    lim = ri + rj
    if dx * dx + dy * dy > lim * lim and kh[c, KH_FS] == 0.0:
        kh[c, KH_FNL] = 0.0
        return 0.0, 0.0, 0.0, 0.0, False
    ri, rj, dist, gap, nx, ny, mnx, mny, vrx, vry = kinematics(i, j, pos, vel, omg, radius,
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
    return fx, fy, -ai * fs, (ai - dist) * fs, -gap > overlap_limit * min(ri, rj)


def constants(fields: dict, thickness: float, kp: np.ndarray) -> None:
    """No columns beyond the shared linear part (filled from ``contact_*`` by the engine)."""


def stiffness(kn, ks, mu):
    """(k_normal, k_shear) [N/m] of linear contacts in compression, sticking: the shear
    stiffness is 0 where ``mu`` is 0 (a frictionless contact slides freely)."""

    kn = np.asarray(kn, float)
    return kn, np.where(np.asarray(mu, float) > 0.0, np.asarray(ks, float), 0.0)


def linear_energy(kp, kh):
    """Strain energy of the linear part, 0.5 fn^2 / k_n + 0.5 fs^2 / k_s [J]."""
    with np.errstate(divide="ignore", invalid="ignore"):
        return 0.5 * kh[:, KH_FNL] ** 2 / kp[:, K_KN] + 0.5 * kh[:, KH_FS] ** 2 / kp[:, K_KS]


@kernel
def single_linear(overlap, ds, fs, kn, ks, mu):
    """One linear-contact update outside the time loop (for tests and diagnostics)."""
    return linear_update(overlap, ds, fs, kn, ks, mu)


LAW = ContactLaw(
    name="linear", code=CODE, crack_kind=None, fields={}, starts_bonded=False,
    linear_part=True, overlap_check=OVERLAP_ALWAYS, n_kp=3, n_kh=3, evaluate=evaluate,
    constants=constants,
    doc="linear frictional no-tension contact (contact_kn, contact_ks, contact_mu)")
