"""numba kernel of the genesis relaxation: FIRE over a fixed Verlet pair list.

Kept here (not in egbm.dem) because it is a genesis-only tool: unit stiffness, unit mass,
frictionless disks in a rigid box, no bonds. The caller rebuilds the pair list with
scipy's cKDTree whenever the kernel reports that a disk moved more than half the skin.
"""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True)
def _forces(pos, radius, pi, pj, box, f):
    n = pos.shape[0]
    for k in range(n):
        f[k, 0] = 0.0
        f[k, 1] = 0.0
    for c in range(pi.shape[0]):
        i = pi[c]
        j = pj[c]
        dx = pos[j, 0] - pos[i, 0]
        dy = pos[j, 1] - pos[i, 1]
        d2 = dx * dx + dy * dy
        rs = radius[i] + radius[j]
        if d2 < rs * rs and d2 > 0.0:
            d = np.sqrt(d2)
            ov = rs - d
            fx = ov * dx / d
            fy = ov * dy / d
            f[i, 0] -= fx
            f[i, 1] -= fy
            f[j, 0] += fx
            f[j, 1] += fy
    xmin, xmax, ymin, ymax = box[0], box[1], box[2], box[3]
    for k in range(n):
        r = radius[k]
        g = pos[k, 0] - xmin
        if g < r:
            f[k, 0] += r - g
        g = xmax - pos[k, 0]
        if g < r:
            f[k, 0] -= r - g
        g = pos[k, 1] - ymin
        if g < r:
            f[k, 1] += r - g
        g = ymax - pos[k, 1]
        if g < r:
            f[k, 1] -= r - g


@njit(cache=True)
def fire_relax(pos, vel, radius, pi, pj, box, ref, state, ftol, max_steps, max_disp):
    """Run FIRE steps in place.

    Parameters
    ----------
    pos, vel : (N, 2) float64
        Positions and velocities (reduced units), updated in place.
    radius : (N,) float64
    pi, pj : (P,) int64
        Verlet pair list (built from ``ref`` positions).
    box : (4,) float64
        xmin, xmax, ymin, ymax.
    ref : (N, 2) float64
        Positions at the last pair-list build.
    state : (3,) float64
        dt, alpha, count of positive-power steps; carried between calls.
    ftol : float
        Converged when max |F_i| < ftol.
    max_steps : int
    max_disp : float
        Return (status 1) once a disk moved more than this from ``ref``.

    Returns
    -------
    steps : int
    status : int
        0 converged, 1 pair list must be rebuilt, 2 step limit reached.
    """
    n = pos.shape[0]
    f = np.zeros_like(pos)
    dt = state[0]
    alpha = state[1]
    n_pos = state[2]
    dt_max = 0.5
    alpha0 = 0.1
    max_disp2 = max_disp * max_disp
    for step in range(max_steps):
        _forces(pos, radius, pi, pj, box, f)
        fmax2 = 0.0
        power = 0.0
        vv = 0.0
        ff = 0.0
        for k in range(n):
            a = f[k, 0] * f[k, 0] + f[k, 1] * f[k, 1]
            if a > fmax2:
                fmax2 = a
            ff += a
            vv += vel[k, 0] * vel[k, 0] + vel[k, 1] * vel[k, 1]
            power += f[k, 0] * vel[k, 0] + f[k, 1] * vel[k, 1]
        if fmax2 < ftol * ftol:
            state[0] = dt
            state[1] = alpha
            state[2] = n_pos
            return step, 0
        if power > 0.0:
            scale = alpha * np.sqrt(vv) / (np.sqrt(ff) + 1e-300)
            for k in range(n):
                vel[k, 0] = (1.0 - alpha) * vel[k, 0] + scale * f[k, 0]
                vel[k, 1] = (1.0 - alpha) * vel[k, 1] + scale * f[k, 1]
            n_pos += 1
            if n_pos > 5:
                dt = min(dt * 1.1, dt_max)
                alpha *= 0.99
        else:
            n_pos = 0
            dt *= 0.5
            alpha = alpha0
            for k in range(n):
                vel[k, 0] = 0.0
                vel[k, 1] = 0.0
        moved = False
        for k in range(n):
            vel[k, 0] += dt * f[k, 0]
            vel[k, 1] += dt * f[k, 1]
            pos[k, 0] += dt * vel[k, 0]
            pos[k, 1] += dt * vel[k, 1]
            ddx = pos[k, 0] - ref[k, 0]
            ddy = pos[k, 1] - ref[k, 1]
            if ddx * ddx + ddy * ddy > max_disp2:
                moved = True
        if moved:
            state[0] = dt
            state[1] = alpha
            state[2] = n_pos
            return step + 1, 1
    state[0] = dt
    state[1] = alpha
    state[2] = n_pos
    return max_steps, 2
