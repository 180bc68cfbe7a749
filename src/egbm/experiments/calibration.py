"""Calibration target (paper section 5.1) as an explicit search over two named factors.

The factors
-----------
``strength_factor`` s
    multiplies every bond strength: parallel-bond tensile strength and cohesion (intact and
    DFN-weakened alike) and smooth-joint tensile strength and cohesion.
``modulus_factor`` m
    multiplies every modulus: linear-contact and parallel-bond moduli (so every contact,
    bond and joint stiffness, and the new-contact table), leaving the k_n/k_s ratios.

Both enter the model arrays linearly (k = 2 min(R) t E*/(R1+R2), kbar = Ebar/(R1+R2), joint
stiffness 0.6/0.8 x the mean bond stiffness, weakened strength alpha x intact), so scaling the
arrays of a built model is the same as rebuilding it with the scaled Table A1.

The search
----------
1. If a Young's modulus target and a UCS model are given: one UCS run at m = 1 gives E0, and
   m = E_target / E0 (E is linear in the moduli for fixed geometry); a second run checks it.
2. Strength on K_IC: K_IC(s) is linear in s to first order and K_IC(0) = 0, so the first
   step is proportional (s1 = s0 K_target / K(s0)); later steps are secants through the last
   two evaluations, until |K - K_target| <= tolerance x K_target or ``max_runs`` SCB runs.
3. UCS (if a UCS target and model are given) is reported before and after; one strength factor
   cannot match K_IC and UCS at once, so UCS is a check, not a second target.
"""

from __future__ import annotations

import copy
import logging
import math
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pandas as pd
import yaml

from egbm.dem.model_file import Model
from egbm.io import write_csv, write_json, write_text

logger = logging.getLogger(__name__)

STRENGTH_ARRAYS = ("pb_ten", "pb_coh", "pb_ten_intact", "pb_coh_intact", "sj_ten", "sj_coh")
MODULUS_ARRAYS = ("contact_kn", "contact_ks", "pb_kn", "pb_ks", "sj_kn", "sj_ks", "mineral_emod")


# ---------------------------------------------------------------------------- parameter sets
def params_for_config(cfg: dict, *, where: str = "config") -> dict:
    """The SI microparameters the config names (see :func:`egbm.specimen.params.params_for_config`)."""
    from egbm.specimen.params import params_for_config as _params

    return _params(cfg, where=where)


def scale_params(params: dict, *, strength_factor: float = 1.0,
                 modulus_factor: float = 1.0) -> dict:
    """A copy of SI ``params`` with all bond strengths x s and all moduli x m."""
    out = copy.deepcopy(params)
    for m in out["minerals"].values():
        m["pb_tensile"] *= strength_factor
        m["pb_cohesion"] *= strength_factor
        m["contact_modulus"] *= modulus_factor
        m["pb_modulus"] *= modulus_factor
    out["smooth_joint"]["tensile"] *= strength_factor
    out["smooth_joint"]["cohesion"] *= strength_factor
    return out


def params_to_config(params: dict) -> dict:
    """SI ``params`` as the config's ``microparameters`` block (GPa, MPa, degrees)."""
    minerals = {}
    for name, m in params["minerals"].items():
        minerals[name] = {
            "density_kg_m3": float(m["density"]), "friction": float(m["friction"]),
            "contact_kn_ks": float(m["contact_kratio"]),
            "contact_modulus_gpa": float(m["contact_modulus"]) / 1e9,
            "pb_radius_multiplier": float(m["pb_radius_multiplier"]),
            "pb_kn_ks": float(m["pb_kratio"]), "pb_modulus_gpa": float(m["pb_modulus"]) / 1e9,
            "pb_tensile_mpa": float(m["pb_tensile"]) / 1e6,
            "pb_cohesion_mpa": float(m["pb_cohesion"]) / 1e6,
            "pb_friction_deg": float(m["pb_friction_deg"])}
    sj = params["smooth_joint"]
    return {"minerals": minerals, "pb_moment_contribution": float(params.get("pb_mcf", 1.0)),
            "smooth_joint": {
                "normal_stiffness_factor": float(sj["normal_stiffness_factor"]),
                "shear_stiffness_factor": float(sj["shear_stiffness_factor"]),
                "tensile_mpa": float(sj["tensile"]) / 1e6,
                "cohesion_mpa": float(sj["cohesion"]) / 1e6,
                "friction_deg": float(sj["friction_deg"]),
                "friction_coefficient": float(sj["friction_coefficient"])}}


def write_parameter_set(path, params: dict, *, note: str) -> None:
    """Write ``{microparameters: ...}`` YAML (config units) atomically."""
    block = params_to_config(params)
    text = f"# {note}\n" + yaml.safe_dump({"microparameters": block}, sort_keys=False)
    write_text(path, text)


def scale_model(model: Model, *, strength_factor: float = 1.0,
                modulus_factor: float = 1.0) -> Model:
    """A copy of ``model`` with all bond strengths x s and all stiffnesses/moduli x m."""
    if not (strength_factor > 0 and modulus_factor > 0):
        raise ValueError(f"scale factors must be > 0, got strength {strength_factor}, "
                         f"modulus {modulus_factor}")
    scaled = model.copy()
    for key in STRENGTH_ARRAYS:
        setattr(scaled, key, getattr(scaled, key) * strength_factor)
    for key in MODULUS_ARRAYS:
        setattr(scaled, key, getattr(scaled, key) * modulus_factor)
    scaled.meta["calibration_factors"] = {"strength": strength_factor, "modulus": modulus_factor}
    return scaled


# ---------------------------------------------------------------------------- the searches
def secant_search(value_of: Callable[[float], float], target: float, *, start: float = 1.0,
                  tolerance: float = 0.01, max_evaluations: int = 5,
                  bounds: tuple[float, float] = (0.05, 20.0)) -> dict:
    """Find x with value_of(x) = target for a function about proportional to x.

    First step proportional (x1 = x0 target / f(x0)), then secants through the last two
    points, or false position once two points bracket the target; every step changes x by at
    most a factor of 2, and x is kept within ``bounds``. Stops when
    |f - target| <= tolerance |target|. Returns ``x``, ``value``, ``converged``,
    ``evaluations`` (list of {x, value}), ``best`` index.
    """
    if not target > 0:
        raise ValueError(f"secant_search: target must be > 0, got {target}")
    evals: list[dict] = []
    x = float(start)
    for _ in range(max_evaluations):
        v = float(value_of(x))
        evals.append({"x": x, "value": v})
        logger.info("calibration: factor %.5g -> %.5g (target %.5g)", x, v, target)
        if abs(v - target) <= tolerance * abs(target):
            break
        below = [e for e in evals if e["value"] < target]
        above = [e for e in evals if e["value"] > target]
        if below and above:  # bracketed: false position between the closest pair
            lo = min(below, key=lambda e: target - e["value"])
            hi = min(above, key=lambda e: e["value"] - target)
            pair = (lo, hi)
        elif len(evals) >= 2:
            pair = (evals[-2], evals[-1])
        else:
            pair = None
        if pair is not None and pair[0]["x"] != pair[1]["x"] and \
                pair[0]["value"] != pair[1]["value"]:
            (x0, v0), (x1, v1) = ((e["x"], e["value"]) for e in pair)
            x_new = x1 + (target - v1) * (x1 - x0) / (v1 - v0)
        else:
            x_new = x * target / v if v > 0 else 2 * x
        if not math.isfinite(x_new) or x_new <= 0:
            x_new = x * target / v if v > 0 else 2 * x
        # a step of at most x2 either way: K_IC(s) is only linear near the current point
        x_new = min(max(x_new, 0.5 * x), 2.0 * x)
        x = float(np.clip(x_new, *bounds))
    errs = [abs(e["value"] - target) for e in evals]
    best = int(np.argmin(errs))
    return {"x": evals[best]["x"], "value": evals[best]["value"],
            "converged": bool(errs[best] <= tolerance * abs(target)), "evaluations": evals,
            "best": best}


def calibrate(*, k_ic_of: Callable[[float, float], float], k_ic_target: float,
              modulus_of: Callable[[float, float], dict] | None = None,
              youngs_modulus_target: float | None = None, ucs_target: float | None = None,
              tolerance: float = 0.01, max_runs: int = 5) -> dict:
    """Run the search of the module docstring.

    Parameters
    ----------
    k_ic_of : callable (strength_factor, modulus_factor) -> K_IC [Pa m^0.5]
        One SCB run of the calibration specimen.
    k_ic_target : float
        [Pa m^0.5] (paper 1.279e6).
    modulus_of : callable (strength_factor, modulus_factor) -> dict, optional
        One UCS run: ``{"youngs_modulus_Pa", "ucs_Pa"}``.
    youngs_modulus_target, ucs_target : float, optional
        [Pa]; the E target sets the modulus factor (needs ``modulus_of``).
    tolerance : float
        Relative K_IC (and E) tolerance.
    max_runs : int
        SCB runs at most.

    Returns
    -------
    dict with ``strength_factor``, ``modulus_factor``, ``k_ic_Pa_sqrt_m``, ``converged``,
    ``scb_runs``, ``k_ic_search`` (the secant record), ``ucs_runs`` (list), ``before``/``after``
    (the measured quantities at (1, 1) and at the result).
    """
    modulus_factor = 1.0
    ucs_runs: list[dict] = []
    before: dict = {}
    if youngs_modulus_target is not None or ucs_target is not None:
        if modulus_of is None:
            raise ValueError("calibration: E/UCS targets need a UCS model (modulus_of)")
        first = dict(modulus_of(1.0, 1.0), strength_factor=1.0, modulus_factor=1.0)
        ucs_runs.append(first)
        before.update(youngs_modulus_Pa=first["youngs_modulus_Pa"], ucs_Pa=first["ucs_Pa"])
        if youngs_modulus_target is not None:
            modulus_factor = youngs_modulus_target / first["youngs_modulus_Pa"]
    search = secant_search(lambda s: k_ic_of(s, modulus_factor), k_ic_target,
                           tolerance=tolerance, max_evaluations=max_runs)
    if modulus_factor == 1.0:
        before["k_ic_Pa_sqrt_m"] = search["evaluations"][0]["value"]
    else:
        before["k_ic_Pa_sqrt_m"] = float(k_ic_of(1.0, 1.0))
    strength = search["x"]
    after = {"k_ic_Pa_sqrt_m": search["value"]}
    if ucs_runs:
        last = dict(modulus_of(strength, modulus_factor), strength_factor=strength,
                    modulus_factor=modulus_factor)
        ucs_runs.append(last)
        after.update(youngs_modulus_Pa=last["youngs_modulus_Pa"], ucs_Pa=last["ucs_Pa"])
    return {"strength_factor": strength, "modulus_factor": modulus_factor,
            "k_ic_Pa_sqrt_m": search["value"], "converged": search["converged"],
            "scb_runs": len(search["evaluations"]) + (modulus_factor != 1.0),
            "k_ic_search": search, "ucs_runs": ucs_runs, "before": before, "after": after,
            "targets": {"k_ic_Pa_sqrt_m": k_ic_target, "youngs_modulus_Pa": youngs_modulus_target,
                        "ucs_Pa": ucs_target}}


def before_after_table(result: dict) -> pd.DataFrame:
    """quantity, unit, target, before (factors 1, 1), after, rel_error_after."""
    rows = []
    units = {"k_ic_Pa_sqrt_m": ("K_IC", "MPa m^0.5", 1e-6), "youngs_modulus_Pa": ("E", "GPa", 1e-9),
             "ucs_Pa": ("UCS", "MPa", 1e-6)}
    for key, (label, unit, scale) in units.items():
        if key not in result["before"] and key not in result["after"]:
            continue
        target = result["targets"].get(key)
        after = result["after"].get(key, math.nan)
        rows.append({"quantity": label, "unit": unit,
                     "target": target * scale if target is not None else math.nan,
                     "before": result["before"].get(key, math.nan) * scale,
                     "after": after * scale,
                     "rel_error_after": (after - target) / target if target else math.nan})
    rows.append({"quantity": "strength_factor", "unit": "-", "target": math.nan, "before": 1.0,
                 "after": result["strength_factor"], "rel_error_after": math.nan})
    rows.append({"quantity": "modulus_factor", "unit": "-", "target": math.nan, "before": 1.0,
                 "after": result["modulus_factor"], "rel_error_after": math.nan})
    return pd.DataFrame(rows)


# ---------------------------------------------------------------------------- config driven
def scb_experiment_from_config(cfg: dict, **overrides):
    """The SCB experiment with the config's ``loading``/``scb``/``circles`` settings (SI)."""
    from egbm.experiments import get_experiment

    ld, scb, circ = cfg.get("loading", {}), cfg.get("scb", {}), cfg.get("circles", {})
    peak = ld.get("peak_estimate_kn")
    settings = dict(
        rate=float(ld.get("rate_m_s", 0.05)),
        fast_rate=None if ld.get("fast_rate_m_s") is None else float(ld["fast_rate_m_s"]),
        switch_at=ld.get("switch_at", "crack"),
        switch_fraction=float(ld.get("switch_fraction", 0.6)),
        peak_estimate=None if peak is None else float(peak) * 1e3,
        ramp_transits=float(ld.get("ramp_transits", 0.0)),
        stop_fraction=float(ld.get("stop_post_peak_fraction", 0.7)),
        min_cracks=int(ld.get("min_cracks", 1)),
        max_disp=float(ld.get("max_displacement_mm", 0.5)) * 1e-3,
        roller_radius=float(scb.get("roller_radius_mm", 2.5)) * 1e-3,
        cap_half_width=float(scb.get("loading_cap_half_width_mm", 0.0)) * 1e-3,
        circle_diameter=float(circ.get("diameter_mm", 1.25)) * 1e-3,
        circle_columns=tuple(x * 1e-3 for x in circ.get("column_offsets_mm", (-1.25, 0, 1.25))),
        support_columns=bool(circ.get("support_columns", True)))
    settings.update(overrides)
    return get_experiment("scb", **settings)


def run_settings_from_config(cfg: dict) -> dict:
    """``run_simulation`` keyword arguments from the config's ``dem``/``loading`` keys."""
    dem, ld = cfg.get("dem", {}), cfg.get("loading", {})
    return {"dt_safety": float(dem.get("timestep_safety", 0.4)),
            "damping": float(dem.get("damping", 0.7)),
            "density_scale": float(dem.get("density_scale", 1.0)),
            "damping_memory_transits": float(dem.get("damping_memory_transits", 0.0)),
            "mass_scaling_quantile": (None if dem.get("mass_scaling_quantile") is None
                                      else float(dem["mass_scaling_quantile"])),
            "record_every": int(ld.get("record_every_steps", 200)),
            "static_start_fraction": (None if not ld.get("static_start_fraction")
                                      else float(ld["static_start_fraction"]))}


def calibrate_from_config(cfg: dict, *, model, out, ucs_model=None, max_runs=None,
                          where: str = "config") -> dict:
    """The ``egbm calibrate`` step: search, then write into ``out``:

    - ``parameters.yaml``: the calibrated set (``microparameters`` block, config units),
    - ``calibration.csv`` and ``calibration.md``: the before/after table,
    - ``search.json``: every evaluation, the settings and the factors,
    - ``runs/scb-<k>/`` and ``runs/ucs-<k>/``: the run folders (docs/run-format.md).

    Everything is computed before anything is written.
    """
    from egbm.analysis.toughness import scb_fracture_toughness
    from egbm.dem.driver import run_simulation, write_run
    from egbm.dem.model_file import load_model

    cal = cfg.get("calibration", {})
    if "k_ic_target_mpa_sqrt_m" not in cal:
        raise ValueError(f"{where}: calibration.k_ic_target_mpa_sqrt_m is required")
    k_target = float(cal["k_ic_target_mpa_sqrt_m"]) * 1e6
    e_target = cal.get("youngs_modulus_target_gpa")
    e_target = None if e_target is None else float(e_target) * 1e9
    u_target = cal.get("ucs_target_mpa")
    u_target = None if u_target is None else float(u_target) * 1e6
    tolerance = float(cal.get("tolerance", 0.01))
    max_runs = int(max_runs if max_runs is not None else cal.get("max_runs", 6))
    if (e_target is not None or u_target is not None) and ucs_model is None:
        raise ValueError(f"{where}: calibration has E/UCS targets; pass --ucs-model")
    base = load_model(model)
    ucs_base = load_model(ucs_model) if ucs_model is not None else None
    geo = base.meta.get("geometry", {})
    scb_cfg = cfg.get("scb", {})
    radius = float(geo.get("radius_m", float(scb_cfg.get("diameter_mm", 50)) * 0.5e-3))
    span = float(geo.get("span_m", float(scb_cfg.get("span_mm", 30)) * 1e-3))
    notch = float(geo.get("notch_length_m", float(scb_cfg.get("notch_length_mm", 12.5)) * 1e-3))
    thickness = float(base.thickness)
    run_kw = run_settings_from_config(cfg)
    runs: list[tuple[str, object]] = []

    def k_ic_of(s, m):
        res = run_simulation(scale_model(base, strength_factor=s, modulus_factor=m),
                             scb_experiment_from_config(cfg), circles=False, **run_kw)
        runs.append((f"scb-{len(runs)}", res))
        return scb_fracture_toughness(res.summary["peak_load_N"], radius=radius,
                                      thickness=thickness, notch=notch, span=span)

    def modulus_of(s, m):
        from egbm.experiments import get_experiment

        ld = cfg.get("ucs", {})
        exp = get_experiment("ucs", rate=float(ld.get("rate_m_s", 0.2)),
                             ramp_transits=float(ld.get("ramp_transits", 2.0)),
                             max_disp=float(ld.get("max_displacement_mm", 1.0)) * 1e-3,
                             min_cracks=int(ld.get("min_cracks", 10)))
        # the static start is an SCB protocol (UCS runs explicitly from zero)
        ucs_kw = {**run_kw, "static_start_fraction": None}
        res = run_simulation(scale_model(ucs_base, strength_factor=s, modulus_factor=m), exp,
                             circles=False, **ucs_kw)
        runs.append((f"ucs-{len(runs)}", res))
        u = res.summary["ucs"]
        return {"youngs_modulus_Pa": u["youngs_modulus_Pa"], "ucs_Pa": u["ucs_Pa"]}

    result = calibrate(k_ic_of=k_ic_of, k_ic_target=k_target,
                       modulus_of=modulus_of if ucs_base is not None else None,
                       youngs_modulus_target=e_target, ucs_target=u_target,
                       tolerance=tolerance, max_runs=max_runs)
    base_params = params_for_config(cfg, where=where)
    calibrated = scale_params(base_params, strength_factor=result["strength_factor"],
                              modulus_factor=result["modulus_factor"])
    table = before_after_table(result)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    for name, res in runs:
        write_run(out / "runs" / name, res, [])
    chosen = cfg["microparameters"].get("parameter_set", "table_a1")
    write_parameter_set(out / "parameters.yaml", calibrated,
                        note=f"calibrated from {chosen}: bond strengths x "
                             f"{result['strength_factor']:.5g}, moduli x "
                             f"{result['modulus_factor']:.5g} (egbm calibrate)")
    write_csv(out / "calibration.csv", table)
    write_text(out / "calibration.md", _markdown(table, result, chosen))
    write_json(out / "search.json", {**result, "base_parameter_set": chosen,
                                     "run_settings": run_kw, "model": str(model),
                                     "ucs_model": None if ucs_model is None else str(ucs_model),
                                     "runs": [name for name, _ in runs]})
    return result


def _markdown(table: pd.DataFrame, result: dict, chosen: str) -> str:
    lines = [f"Calibration from parameter set `{chosen}`: strength factor "
             f"{result['strength_factor']:.4f}, modulus factor {result['modulus_factor']:.4f}, "
             f"{result['scb_runs']} SCB runs, converged: {result['converged']}.", "",
             "| quantity | unit | target | before | after | rel. error after |",
             "|---|---|---|---|---|---|"]
    for row in table.itertuples():
        lines.append(f"| {row.quantity} | {row.unit} | {row.target:.4g} | {row.before:.4g} | "
                     f"{row.after:.4g} | {row.rel_error_after:.2%} |")
    lines += ["", "| run | strength factor | K_IC [MPa m^0.5] |", "|---|---|---|"]
    for k, e in enumerate(result["k_ic_search"]["evaluations"]):
        lines.append(f"| {k} | {e['x']:.5g} | {e['value'] / 1e6:.5g} |")
    return "\n".join(lines).replace("nan%", "-").replace("| nan |", "| - |") + "\n"


__all__ = ["before_after_table", "calibrate", "calibrate_from_config", "params_for_config",
           "params_to_config", "run_settings_from_config", "scale_model", "scale_params",
           "scb_experiment_from_config", "secant_search", "write_parameter_set"]
