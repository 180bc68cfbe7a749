"""Small synthetic models for verification tests and benchmarks (SI units)."""

from __future__ import annotations

import math

import numpy as np

from egbm.dem.model_file import MODEL_PBOND, MODEL_SJOINT, model_from_arrays


def _base_arrays(pos, radius, density, mineral=1):
    n = len(radius)
    return dict(
        particle_pos=np.asarray(pos, float), particle_radius=np.asarray(radius, float),
        particle_density=np.full(n, float(density)),
        particle_mineral=np.full(n, mineral, np.int8), particle_grain=np.zeros(n, np.int32),
        mineral_emod=np.full(5, 64e9), mineral_kratio=np.ones(5), mineral_mu=np.full(5, 1.2),
    )


def bonded_pairs(pos, radius, ci, cj, *, model=MODEL_PBOND, emod=64e9, kratio=1.0,
                 pb_emod=64e9, pb_kratio=1.0, mu=1.2, ten=39.1e6, coh=39.1e6, fa_deg=30.0,
                 mcf=1.0, sj_normal=None, sj_kn=None, sj_ks=None, sj_mu=1.2, density=2650.0,
                 thickness=1.0, **extra):
    """A model whose contacts (ci, cj) all carry one law with PFC deformability stiffnesses:
    k_n = 2 min(R) t E*/(R1+R2), kbar_n = Ebar*/(R1+R2); smooth joints default to
    0.6 kbar_n and 0.8 kbar_s."""
    pos = np.asarray(pos, float)
    radius = np.asarray(radius, float)
    ci = np.asarray(ci, np.int32)
    cj = np.asarray(cj, np.int32)
    c = ci.size
    rmin = np.minimum(radius[ci], radius[cj])
    rsum = radius[ci] + radius[cj]
    arrays = _base_arrays(pos, radius, density)
    kn = 2 * rmin * thickness * emod / rsum
    pkn = pb_emod / rsum
    arrays.update(
        contact_i=ci, contact_j=cj, contact_model=np.full(c, model, np.int8),
        contact_kn=kn, contact_ks=kn / kratio, contact_mu=np.full(c, mu),
    )
    if model == MODEL_PBOND:
        arrays.update(pb_kn=pkn, pb_ks=pkn / pb_kratio, pb_radius=rmin,
                      pb_ten=np.full(c, ten), pb_coh=np.full(c, coh),
                      pb_fa_deg=np.full(c, fa_deg), pb_mcf=np.full(c, mcf))
    elif model == MODEL_SJOINT:
        if sj_normal is None:
            d = pos[cj] - pos[ci]
            sj_normal = d / np.linalg.norm(d, axis=1)[:, None]
        arrays.update(sj_kn=np.full(c, sj_kn) if sj_kn is not None else 0.6 * pkn,
                      sj_ks=np.full(c, sj_ks) if sj_ks is not None else 0.8 * pkn / pb_kratio,
                      sj_radius=rmin, sj_ten=np.full(c, ten), sj_coh=np.full(c, coh),
                      sj_fa_deg=np.full(c, fa_deg), sj_mu=np.full(c, sj_mu),
                      sj_normal=np.asarray(sj_normal, float).reshape(c, 2))
    arrays.update(extra)
    return model_from_arrays(dict(arrays, thickness=thickness, meta_json='{"kind": "test"}'))


def hex_lattice(nx, ny, radius, *, spacing=None, jitter=0.0, seed=0):
    """Triangular lattice of ``nx`` x ``ny`` disks (rows along x) and its nearest-neighbour
    pairs. Returns (pos (N, 2), radius (N,), ci, cj). ``spacing`` defaults to 2 R."""
    d = 2 * radius if spacing is None else spacing
    rows = []
    for r in range(ny):
        x = np.arange(nx) * d + (0.5 * d if r % 2 else 0.0)
        rows.append(np.column_stack([x, np.full(nx, r * d * math.sqrt(3) / 2)]))
    pos = np.concatenate(rows)
    if jitter:
        pos = pos + np.random.default_rng(seed).uniform(-jitter, jitter, pos.shape)
    rad = np.full(len(pos), radius, float)
    ci, cj = [], []
    tol = 1.05 * d
    from scipy.spatial import cKDTree

    pairs = cKDTree(pos).query_pairs(tol, output_type="ndarray")
    ci, cj = pairs[:, 0], pairs[:, 1]
    swap = ci > cj
    ci[swap], cj[swap] = cj[swap], ci[swap]
    return pos, rad, ci.astype(np.int32), cj.astype(np.int32)


def scb_lattice(radius=5e-3, particle_radius=1e-4, notch=1.25e-3, span_ratio=0.6, *,
                jitter=0.03, seed=0, ten=20e6, coh=20e6):
    """A small SCB specimen cut from a jittered triangular lattice of bonded quartz disks
    (flat edge on y = 0, notch up the y axis), for end-to-end tests of ``egbm simulate``."""

    d = 2 * particle_radius
    nx = int(2 * radius / d) + 3
    ny = int(radius / (d * math.sqrt(3) / 2)) + 2
    pos, rad, _, _ = hex_lattice(nx, ny, particle_radius, jitter=jitter * particle_radius,
                                 seed=seed)
    pos = pos - [nx * d / 2, -particle_radius]
    keep = (np.hypot(pos[:, 0], pos[:, 1]) <= radius - particle_radius)
    keep &= ~((np.abs(pos[:, 0]) < 1.5 * d) & (pos[:, 1] < notch))
    pos = pos[keep]
    rad = rad[keep]
    from scipy.spatial import cKDTree

    tree = cKDTree(pos)
    # shrink each disk to half its nearest-neighbour distance: no locked-in overlaps
    nearest = tree.query(pos, k=2)[0][:, 1]
    rad = np.minimum(rad, 0.5 * nearest)
    pairs = tree.query_pairs(1.05 * d + 2 * jitter * particle_radius, output_type="ndarray")
    gap = np.hypot(*(pos[pairs[:, 1]] - pos[pairs[:, 0]]).T) - rad[pairs[:, 0]] - rad[pairs[:, 1]]
    pairs = pairs[gap <= 0.1 * particle_radius]
    meta = {"specimen": "scb-lattice", "kind": "test",
            "geometry": {"radius_m": radius, "notch_length_m": notch, "notch_width_m": 3 * d,
                         "span_m": span_ratio * 2 * radius}}
    model = bonded_pairs(pos, rad, pairs[:, 0], pairs[:, 1], ten=ten, coh=coh)
    model.meta = meta
    return model
