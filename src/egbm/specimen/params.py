"""Microparameters in SI (Table A1) and their conversion from the config's paper units.

The SI dict that every builder takes (``params``)::

    {
      "minerals": {                       # one entry per mineral name of egbm.minerals.NAMES
        "quartz": {
          "density": 2650.0,              # kg/m^3
          "friction": 1.2,                # linear-part mu (also new contacts)
          "contact_modulus": 64e9,        # E* [Pa] of the linear part
          "contact_kratio": 1.0,          # k_n/k_s of the linear part
          "pb_modulus": 64e9,             # parallel-bond modulus E-bar [Pa]
          "pb_kratio": 1.0,               # parallel-bond k_n/k_s
          "pb_radius_multiplier": 1.0,    # lambda-bar
          "pb_tensile": 39.1e6,           # sigma-bar_c [Pa]
          "pb_cohesion": 39.1e6,          # c-bar [Pa]
          "pb_friction_deg": 30.0,        # phi-bar [deg]
        }, ...
      },
      "pb_mcf": 1.0,                      # moment-contribution factor beta-bar
      "smooth_joint": {
        "normal_stiffness_factor": 0.6,   # k_n^sj = 0.6 x mean pb k_n per area
        "shear_stiffness_factor": 0.8,    # k_s^sj = 0.8 x mean pb k_s per area
        "tensile": 14e6, "cohesion": 13e6,  # Pa
        "friction_deg": 30.0,             # bonded shear strength angle
        "friction_coefficient": 1.2,      # sliding friction after failure
        "radius_multiplier": 1.0,         # joint radius = multiplier x min(R1, R2)
      },
    }
"""

from __future__ import annotations

import copy
from pathlib import Path

from egbm.io import yaml_safe_load
from egbm.minerals import NAMES, code_of

MINERAL_KEYS = ("density", "friction", "contact_modulus", "contact_kratio", "pb_modulus", "pb_kratio",
                "pb_radius_multiplier", "pb_tensile", "pb_cohesion", "pb_friction_deg")
JOINT_KEYS = ("normal_stiffness_factor", "shear_stiffness_factor", "tensile", "cohesion", "friction_deg",
              "friction_coefficient")


def _mineral(rho, kratio, modulus_gpa, strength_mpa):
    return {"density": float(rho), "friction": 1.2, "contact_modulus": modulus_gpa * 1e9,
            "contact_kratio": kratio, "pb_modulus": modulus_gpa * 1e9, "pb_kratio": kratio,
            "pb_radius_multiplier": 1.0, "pb_tensile": strength_mpa * 1e6, "pb_cohesion": strength_mpa * 1e6,
            "pb_friction_deg": 30.0}


#: Table A1 of the paper, in SI.
TABLE_A1: dict = {
    "minerals": {
        "quartz": _mineral(2650, 1.0, 64, 39.1),
        "kfeldspar": _mineral(2600, 1.6, 40, 37.6),
        "plagioclase": _mineral(2600, 1.7, 52, 37.6),
        "biotite": _mineral(2850, 1.1, 24, 36.0),
    },
    "pb_mcf": 1.0,
    "smooth_joint": {"normal_stiffness_factor": 0.6, "shear_stiffness_factor": 0.8, "tensile": 14e6,
                     "cohesion": 13e6, "friction_deg": 30.0, "friction_coefficient": 1.2,
                     "radius_multiplier": 1.0},
}


def table_a1() -> dict:
    """A fresh copy of :data:`TABLE_A1`."""
    return copy.deepcopy(TABLE_A1)


def params_from_config(micro: dict, *, where: str = "config: microparameters") -> dict:
    """Convert the config block ``microparameters`` (GPa, MPa, degrees) to the SI ``params`` dict."""
    try:
        minerals = {}
        for name, m in micro["minerals"].items():
            key = NAMES[code_of(name, where=f"{where}.minerals")]
            minerals[key] = {
                "density": float(m["density_kg_m3"]), "friction": float(m["friction"]),
                "contact_modulus": float(m["contact_modulus_gpa"]) * 1e9,
                "contact_kratio": float(m["contact_kn_ks"]),
                "pb_modulus": float(m["pb_modulus_gpa"]) * 1e9, "pb_kratio": float(m["pb_kn_ks"]),
                "pb_radius_multiplier": float(m.get("pb_radius_multiplier", 1.0)),
                "pb_tensile": float(m["pb_tensile_mpa"]) * 1e6, "pb_cohesion": float(m["pb_cohesion_mpa"]) * 1e6,
                "pb_friction_deg": float(m["pb_friction_deg"]),
            }
        sj = micro["smooth_joint"]
        params = {"minerals": minerals, "pb_mcf": float(micro.get("pb_moment_contribution", 1.0)),
                  "smooth_joint": {
                      "normal_stiffness_factor": float(sj["normal_stiffness_factor"]),
                      "shear_stiffness_factor": float(sj["shear_stiffness_factor"]),
                      "tensile": float(sj["tensile_mpa"]) * 1e6, "cohesion": float(sj["cohesion_mpa"]) * 1e6,
                      "friction_deg": float(sj["friction_deg"]),
                      "friction_coefficient": float(sj["friction_coefficient"]),
                      "radius_multiplier": float(sj.get("radius_multiplier", 1.0))}}
    except KeyError as exc:
        raise ValueError(f"{where}: missing key {exc.args[0]!r}") from None
    validate_params(params, where=where)
    return params


def validate_params(params: dict, *, where: str = "params") -> None:
    """Check the SI ``params`` dict; raise ValueError naming the missing or bad field."""
    if "minerals" not in params or "smooth_joint" not in params:
        raise ValueError(f"{where}: expected keys 'minerals' and 'smooth_joint'")
    for name, m in params["minerals"].items():
        code_of(name, where=f"{where}.minerals")
        for key in MINERAL_KEYS:
            if key not in m:
                raise ValueError(f"{where}.minerals.{name}: missing {key!r}")
            if float(m[key]) < 0 or (key in ("density", "contact_modulus", "pb_modulus", "contact_kratio",
                                             "pb_kratio") and float(m[key]) <= 0):
                raise ValueError(f"{where}.minerals.{name}.{key}: expected a positive number, got {m[key]!r}")
    for key in JOINT_KEYS:
        if key not in params["smooth_joint"]:
            raise ValueError(f"{where}.smooth_joint: missing {key!r}")


def params_for_config(cfg: dict, *, where: str = "config") -> dict:
    """The SI microparameters the config names: ``microparameters.parameter_set`` is
    ``table_a1`` (the config's own Table A1 block) or the path of a YAML file holding a
    ``microparameters`` block in the config's units (what :func:`write_parameter_set` writes)."""
    micro = cfg["microparameters"]
    chosen = micro.get("parameter_set", "table_a1")
    if chosen in (None, "table_a1"):
        return params_from_config(micro, where=f"{where}: microparameters")
    path = Path(chosen)
    if not path.exists():
        raise FileNotFoundError(f"{where}: microparameters.parameter_set: {path} not found "
                                "(expected 'table_a1' or a calibrated parameters.yaml)")
    data = yaml_safe_load(path.read_text()) or {}
    if "microparameters" not in data:
        raise ValueError(f"{path}: expected a top-level 'microparameters' block")
    return params_from_config(data["microparameters"], where=f"{path}: microparameters")
