"""The rectangular UCS specimen of paper Figure 11: a disk packing in a W x H box, random
Voronoi grains of one mean diameter, and the bonding rule of the SCB models (parallel bonds
inside grains, smooth joints across grain boundaries). The UCS test itself is
:class:`egbm.experiments.ucs.UCSExperiment`."""

from __future__ import annotations

import math
import time
from pathlib import Path

import numpy as np
from scipy.spatial import cKDTree

from egbm.io import provenance, write_json
from egbm.minerals import code_of
from egbm.settings import CalibrationSettings, UcsSettings
from egbm.specimen.bonding import assign_contacts
from egbm.specimen.build import _counts
from egbm.specimen.genesis import (
    _independent,
    _mean_stress,
    _Relaxer,
    _seat_floaters,
    contact_pairs,
)
from egbm.specimen.params import params_for_config, validate_params
from egbm.specimen.variants import write_model

__all__ = ["build_ucs_model", "build_ucs_model_from_config", "make_rect_packing",
           "random_voronoi_grains"]


def make_rect_packing(*, width: float, height: float, r_min: float, r_max: float, seed: int,
                      porosity: float = 0.16, isotropic_stress: float = 1e5,
                      reference_modulus: float = 64e9, thickness: float = 1.0,
                      max_steps: int = 200_000, min_contacts: int = 3,
                      max_floater_fraction: float = 0.01, max_floater_rounds: int = 4,
                      floater_growth: float = 0.25) -> dict:
    """A W x H rectangular disk packing centred on x = 0 with its base on y = 0.

    Radii uniform in [r_min, r_max] fill the box at ``porosity``; FIRE (the relaxation of
    :mod:`egbm.specimen.genesis`) removes the overlaps; a uniform radius scaling then brings
    the mean stress (with ``reference_modulus``) to ``isotropic_stress`` within 25 %; floaters
    (fewer than ``min_contacts`` contacts) are then seated in their cages, the stress brought
    back after each round, and rattlers removed, with the settings of
    :func:`egbm.specimen.genesis.make_packing`.
    Returns ``pos``, ``radius`` [m], ``contact_i``, ``contact_j`` and ``meta``.
    """
    if not (0 < r_min <= r_max and r_max < min(width, height) / 10):
        raise ValueError(f"make_rect_packing: need 0 < r_min <= r_max < min(W, H)/10, got "
                         f"r_min={r_min}, r_max={r_max}, W={width}, H={height}")
    t0 = time.perf_counter()
    rng = np.random.default_rng(seed)
    area = width * height
    mean_area = math.pi * (r_min**2 + r_min * r_max + r_max**2) / 3
    radii = rng.uniform(r_min, r_max, size=int(1.1 * (1 - porosity) * area / mean_area) + 16)
    n = int(np.searchsorted(np.cumsum(math.pi * radii**2), (1 - porosity) * area)) + 1
    radii = radii[:n]
    unit = float(radii.mean())
    r_red = radii / unit
    box = (-0.5 * width / unit, 0.5 * width / unit, 0.0, height / unit)
    pos = np.column_stack([rng.uniform(box[0] + r_red, box[1] - r_red),
                           rng.uniform(box[2] + r_red, box[3] - r_red)])
    rel = _Relaxer(pos, r_red.copy(), box)
    steps = rel.relax(ftol=1e-3, max_steps=max_steps)
    target_overlap = isotropic_stress / (2 * (1 - porosity) / math.pi * reference_modulus)

    def stress():
        ci, cj, ov = rel.overlaps()
        return _mean_stress(rel.pos, rel.radius, ci, cj, ov, unit, area, reference_modulus,
                            thickness)

    def servo() -> int:
        """Uniform radius scaling until the mean stress is within 25 % of the target."""
        done = 0
        sigma = stress()
        for _ in range(30):
            if abs(sigma - isotropic_stress) <= 0.25 * isotropic_stress:
                break
            if sigma > isotropic_stress:
                _, _, ov = rel.overlaps()
                factor = 1 - 0.5 * float(ov.mean()) * (1 - isotropic_stress / sigma)
            else:
                factor = 1 + max(4 * target_overlap, 2e-4)
            rel.radius *= float(np.clip(factor, 0.99, 1.01))
            done += rel.relax(ftol=max(0.1 * target_overlap, 1e-10), max_steps=max_steps)
            sigma = stress()
        return done

    steps += servo()
    # floaters (fewer than three contacts) seated in their cages, rattlers that no growth
    # seats removed, as in the SCB genesis (egbm.specimen.genesis): a disk held by one or two
    # unbonded contacts is a mechanism of the static solve (and carries no load)
    floater_rounds = 0
    for _ in range(max_floater_rounds):
        floaters = np.flatnonzero(rel.contact_counts() < min_contacts)
        if floaters.size <= max_floater_fraction * rel.pos.shape[0]:
            break
        floater_rounds += 1
        _seat_floaters(rel, _independent(rel, floaters), min_contacts=min_contacts,
                       overlap=target_overlap, max_growth=floater_growth)
        steps += rel.relax(ftol=max(0.1 * target_overlap, 1e-10), max_steps=max_steps)
        # seated floaters add contacts: back to the target stress (as the SCB genesis does)
        steps += servo()
    loose = rel.contact_counts() == 0
    if loose.any():
        rel = _Relaxer(rel.pos[~loose], rel.radius[~loose], rel.box)
    floater_fraction = float(np.mean(rel.contact_counts() < min_contacts))
    sigma = stress()
    pos_m, rad_m = rel.pos * unit, rel.radius * unit
    ci, cj = contact_pairs(pos_m, rad_m, gap=0.0)
    counts = np.bincount(ci, minlength=rad_m.size) + np.bincount(cj, minlength=rad_m.size)
    # the relaxation's contact test and the model's (gap < 0) can differ for a disk that
    # only just touches: one without a model contact carries no load either
    alone = counts == 0
    if alone.any():
        pos_m, rad_m = pos_m[~alone], rad_m[~alone]
        ci, cj = contact_pairs(pos_m, rad_m, gap=0.0)
        counts = np.bincount(ci, minlength=rad_m.size) + np.bincount(cj, minlength=rad_m.size)
    meta = {"seed": int(seed), "width_m": width, "height_m": height, "r_min_m": r_min,
            "r_max_m": r_max, "n_particles": int(rad_m.size), "n_contacts": int(ci.size),
            "isotropic_stress_pa": float(sigma), "fire_steps": int(steps),
            "porosity": 1 - float(np.sum(math.pi * rad_m**2)) / area,
            "unconnected_particles": int(np.sum(counts == 0)),
            "floater_rounds": floater_rounds, "floater_fraction": floater_fraction,
            "removed_rattlers": int(loose.sum() + alone.sum()),
            "genesis_seconds": time.perf_counter() - t0}
    return {"pos": pos_m, "radius": rad_m, "contact_i": ci, "contact_j": cj, "meta": meta}


def random_voronoi_grains(pos: np.ndarray, radius: np.ndarray, *, width: float, height: float,
                          grain_diameter: float, composition: dict, seed: int) -> dict:
    """Voronoi grains of mean diameter ``grain_diameter`` [m] with random minerals.

    Seeds uniform in the rectangle (one per pi D^2 / 4 of area); each cell's mineral is drawn
    with probabilities ``composition`` (percent per mineral name). Returns ``grain`` (N,),
    ``mineral`` (N,) int8 codes, ``seeds`` (K, 2) and ``cell_mineral`` (K,).
    """
    rng = np.random.default_rng(seed)
    k = max(2, int(round(width * height / (math.pi * grain_diameter**2 / 4))))
    seeds = np.column_stack([rng.uniform(-0.5 * width, 0.5 * width, k),
                             rng.uniform(0.0, height, k)])
    codes = np.array([code_of(name, where="ucs.composition") for name in composition])
    weights = np.array([float(v) for v in composition.values()])
    if np.any(weights < 0) or weights.sum() <= 0:
        raise ValueError(f"ucs.composition: expected non-negative percentages, got {composition}")
    cell_mineral = rng.choice(codes, size=k, p=weights / weights.sum()).astype(np.int8)
    _, grain = cKDTree(seeds).query(pos)
    return {"grain": grain.astype(np.int32), "mineral": cell_mineral[grain], "seeds": seeds,
            "cell_mineral": cell_mineral}


def build_ucs_model(out: str | Path, *, params: dict, width: float = 50e-3,
                    height: float = 100e-3, r_min: float, size_ratio: float = 2.0,
                    grain_diameter: float, composition: dict, seed: int,
                    report: str | Path | None = None) -> dict:
    """Build and write a rectangular UCS model (model-format NPZ); returns its meta.

    Parameters
    ----------
    out : path
    params : dict
        SI microparameters (:mod:`egbm.specimen.params`).
    width, height, r_min : float
        Specimen W, H and minimum particle radius [m]; R_max = ``size_ratio`` x r_min.
    grain_diameter : float
        Mean Voronoi grain diameter [m].
    composition : dict
        Percent per mineral name.
    seed : int
        Packing seed; the grains use ``seed + 1``.
    """
    validate_params(params)
    pk = make_rect_packing(width=width, height=height, r_min=r_min, r_max=size_ratio * r_min,
                           seed=seed)
    g = random_voronoi_grains(pk["pos"], pk["radius"], width=width, height=height,
                              grain_diameter=grain_diameter, composition=composition,
                              seed=seed + 1)
    ci, cj = pk["contact_i"], pk["contact_j"]
    d = g["seeds"][g["grain"][cj]] - g["seeds"][g["grain"][ci]]
    norm = np.linalg.norm(d, axis=1)
    normal = np.where(norm[:, None] > 0, d / np.maximum(norm, 1e-300)[:, None], 0.0)
    arrays = assign_contacts(pos=pk["pos"], radius=pk["radius"], mineral=g["mineral"],
                             grain=g["grain"], contact_i=ci, contact_j=cj, joint_normal=normal,
                             params=params)
    meta = {"specimen": "UCS", "kind": "ucs",
            "geometry": {"width_m": width, "height_m": height},
            "packing": pk["meta"], "params": params, "counts": _counts(arrays),
            "grains": {"diameter_m": grain_diameter, "n_cells": int(g["seeds"].shape[0]),
                       "composition_target_pct": composition},
            "provenance": provenance({"composition": composition}, seed=seed)}
    write_model(out, arrays, meta)
    if report is not None:
        write_json(report, meta)
    return meta


def build_ucs_model_from_config(cfg: dict, *, out, report=None, r_min=None, width=None,
                                height=None, seed=None, where="config") -> dict:
    """:func:`build_ucs_model` with settings from the config (``ucs.*`` keys, see
    docs/calibration.md; microparameters as the config's ``parameter_set`` names)."""
    ucs = UcsSettings.from_config(cfg)
    if r_min is None:
        r_min = ucs.r_min if ucs.r_min is not None else float(cfg["particles"]["r_min_mm"]) * 1e-3
    width = width if width is not None else ucs.width
    height = height if height is not None else ucs.height
    seed = seed if seed is not None else int(cfg.get("seeds", {}).get("packing", 0))
    comp = ucs.composition
    if comp is None:
        comp = _calibration_composition(cfg, where)
    return build_ucs_model(out, params=params_for_config(cfg, where=where), width=width,
                           height=height, r_min=r_min,
                           size_ratio=float(cfg["particles"]["size_ratio"]),
                           grain_diameter=ucs.grain_diameter, composition=comp, seed=seed,
                           report=report)


def _calibration_composition(cfg: dict, where: str) -> dict:
    """The composition of the calibration specimen's photo (its synthetic stand-in's)."""
    from egbm.config import load_specimens

    spec = CalibrationSettings.from_config(cfg).specimen
    try:
        sheet = load_specimens(cfg["specimens"], cfg)
        photo = sheet.loc[spec, "photo"]
        return dict(cfg["photos"][photo]["synthetic"]["composition"])
    except Exception as exc:  # noqa: BLE001 - any gap means the key must be given
        raise ValueError(f"{where}: ucs.composition not given and the calibration specimen "
                         f"{spec!r} has no synthetic photo composition ({exc}); set "
                         "ucs.composition (percent per mineral)") from None
