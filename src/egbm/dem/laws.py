"""Contact laws as small pure scalar functions (contact-laws.md sections 1 and 2).

Each law takes the increments of one contact over one step, its stored history and its
per-contact constants (stiffness times area, strength times area: precomputed once, so the
time loop streams fewer numbers per contact) and returns the new history. The time loop in :mod:`egbm.dem.kernels` calls them per contact;
tests call the same functions through :func:`single_pbond` etc. and compare them with the
plain-Python references in ``tests/dem/naive.py``.

Sign conventions: normal force positive in compression, stress positive in tension,
increments ``dn`` positive when the balls close, ``ds`` along t = (-n_y, n_x).
"""

from __future__ import annotations

import math

import numpy as np

from egbm.dem._jit import inline, kernel

#: bond/joint states (PFC ``pb_state``/``sj_state``)
NEVER_BONDED = 0
BROKEN_TENSION = 1
BROKEN_SHEAR = 2
BONDED = 3


@inline
def linear_update(overlap, ds, fs, kn, ks, mu):
    """Linear frictional no-tension contact (section 1.2).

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


@inline
def pbond_update(dn, ds, dtheta, fn, fs, mom, kna, ksa, kni, ten_a, coh_a, tan_fa, cm):
    """Parallel bond increment and strength check (section 1.3), on per-contact constants.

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
def sjoint_update(dn, ds, fn, fs, un, state, kna, ksa, ten_a, coh_a, tan_fa, mu):
    """Smooth joint increment (section 2.2), dilation angle 0, on per-contact constants.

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
def pbond_constants(kn, ks, rbar, thick, ten, coh, mcf):
    """(kna, ksa, kni, ten_a, coh_a, cm) of a parallel bond from its per-area stiffnesses
    [Pa/m], radius [m], thickness [m], strengths [Pa] and moment-contribution factor."""
    area = 2.0 * rbar * thick
    inertia = (2.0 / 3.0) * rbar * rbar * rbar * thick
    return kn * area, ks * area, kn * inertia, ten * area, coh * area, mcf * rbar * area / inertia


@kernel
def single_linear(overlap, ds, fs, kn, ks, mu):
    """One linear-contact update outside the time loop (for tests and diagnostics)."""
    return linear_update(overlap, ds, fs, kn, ks, mu)


@kernel
def single_pbond(dn, ds, dtheta, fn, fs, mom, kn, ks, rbar, thick, ten, coh, tan_fa, mcf):
    """One parallel-bond update from the model's raw parameters (for tests and diagnostics)."""
    kna, ksa, kni, ten_a, coh_a, cm = pbond_constants(kn, ks, rbar, thick, ten, coh, mcf)
    return pbond_update(dn, ds, dtheta, fn, fs, mom, kna, ksa, kni, ten_a, coh_a, tan_fa, cm)


@kernel
def single_sjoint(dn, ds, fn, fs, un, state, kn, ks, rbar, thick, ten, coh, tan_fa, mu):
    """One smooth-joint update from the model's raw parameters (for tests and diagnostics)."""
    area = 2.0 * rbar * thick
    return sjoint_update(dn, ds, fn, fs, un, state, kn * area, ks * area, ten * area,
                         coh * area, tan_fa, mu)


# ---------------------------------------------------------------------------------- statics
# Small-displacement stiffness and strength of each law over flat arrays of contacts (numpy,
# SI), for the static solver of :mod:`egbm.dem.static`. Each law's functions take the
# per-contact constants of the time loop (``kernels.K_*`` columns) and nothing else.

def linear_stiffness(kn, ks, mu):
    """(k_normal, k_shear) [N/m] of linear contacts in compression, sticking: the shear
    stiffness is 0 where ``mu`` is 0 (a frictionless contact slides freely)."""

    kn = np.asarray(kn, float)
    return kn, np.where(np.asarray(mu, float) > 0.0, np.asarray(ks, float), 0.0)


def pbond_stiffness(kna, ksa, kni):
    """(k_normal [N/m], k_shear [N/m], k_bending [N m/rad]) of intact parallel bonds:
    kbar_n A, kbar_s A, kbar_n I (contact-laws.md section 1.3)."""

    return np.asarray(kna, float), np.asarray(ksa, float), np.asarray(kni, float)


def sjoint_stiffness(kna, ksa):
    """(k_normal, k_shear) [N/m] of bonded smooth joints along and across the joint normal
    (k_n A, k_s A; section 2.2). A bonded joint carries tension as well as compression."""

    return np.asarray(kna, float), np.asarray(ksa, float)


def _first_root(slope, value0):
    """Smallest d >= 0 with slope * d + value0 >= 0, per element (inf if never; 0 if already)."""

    slope = np.asarray(slope, float)
    value0 = np.asarray(value0, float)
    with np.errstate(divide="ignore", invalid="ignore"):
        root = np.where(slope > 0.0, -value0 / slope, np.inf)
    return np.where(value0 >= 0.0, 0.0, np.maximum(root, 0.0))


def pbond_break_factor(fn1, fs1, m1, fn0, fs0, m0, ten_a, coh_a, tan_fa, cm):
    """Load factor at which each intact parallel bond reaches its strength, for bond forces
    that grow affinely with the load factor d: fn = fn0 + d fn1 [N] (compression positive),
    fs = fs0 + d fs1 [N], M = m0 + d m1 [N m].

    The criteria are those of :func:`pbond_update`: tension -fn + cm |M| >= sigma_c A (with
    the moment term of mcf = beta-bar), shear |fs| >= c A - sigma A tan(phi) with sigma A =
    -fn (below the tensile strength, the only range reached before a tensile break).
    Returns (d_break (C,), mode (C,) BROKEN_TENSION or BROKEN_SHEAR); inf where never.
    """

    fn1, fs1, m1, fn0, fs0, m0 = (np.asarray(a, float) for a in (fn1, fs1, m1, fn0, fs0, m0))
    d_ten = np.full(fn1.shape, np.inf)
    d_shr = np.full(fn1.shape, np.inf)
    for sign in (1.0, -1.0):  # |M| = max(M, -M): each branch is affine in d
        d_ten = np.minimum(d_ten, _first_root(-fn1 + sign * cm * m1,
                                              -fn0 + sign * cm * m0 - ten_a))
        d_shr = np.minimum(d_shr, _first_root(sign * fs1 - fn1 * tan_fa,
                                              sign * fs0 - fn0 * tan_fa - coh_a))
    mode = np.where(d_ten <= d_shr, BROKEN_TENSION, BROKEN_SHEAR).astype(np.int8)
    return np.minimum(d_ten, d_shr), mode


def sjoint_break_factor(fn1, fs1, fn0, fs0, ten_a, coh_a, tan_fa):
    """Load factor at which each bonded smooth joint breaks (criteria of
    :func:`sjoint_update`): tension fn <= -sigma_c A, shear |fs| >= c A + fn tan(phi), for
    fn = fn0 + d fn1, fs = fs0 + d fs1 [N]. Returns (d_break, mode) as
    :func:`pbond_break_factor`."""

    fn1, fs1, fn0, fs0 = (np.asarray(a, float) for a in (fn1, fs1, fn0, fs0))
    d_ten = _first_root(-fn1, -fn0 - ten_a)
    d_shr = np.minimum(_first_root(fs1 - fn1 * tan_fa, fs0 - fn0 * tan_fa - coh_a),
                       _first_root(-fs1 - fn1 * tan_fa, -fs0 - fn0 * tan_fa - coh_a))
    mode = np.where(d_ten <= d_shr, BROKEN_TENSION, BROKEN_SHEAR).astype(np.int8)
    return np.minimum(d_ten, d_shr), mode
