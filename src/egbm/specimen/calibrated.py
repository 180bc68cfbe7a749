"""Calibrated models: a built model scaled by the factors of a ``calibration.json``.

Both factors enter the model arrays linearly (egbm.experiments.calibration), so scaling the
arrays of a built model equals rebuilding it with the scaled parameter set:

- ``strength_factor`` s multiplies every bond and joint strength (:data:`STRENGTH_ARRAYS`);
- ``modulus_factor`` m multiplies every stiffness and modulus (:data:`MODULUS_ARRAYS`), leaving
  the k_n/k_s ratios.
"""

from __future__ import annotations

import copy
import json
from pathlib import Path

import numpy as np

from egbm.formats.model import write_model_npz

STRENGTH_ARRAYS = ("pb_ten", "pb_coh", "pb_ten_intact", "pb_coh_intact", "sj_ten", "sj_coh")
MODULUS_ARRAYS = ("contact_kn", "contact_ks", "pb_kn", "pb_ks", "sj_kn", "sj_ks", "mineral_emod")


def scale_arrays(arrays: dict, meta: dict, *, strength_factor: float = 1.0,
                 modulus_factor: float = 1.0) -> tuple[dict, dict]:
    """Copies of a model's arrays and meta with every strength x s and every modulus x m
    (of a validated model, whose optional keys are filled); ``meta["calibration_factors"]``
    records them."""
    if not (strength_factor > 0 and modulus_factor > 0):
        raise ValueError(f"scale factors must be > 0, got strength {strength_factor}, "
                         f"modulus {modulus_factor}")
    out = {k: (np.array(v, copy=True) if isinstance(v, np.ndarray) else v)
           for k, v in arrays.items()}
    for key in STRENGTH_ARRAYS:
        if key in out:
            out[key] = np.asarray(out[key]) * strength_factor
    for key in MODULUS_ARRAYS:
        if key in out:
            out[key] = np.asarray(out[key]) * modulus_factor
    new_meta = copy.deepcopy(meta)
    new_meta["calibration_factors"] = {"strength": strength_factor, "modulus": modulus_factor}
    return out, new_meta


def read_calibration(path) -> dict:
    """The factors of a ``calibration.json`` (``strength_factor``, ``modulus_factor``)."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: calibration record not found (run `egbm calibrate`)")
    try:
        data = json.loads(path.read_text())
    except json.JSONDecodeError as exc:
        raise ValueError(f"{path}: not valid JSON ({exc})") from None
    for key in ("strength_factor", "modulus_factor"):
        value = data.get(key)
        if not isinstance(value, (int, float)) or not value > 0:
            raise ValueError(f"{path}: {key}: expected a positive number, got {value!r}")
    return data


def apply_calibration(model_path, out, *, calibration=None) -> dict:
    """Write ``model_path`` scaled by the factors of a ``calibration.json`` (or unchanged,
    ``calibration=None``) to ``out``, atomically. Returns the factors applied."""
    from egbm.specimen.variants import read_model_arrays

    arrays, meta = read_model_arrays(model_path)
    if calibration is None:
        factors = {"strength": 1.0, "modulus": 1.0, "source": "none (Table A1 as configured)"}
        scaled, new_meta = arrays, copy.deepcopy(meta)
    else:
        data = read_calibration(calibration)
        scaled, new_meta = scale_arrays(arrays, meta,
                                        strength_factor=float(data["strength_factor"]),
                                        modulus_factor=float(data["modulus_factor"]))
        factors = dict(new_meta["calibration_factors"], source=str(calibration))
    new_meta["calibration_factors"] = factors
    write_model_npz(out, scaled, meta=new_meta)
    return factors
