"""Contact laws as small pure scalar functions (contact-laws.md sections 1 and 2).

Each law takes the increments of one contact over one step and its stored history and
returns the new history. The time loop in :mod:`egbm.dem.kernels` calls them per contact;
tests call the same functions through :func:`single_pbond` etc. and compare them with the
plain-Python references in ``tests/dem/naive.py``.

Sign conventions: normal force positive in compression, stress positive in tension,
increments ``dn`` positive when the balls close, ``ds`` along t = (-n_y, n_x).
"""

from __future__ import annotations

import math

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
def pbond_update(dn, ds, dtheta, fn, fs, mom, kn, ks, rbar, thick, ten, coh, tan_fa, mcf):
    """Parallel bond increment and strength check (section 1.3).

    kn, ks per unit area [Pa/m]; rbar bond radius [m]; thick t [m]; ten, coh [Pa].
    Returns (fn [N], fs [N], moment [N m], state) with state BONDED or a break code; on a
    break the returned force and moment are zero.
    """
    area = 2.0 * rbar * thick
    inertia = (2.0 / 3.0) * rbar * rbar * rbar * thick
    fn = fn + kn * area * dn
    fs = fs - ks * area * ds
    mom = mom - kn * inertia * dtheta
    sigma_n = -fn / area
    sigma_max = sigma_n + mcf * abs(mom) * rbar / inertia
    if sigma_max >= ten:
        return 0.0, 0.0, 0.0, BROKEN_TENSION
    tau_c = coh - min(sigma_n, ten) * tan_fa
    if abs(fs) / area >= tau_c:
        return 0.0, 0.0, 0.0, BROKEN_SHEAR
    return fn, fs, mom, BONDED


@inline
def sjoint_update(dn, ds, fn, fs, un, state, kn, ks, rbar, thick, ten, coh, tan_fa, mu):
    """Smooth joint increment (section 2.2), dilation angle 0.

    dn, ds: increments along and across the joint normal [m]; un joint-normal overlap [m];
    kn, ks per unit area [Pa/m]. Returns (fn, fs, un, state, slip_work [J]).
    """
    area = 2.0 * rbar * thick
    kna = kn * area
    ksa = ks * area
    fn = fn + kna * dn
    trial = fs - ksa * ds
    un = un + dn
    if state == BONDED:
        if fn <= -ten * area:
            return 0.0, 0.0, un, BROKEN_TENSION, 0.0
        tau_c = coh + (fn / area) * tan_fa
        if abs(trial) < tau_c * area:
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


@kernel
def single_linear(overlap, ds, fs, kn, ks, mu):
    """One linear-contact update outside the time loop (for tests and diagnostics)."""
    return linear_update(overlap, ds, fs, kn, ks, mu)


@kernel
def single_pbond(dn, ds, dtheta, fn, fs, mom, kn, ks, rbar, thick, ten, coh, tan_fa, mcf):
    """One parallel-bond update outside the time loop (for tests and diagnostics)."""
    return pbond_update(dn, ds, dtheta, fn, fs, mom, kn, ks, rbar, thick, ten, coh, tan_fa, mcf)


@kernel
def single_sjoint(dn, ds, fn, fs, un, state, kn, ks, rbar, thick, ten, coh, tan_fa, mu):
    """One smooth-joint update outside the time loop (for tests and diagnostics)."""
    return sjoint_update(dn, ds, fn, fs, un, state, kn, ks, rbar, thick, ten, coh, tan_fa, mu)
