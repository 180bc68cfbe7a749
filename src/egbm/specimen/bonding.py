"""Contact models and parameters of a grain-mapped packing (contact-laws.md sections 1, 2.3, 7)."""

from __future__ import annotations

import numpy as np

from egbm.minerals import NAMES

MODEL_LINEAR, MODEL_PBOND, MODEL_SJOINT = 0, 1, 2


def _per_code(params: dict, key: str, codes_present: np.ndarray) -> np.ndarray:
    """Array of length 5 indexed by mineral code holding ``params.minerals.<name>.<key>``."""
    out = np.zeros(5)
    for code, name in NAMES.items():
        if name in params["minerals"]:
            out[code] = float(params["minerals"][name][key])
        elif np.any(codes_present == code):
            raise ValueError(f"params.minerals: no entry for {name!r}, which particles of the model carry")
    return out


def assign_contacts(*, pos: np.ndarray, radius: np.ndarray, mineral: np.ndarray, grain: np.ndarray,
                    contact_i: np.ndarray, contact_j: np.ndarray, joint_normal: np.ndarray,
                    params: dict, thickness: float = 1.0) -> dict:
    """Model arrays (docs/model-format.md keys) for a packing whose particles carry grains.

    Contacts inside one grain get a linear contact plus a parallel bond of that mineral;
    contacts between different grains get a bonded smooth joint whose normal is ``joint_normal``
    (rows of other contacts are ignored) and whose stiffness per area is 0.6 / 0.8 x the mean of
    the two minerals' parallel-bond stiffness per area (contact-laws.md section 7.1).

    Parameters
    ----------
    pos : (N, 2) ndarray [m];  radius : (N,) ndarray [m]
    mineral : (N,) int codes;  grain : (N,) int grain ids
    contact_i, contact_j : (C,) int, i < j
    joint_normal : (C, 2) ndarray
        Unit joint normals, used where the grains differ.
    params : dict
        SI microparameters (see :mod:`egbm.specimen.params`).
    thickness : float
        t [m].

    Returns
    -------
    dict of arrays ready for ``egbm.dem.model_file.save_model`` (no ``meta_json``).
    """
    ci, cj = contact_i.astype(np.int64), contact_j.astype(np.int64)
    c = ci.size
    mineral = mineral.astype(np.int8)
    density = _per_code(params, "density", mineral)
    e_c = _per_code(params, "contact_modulus", mineral)
    k_c = _per_code(params, "contact_kratio", mineral)
    mu_c = _per_code(params, "friction", mineral)
    e_pb = _per_code(params, "pb_modulus", mineral)
    k_pb = _per_code(params, "pb_kratio", mineral)
    rmul = _per_code(params, "pb_radius_multiplier", mineral)
    ten = _per_code(params, "pb_tensile", mineral)
    coh = _per_code(params, "pb_cohesion", mineral)
    fa = _per_code(params, "pb_friction_deg", mineral)
    sj = params["smooth_joint"]

    r1, r2 = radius[ci], radius[cj]
    m1, m2 = mineral[ci], mineral[cj]
    rsum, rmin = r1 + r2, np.minimum(r1, r2)
    same = grain[ci] == grain[cj]
    model = np.where(same, MODEL_PBOND, MODEL_SJOINT).astype(np.int8)

    # linear part: inside a grain the grain's mineral; across grains (unused by the DEM for SJ
    # contacts, kept for contacts that re-form) the new-contact mean of the two minerals
    e_lin = 0.5 * (e_c[m1] + e_c[m2])
    k_lin = 0.5 * (k_c[m1] + k_c[m2])
    mu_lin = 0.5 * (mu_c[m1] + mu_c[m2])
    contact_kn = 2 * rmin * thickness * e_lin / rsum
    contact_ks = contact_kn / k_lin

    pb = model == MODEL_PBOND
    pb_kn = np.where(pb, e_pb[m1] / rsum, 0.0)
    pb_ks = np.where(pb, pb_kn / np.where(pb, k_pb[m1], 1.0), 0.0)
    pb_radius = np.where(pb, rmul[m1] * rmin, 0.0)
    pb_ten = np.where(pb, ten[m1], 0.0)
    pb_coh = np.where(pb, coh[m1], 0.0)
    pb_fa = np.where(pb, fa[m1], 0.0)
    pb_mcf = np.full(c, float(params.get("pb_mcf", 1.0)))

    sjm = model == MODEL_SJOINT
    kn_area_1, kn_area_2 = e_pb[m1] / rsum, e_pb[m2] / rsum
    ks_area_1, ks_area_2 = kn_area_1 / k_pb[m1].clip(1e-30), kn_area_2 / k_pb[m2].clip(1e-30)
    sj_kn = np.where(sjm, float(sj["normal_stiffness_factor"]) * 0.5 * (kn_area_1 + kn_area_2), 0.0)
    sj_ks = np.where(sjm, float(sj["shear_stiffness_factor"]) * 0.5 * (ks_area_1 + ks_area_2), 0.0)
    sj_radius = np.where(sjm, float(sj.get("radius_multiplier", 1.0)) * rmin, 0.0)
    normal = np.where(sjm[:, None], joint_normal, 0.0)

    emod5 = e_c.copy()
    kr5 = k_c.copy()
    mu5 = mu_c.copy()
    emod5[0], kr5[0], mu5[0] = emod5[1:].max(initial=1.0), 1.0, mu5[1:].max(initial=0.0)
    return {
        "particle_pos": pos, "particle_radius": radius,
        "particle_density": density[mineral], "particle_mineral": mineral,
        "particle_grain": grain.astype(np.int32),
        "contact_i": ci.astype(np.int32), "contact_j": cj.astype(np.int32), "contact_model": model,
        "contact_kn": contact_kn, "contact_ks": contact_ks, "contact_mu": mu_lin,
        "pb_kn": pb_kn, "pb_ks": pb_ks, "pb_radius": pb_radius, "pb_ten": pb_ten, "pb_coh": pb_coh,
        "pb_fa_deg": pb_fa, "pb_mcf": pb_mcf,
        "sj_kn": sj_kn, "sj_ks": sj_ks, "sj_radius": sj_radius,
        "sj_ten": np.where(sjm, float(sj["tensile"]), 0.0), "sj_coh": np.where(sjm, float(sj["cohesion"]), 0.0),
        "sj_fa_deg": np.where(sjm, float(sj["friction_deg"]), 0.0),
        "sj_mu": np.where(sjm, float(sj["friction_coefficient"]), 0.0),
        "sj_normal": normal, "dfn_weakened": np.zeros(c, bool),
        "pb_ten_intact": pb_ten.copy(), "pb_coh_intact": pb_coh.copy(),
        "mineral_emod": emod5, "mineral_kratio": kr5, "mineral_mu": mu5,
        "thickness": np.array(float(thickness)),
    }
