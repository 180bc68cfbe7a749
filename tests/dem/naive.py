"""Plain-Python references of the contact laws (contact-laws.md sections 1-2), written to be
obviously right rather than fast. Tests compare the jitted laws against these."""

import math


def linear(overlap, ds, fs, kn, ks, mu):
    if overlap <= 0:
        return 0.0, 0.0
    fn = kn * overlap
    trial = fs - ks * ds
    return fn, max(-mu * fn, min(mu * fn, trial))


def pbond(dn, ds, dtheta, fn, fs, mom, kn, ks, rbar, thick, ten, coh, fa_deg, mcf):
    area = 2 * rbar * thick
    inertia = 2 / 3 * rbar**3 * thick
    fn += kn * area * dn
    fs -= ks * area * ds
    mom -= kn * inertia * dtheta
    sigma = -fn / area
    if sigma + mcf * abs(mom) * rbar / inertia >= ten:
        return 0.0, 0.0, 0.0, 1
    if abs(fs) / area >= coh - min(sigma, ten) * math.tan(math.radians(fa_deg)):
        return 0.0, 0.0, 0.0, 2
    return fn, fs, mom, 3


def sjoint(dn, ds, fn, fs, un, state, kn, ks, rbar, thick, ten, coh, fa_deg, mu):
    area = 2 * rbar * thick
    fn += kn * area * dn
    trial = fs - ks * area * ds
    un += dn
    if state == 3:
        if fn <= -ten * area:
            return 0.0, 0.0, un, 1
        if abs(trial) < (coh + fn / area * math.tan(math.radians(fa_deg))) * area:
            return fn, trial, un, 3
        state = 2
    if un <= 0:
        return 0.0, 0.0, un, state
    fn = max(fn, 0.0)
    return fn, max(-mu * fn, min(mu * fn, trial)), un, state
