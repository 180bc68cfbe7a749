"""Specimen generation (paper section 4): SCB packing, image-based EGBMs, Voronoi GBMs, DFN.

Public functions (keyword-only, SI units):

- :func:`make_packing` - material genesis of the carved SCB packing, shared by every specimen;
- :func:`build_egbm` - image-based model from a photo window's grain raster and fabric;
- :func:`build_vgbm` - Voronoi (power-diagram) model matching a Table A2 composition;
- :func:`make_variant` / :func:`with_weakening` - DFN-off and alpha_m variants.
"""

import importlib

#: public name -> the module that defines it. Imported on first use (PEP 562), so that a command
#: that needs one small module (``egbm build calibrated``, ``egbm build variant``) does not pay
#: for the packing, fabric and DFN modules (about 1.3 s of imports per workflow job).
_EXPORTS = {
    **dict.fromkeys(("build_egbm", "build_egbm_arrays", "build_vgbm", "build_vgbm_arrays"),
                    "egbm.specimen.build"),
    **dict.fromkeys(("make_variant", "read_model_arrays", "with_weakening", "write_model"),
                    "egbm.specimen.variants"),
    **dict.fromkeys(("Grading", "Packing", "inside_scb", "load_packing", "make_packing",
                     "save_packing"), "egbm.specimen.genesis"),
    **dict.fromkeys(("params_from_config", "table_a1"), "egbm.specimen.params"),
}

__all__ = ["make_packing", "load_packing", "save_packing", "Packing", "Grading", "inside_scb",
           "build_egbm",
           "build_egbm_arrays", "build_vgbm", "build_vgbm_arrays", "make_variant", "with_weakening",
           "read_model_arrays", "write_model", "params_from_config", "table_a1"]


def __getattr__(name):
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module 'egbm.specimen' has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value
    return value


def __dir__():
    return sorted(set(globals()) | set(__all__))
