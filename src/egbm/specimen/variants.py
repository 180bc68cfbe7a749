"""Model files in and out, and the DFN variants of a built model (DFN off, another alpha_m).

Kept apart from :mod:`egbm.specimen.build` so that ``egbm build variant`` and ``egbm build
calibrated`` import only numpy and the format, not the packing, fabric and DFN modules.
"""

from __future__ import annotations

import copy
import logging
from pathlib import Path

import numpy as np

from egbm.formats.model import write_model_npz
from egbm.specimen.bonding import MODEL_PBOND

logger = logging.getLogger(__name__)


def write_model(path: str | Path, arrays: dict, meta: dict) -> Path:
    """Write a model NPZ atomically (``egbm.formats.write_model_npz``)."""
    return write_model_npz(path, arrays, meta=meta)


def read_model_arrays(path: str | Path) -> tuple[dict, dict]:
    """Arrays (``thickness`` [m] among them) and meta of a model file, validated against every
    key and value rule of docs/model-format.md (``egbm.dem.model_file.load_model``: the contact
    laws' keys belong to the DEM's law registry, so a model handed to a specimen command is
    checked where the format is defined; optional keys are filled)."""
    from egbm.dem.model_file import load_model

    model = load_model(path)
    arrays = model.arrays()
    arrays["thickness"] = np.array(model.thickness)
    return arrays, model.meta


def _set_weakening(arrays: dict, alpha: float) -> None:
    """pb_ten, pb_coh = alpha x intact on the DFN-weakened bonds (in place).

    alpha = 0 leaves no strength at all: those bonds are written as plain linear contacts
    (contact_model 0, what a zero-strength bond becomes at its first step) because the model
    format requires positive bond strengths; they keep ``dfn_weakened`` and their intact
    strengths, so a later variant with alpha > 0 restores the bond.
    """
    weak = np.asarray(arrays["dfn_weakened"], bool)
    arrays["pb_ten"] = np.where(weak, alpha * arrays["pb_ten_intact"], arrays["pb_ten"])
    arrays["pb_coh"] = np.where(weak, alpha * arrays["pb_coh_intact"], arrays["pb_coh"])
    model = np.asarray(arrays["contact_model"]).copy()
    model[weak] = MODEL_PBOND if alpha > 0 else 0
    arrays["contact_model"] = model


def with_weakening(model_arrays: dict, alpha_m: float | None, meta: dict | None = None) -> tuple[dict, dict]:
    """The same model with the DFN weakening factor changed (``None`` or ``dfn_off``: no DFN).

    Only ``pb_ten``, ``pb_coh`` (recomputed from ``pb_*_intact`` on the bonds a DFN trace
    crosses) and, for the DFN-off model, ``dfn_weakened`` (all False) change; ``dfn_traces`` is
    kept for the figures. For alpha_m = 0 the weakened bonds become linear contacts
    (``contact_model`` 0), see :func:`_set_weakening`. Every other array is copied unchanged.

    Parameters
    ----------
    model_arrays : dict
        Arrays of a model built with the DFN enabled.
    alpha_m : float or None
        New weakening factor in [0, 1]; None gives the DFN-off model.
    meta : dict, optional
        Meta to update (``dfn.alpha_m``, ``dfn.enabled``, ``variant``).
    """
    arrays = {k: (v.copy() if isinstance(v, np.ndarray) else v) for k, v in model_arrays.items()}
    weak = np.asarray(arrays["dfn_weakened"], bool)
    ten0, coh0 = np.asarray(arrays["pb_ten_intact"]), np.asarray(arrays["pb_coh_intact"])
    new_meta = copy.deepcopy(meta) if meta is not None else {}
    dfn_meta = new_meta.setdefault("dfn", {})
    if alpha_m is None:
        arrays["pb_ten"] = np.where(weak, ten0, arrays["pb_ten"])
        arrays["pb_coh"] = np.where(weak, coh0, arrays["pb_coh"])
        model = np.asarray(arrays["contact_model"]).copy()
        model[weak] = MODEL_PBOND  # undo an alpha_m = 0 variant's unbonding
        arrays["contact_model"] = model
        arrays["dfn_weakened"] = np.zeros_like(weak)
        dfn_meta.update({"enabled": False, "removed_from_weakened_bonds": int(weak.sum())})
        new_meta["variant"] = "dfn_off"
    else:
        alpha_m = float(alpha_m)
        if not 0 <= alpha_m <= 1:
            raise ValueError(f"alpha_m must lie in [0, 1], got {alpha_m}")
        _set_weakening(arrays, alpha_m)
        dfn_meta["alpha_m"] = alpha_m
        new_meta["variant"] = f"alpha_{alpha_m:g}"
    return arrays, new_meta


def make_variant(out: str | Path, *, model: str | Path, alpha_m: float | None = None,
                 dfn_off: bool = False) -> dict:
    """Write a variant of a model file: DFN off, or another weakening factor alpha_m."""
    if dfn_off == (alpha_m is not None):
        raise ValueError("make_variant: give exactly one of alpha_m or dfn_off=True")
    arrays, meta = read_model_arrays(model)
    if not np.any(arrays["dfn_weakened"]) and not dfn_off:
        logger.warning("make_variant: %s has no DFN-weakened bond; alpha_m changes nothing", model)
    new_arrays, new_meta = with_weakening(arrays, None if dfn_off else alpha_m, meta)
    new_meta["variant_of"] = str(model)
    write_model(out, new_arrays, new_meta)
    return new_meta
