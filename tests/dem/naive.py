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


# ----------------------------------------------------------------- kernels beyond the laws
def all_pairs(pos, radius, skin):
    """Every pair i < j whose gap is below ``skin``, by brute force, sorted by (i, j)."""
    out = []
    n = len(radius)
    for i in range(n):
        for j in range(i + 1, n):
            lim = radius[i] + radius[j] + skin
            dx, dy = pos[j][0] - pos[i][0], pos[j][1] - pos[i][1]
            if dx * dx + dy * dy < lim * lim:
                out.append((i, j))
    return out


def assemble(n, ci, cj, cout):
    """Force and moment sums per particle: contact c pushes j by (fx, fy) and i by its opposite;
    cout rows are (fx, fy, moment on i, moment on j)."""
    force = [[0.0, 0.0] for _ in range(n)]
    moment = [0.0] * n
    for c, (i, j) in enumerate(zip(ci, cj, strict=True)):
        fx, fy, mi, mj = cout[c]
        force[i][0] -= fx
        force[i][1] -= fy
        force[j][0] += fx
        force[j][1] += fy
        moment[i] += mi
        moment[j] += mj
    return force, moment


def leapfrog(dt, alpha, pos, vel, rot, omg, inv_mass, inv_inertia, fixed, force, moment):
    """One leapfrog step with PFC's classic local damping (damping force -alpha |F| sign(v));
    fixed particles keep their velocity. Returns new (pos, vel, rot, omg) lists."""
    def sign(v):
        return (v > 0) - (v < 0)

    out = []
    for p in range(len(rot)):
        vx, vy, w = vel[p][0], vel[p][1], omg[p]
        if not fixed[p]:
            fx, fy, m = force[p][0], force[p][1], moment[p]
            vx += dt * (fx - alpha * abs(fx) * sign(vx)) * inv_mass[p]
            vy += dt * (fy - alpha * abs(fy) * sign(vy)) * inv_mass[p]
            w += dt * (m - alpha * abs(m) * sign(w)) * inv_inertia[p]
        out.append(((pos[p][0] + dt * vx, pos[p][1] + dt * vy), (vx, vy), rot[p] + dt * w, w))
    return ([o[0] for o in out], [o[1] for o in out], [o[2] for o in out], [o[3] for o in out])


def wall_contact(p_pos, p_vel, p_omg, r, point, normal, wall_vel, fs_old, kn, ks, mu, dt):
    """A disk against a rigid wall (a linear contact, section 1.2): returns the force on the
    disk (fx, fy), its moment about the centre and the new shear force."""
    nx, ny = normal
    gap = (p_pos[0] - point[0]) * nx + (p_pos[1] - point[1]) * ny - r
    if gap >= 0:
        return 0.0, 0.0, 0.0, 0.0
    arm = -(r + 0.5 * gap)  # contact point = centre + arm * n
    vrx = p_vel[0] - p_omg * arm * ny - wall_vel[0]
    vry = p_vel[1] + p_omg * arm * nx - wall_vel[1]
    ds = (-vrx * ny + vry * nx) * dt
    fn, fs = linear(-gap, ds, fs_old, kn, ks, mu)
    fx = fn * nx - fs * ny
    fy = fn * ny + fs * nx
    return fx, fy, arm * nx * fy - arm * ny * fx, fs
