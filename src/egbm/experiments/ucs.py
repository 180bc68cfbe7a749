"""Uniaxial compression (UCS) test of paper Figure 11: a W x H rectangle between two platens.

The specimen (100 mm high, 50 mm wide in the paper, thickness B = 1 m) sits between two
rigid frictionless walls that move toward each other at ``rate / 2`` each. Axial stress is
the mean platen force / (W B), axial strain the platen closure / H. UCS is the peak stress;
Young's modulus E is the least-squares slope of stress against strain over the pre-peak records
with stress between 20 % and 50 % of UCS (an average tangent modulus; the secant modulus at
50 % UCS is reported beside it).

The specimen model comes from :func:`build_ucs_model`: a rectangular packing made with the
frictionless FIRE relaxation of :mod:`egbm.specimen.genesis` (the SCB genesis carves a
semicircle, so it cannot be used as is), Voronoi grains of a configured mean diameter whose
minerals are drawn at random by area from a composition (no photo window: the UCS test only
calibrates the bulk E and UCS), and the contact assignment of :mod:`egbm.specimen.bonding`.
"""

from __future__ import annotations

import json
import logging
import math
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import pandas as pd
from scipy.spatial import cKDTree

from egbm.dem.engine import Simulation, Wall
from egbm.dem.model_file import Model
from egbm.experiments.scb import post_peak_stop, smooth_step, wave_transit_time
from egbm.io import provenance, write_json

logger = logging.getLogger(__name__)


def stress_strain(load: np.ndarray, closure: np.ndarray, *, width: float, height: float,
                  thickness: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """Axial stress [Pa] = load / (width thickness) and strain = closure / height.

    ``load`` [N] (compression positive), ``closure`` [m] platen approach; lengths in m."""
    if not (width > 0 and height > 0 and thickness > 0):
        raise ValueError(f"UCS geometry must be positive, got width={width}, height={height}, "
                         f"thickness={thickness}")
    return np.asarray(load, float) / (width * thickness), np.asarray(closure, float) / height


def ucs_and_modulus(stress: np.ndarray, strain: np.ndarray, *, lower: float = 0.2,
                    upper: float = 0.5) -> dict:
    """UCS [Pa] and Young's modulus [Pa] of a stress-strain record.

    E is the least-squares slope over the pre-peak points whose stress lies in
    [lower, upper] x UCS; ``secant_modulus_Pa`` is stress/strain at the first point reaching
    ``upper`` x UCS, measured from the first point reaching ``lower`` x UCS (so the seating
    offset of the strain does not enter).
    """
    stress = np.asarray(stress, float)
    strain = np.asarray(strain, float)
    if stress.size < 2 or stress.shape != strain.shape:
        raise ValueError("ucs_and_modulus: need at least two (stress, strain) points of equal "
                         "length")
    ipk = int(np.argmax(stress))
    ucs = float(stress[ipk])
    pre_s, pre_e = stress[: ipk + 1], strain[: ipk + 1]
    band = (pre_s >= lower * ucs) & (pre_s <= upper * ucs)
    if band.sum() >= 2 and np.ptp(pre_e[band]) > 0:
        modulus = float(np.polyfit(pre_e[band], pre_s[band], 1)[0])
    else:
        modulus = math.nan
    lo_i = int(np.argmax(pre_s >= lower * ucs))
    hi_i = int(np.argmax(pre_s >= upper * ucs))
    de = pre_e[hi_i] - pre_e[lo_i]
    secant = float((pre_s[hi_i] - pre_s[lo_i]) / de) if de > 0 else math.nan
    return {"ucs_Pa": ucs, "youngs_modulus_Pa": modulus, "secant_modulus_Pa": secant,
            "strain_at_peak": float(strain[ipk]), "modulus_band": [lower, upper],
            "modulus_points": int(band.sum())}


@dataclass
class UCSExperiment:
    """Uniaxial compression between two platens (SI units).

    Parameters
    ----------
    rate : float
        Platen closing speed [m/s] (each platen moves at rate / 2).
    ramp_transits : float
        Start-up velocity ramp in wave transit times over the height (0: a velocity step).
    stop_fraction, min_cracks, max_disp : float, int, float
        Post-peak stop rule (as SCB) and the hard stop on platen closure [m].
    platen_emod, platen_kratio, platen_mu : float
        Platen contacts: E* [Pa], k_n/k_s, friction (0: frictionless platens).
    fast_rate, switch_at, switch_fraction, peak_estimate : ignored
        Accepted so that the ``simulate`` flags map onto both experiments.
    """

    rate: float = 0.2
    ramp_transits: float = 0.0
    stop_fraction: float = 0.7
    min_cracks: int = 1
    max_disp: float = 0.5e-3
    platen_emod: float = 64e9
    platen_kratio: float = 1.0
    platen_mu: float = 0.0
    fast_rate: float | None = None
    switch_at: str = "crack"
    switch_fraction: float = 0.6
    peak_estimate: float | None = None
    name: str = "ucs"

    def __post_init__(self):
        if not self.rate > 0:
            raise ValueError(f"ucs: rate must be > 0 m/s, got {self.rate}")
        if self.fast_rate is not None:
            raise ValueError("ucs: no fast loading phase (fast_rate must be None)")
        self._t_wave = None
        self._box = None

    @property
    def settings(self) -> dict:
        return {k: v for k, v in asdict(self).items()
                if k not in ("fast_rate", "switch_at", "switch_fraction", "peak_estimate")}

    def extent(self, model: Model) -> tuple[float, float, float, float]:
        """(x_min, x_max, y_min, y_max) [m] of the particles' outline."""
        p, r = model.particle_pos, model.particle_radius
        return (float(np.min(p[:, 0] - r)), float(np.max(p[:, 0] + r)),
                float(np.min(p[:, 1] - r)), float(np.max(p[:, 1] + r)))

    def boundaries(self, model: Model):
        x0, x1, y0, y1 = self._box = self.extent(model)
        kw = dict(emod=self.platen_emod, kratio=self.platen_kratio, mu=self.platen_mu)
        v = 0.0 if self.ramp_transits > 0 else 0.5 * self.rate
        return [Wall("top", (0.0, y1), (0.0, -1.0), (0.0, -v), **kw),
                Wall("bottom", (0.0, y0), (0.0, 1.0), (0.0, v), **kw)]

    def transit_time(self) -> float:
        """Wave transit time [s] estimated in :meth:`prepare`."""
        if self._t_wave is None:
            raise ValueError(f"{self.name}: transit_time() needs prepare(sim) first")
        return self._t_wave

    def prepare(self, sim: Simulation) -> None:
        x0, x1, y0, y1 = self._box or self.extent(sim.model)
        self._t_wave = wave_transit_time(sim.model, length=y1 - y0,
                                         density_scale=sim.density_scale)

    def control(self, sim: Simulation, history: list[dict], nsteps: int) -> None:
        ramp = self.ramp_transits * (self._t_wave or 0.0)
        t_mid = sim.time + 0.5 * sim.dt * nsteps
        v = 0.5 * self.rate * (smooth_step(t_mid / ramp) if ramp > 0 else 1.0)
        sim.set_boundary_velocity("top", (0.0, -v))
        sim.set_boundary_velocity("bottom", (0.0, v))

    def geometry(self, model: Model) -> tuple[float, float, float]:
        """(W, H, B) [m]: the specimen's declared ``meta_json.geometry`` width and height
        (docs/model-format.md), else the particles' outline; B the model thickness."""
        geo = model.meta.get("geometry", {}) if isinstance(model.meta, dict) else {}
        x0, x1, y0, y1 = self._box or self.extent(model)
        width = float(geo.get("width_m") or (x1 - x0))
        height = float(geo.get("height_m") or (y1 - y0))
        return width, height, float(model.thickness)

    def measure(self, sim: Simulation, reactions: np.ndarray) -> dict:
        mean = reactions.mean(axis=0)
        top, bottom = float(-mean[0, 1]), float(mean[1, 1])
        load = 0.5 * (top + bottom)
        width, height, thick = self.geometry(sim.model)
        closure = float(sim.bdisp_total[0] + sim.bdisp_total[1])
        return {"disp_m": closure, "load_N": load, "platen_top_N": top, "platen_bottom_N": bottom,
                "stress_Pa": load / (width * thick), "strain": closure / height}

    def step_load(self, reactions: np.ndarray) -> np.ndarray:
        return 0.5 * (-reactions[:, 0, 1] + reactions[:, 1, 1])

    def stop(self, history: list[dict]) -> str | None:
        return post_peak_stop(history, stop_fraction=self.stop_fraction,
                              min_cracks=self.min_cracks, max_disp=self.max_disp)

    def circles(self, model: Model) -> list[dict]:
        return []

    def summarise(self, history: pd.DataFrame, sim: Simulation) -> dict:
        width, height, thick = self.geometry(sim.model)
        if len(history) < 2:
            raise ValueError(f"ucs: the run recorded {len(history)} history row(s); UCS and E "
                             "need at least two: raise --max-steps or lower --record-every")
        stress, strain = stress_strain(history["load_N"], history["disp_m"], width=width,
                                       height=height, thickness=thick)
        res = ucs_and_modulus(stress, strain)
        ipk = int(np.argmax(stress))
        top = float(history["platen_top_N"].iloc[ipk])
        bot = float(history["platen_bottom_N"].iloc[ipk])
        res.update(width_m=width, height_m=height, thickness_m=thick,
                   platen_balance_rel_diff=abs(top - bot) / max(abs(0.5 * (top + bot)), 1e-300),
                   wave_transit_s=self._t_wave)
        return {"ucs": res}


# ------------------------------------------------------------------------------ specimen build
def make_rect_packing(*, width: float, height: float, r_min: float, r_max: float, seed: int,
                      porosity: float = 0.16, isotropic_stress: float = 1e5,
                      reference_modulus: float = 64e9, thickness: float = 1.0,
                      max_steps: int = 200_000) -> dict:
    """A W x H rectangular disk packing centred on x = 0 with its base on y = 0.

    Radii uniform in [r_min, r_max] fill the box at ``porosity``; FIRE (the relaxation of
    :mod:`egbm.specimen.genesis`) removes the overlaps; a uniform radius scaling then brings
    the mean stress (with ``reference_modulus``) to ``isotropic_stress`` within 25 %.
    Returns ``pos``, ``radius`` [m], ``contact_i``, ``contact_j`` and ``meta``.
    """
    from egbm.specimen.genesis import _mean_stress, _Relaxer, contact_pairs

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
        steps += rel.relax(ftol=max(0.1 * target_overlap, 1e-10), max_steps=max_steps)
        sigma = stress()
    pos_m, rad_m = rel.pos * unit, rel.radius * unit
    ci, cj = contact_pairs(pos_m, rad_m, gap=0.0)
    counts = np.bincount(ci, minlength=rad_m.size) + np.bincount(cj, minlength=rad_m.size)
    meta = {"seed": int(seed), "width_m": width, "height_m": height, "r_min_m": r_min,
            "r_max_m": r_max, "n_particles": int(rad_m.size), "n_contacts": int(ci.size),
            "isotropic_stress_pa": float(sigma), "fire_steps": int(steps),
            "porosity": 1 - float(np.sum(math.pi * rad_m**2)) / area,
            "unconnected_particles": int(np.sum(counts == 0)),
            "genesis_seconds": time.perf_counter() - t0}
    return {"pos": pos_m, "radius": rad_m, "contact_i": ci, "contact_j": cj, "meta": meta}


def random_voronoi_grains(pos: np.ndarray, radius: np.ndarray, *, width: float, height: float,
                          grain_diameter: float, composition: dict, seed: int) -> dict:
    """Voronoi grains of mean diameter ``grain_diameter`` [m] with random minerals.

    Seeds uniform in the rectangle (one per pi D^2 / 4 of area); each cell's mineral is drawn
    with probabilities ``composition`` (percent per mineral name). Returns ``grain`` (N,),
    ``mineral`` (N,) int8 codes, ``seeds`` (K, 2) and ``cell_mineral`` (K,).
    """
    from egbm.minerals import code_of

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
    from egbm.specimen.bonding import assign_contacts
    from egbm.specimen.build import _counts, write_model
    from egbm.specimen.params import validate_params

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
    from egbm.experiments.calibration import params_for_config

    ucs = cfg.get("ucs", {})
    r_min = r_min if r_min is not None else float(
        ucs.get("r_min_mm", cfg["particles"]["r_min_mm"])) * 1e-3
    width = width if width is not None else float(ucs.get("width_mm", 50.0)) * 1e-3
    height = height if height is not None else float(ucs.get("height_mm", 100.0)) * 1e-3
    seed = seed if seed is not None else int(cfg.get("seeds", {}).get("packing", 0))
    comp = ucs.get("composition")
    if comp is None:
        comp = _calibration_composition(cfg, where)
    return build_ucs_model(out, params=params_for_config(cfg, where=where), width=width,
                           height=height, r_min=r_min,
                           size_ratio=float(cfg["particles"]["size_ratio"]),
                           grain_diameter=float(ucs.get("grain_diameter_mm", 2.0)) * 1e-3,
                           composition=comp, seed=seed, report=report)


def _calibration_composition(cfg: dict, where: str) -> dict:
    """The composition of the calibration specimen's photo (its synthetic stand-in's)."""
    from egbm.config import load_specimens

    spec = cfg.get("calibration", {}).get("specimen")
    try:
        sheet = load_specimens(cfg["specimens"], cfg)
        photo = sheet.loc[spec, "photo"]
        return dict(cfg["photos"][photo]["synthetic"]["composition"])
    except Exception as exc:  # noqa: BLE001 - any gap means the key must be given
        raise ValueError(f"{where}: ucs.composition not given and the calibration specimen "
                         f"{spec!r} has no synthetic photo composition ({exc}); set "
                         "ucs.composition (percent per mineral)") from None


def read_ucs_summary(run_dir) -> dict:
    """The ``ucs`` block of a UCS run's summary.json."""
    return json.loads((Path(run_dir) / "summary.json").read_text())["ucs"]
