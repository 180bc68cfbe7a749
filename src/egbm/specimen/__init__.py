"""Specimen generation (paper section 4): SCB packing, image-based EGBMs, Voronoi GBMs, DFN.

Public functions (keyword-only, SI units):

- :func:`make_packing` - material genesis of the carved SCB packing, shared by every specimen;
- :func:`build_egbm` - image-based model from a photo window's grain raster and fabric;
- :func:`build_vgbm` - Voronoi (power-diagram) model matching a Table A2 composition;
- :func:`make_variant` / :func:`with_weakening` - DFN-off and alpha_m variants.
"""

from egbm.lazy import lazy_exports

#: module -> its public names, imported on first use, so that a command that needs one small
#: module (``egbm build calibrated``, ``egbm build variant``) does not import the packing, fabric
#: and DFN modules (egbm.specimen.fabric alone takes about 0.9 s)
_EXPORTS = {
    "egbm.specimen.build": ("build_egbm", "build_egbm_arrays", "build_vgbm", "build_vgbm_arrays"),
    "egbm.specimen.variants": ("make_variant", "read_model_arrays", "with_weakening",
                               "write_model"),
    "egbm.specimen.genesis": ("Grading", "Packing", "inside_scb", "load_packing", "make_packing",
                              "save_packing"),
    "egbm.specimen.params": ("params_from_config", "table_a1"),
}

__all__ = ["make_packing", "load_packing", "save_packing", "Packing", "Grading", "inside_scb",
           "build_egbm",
           "build_egbm_arrays", "build_vgbm", "build_vgbm_arrays", "make_variant", "with_weakening",
           "read_model_arrays", "write_model", "params_from_config", "table_a1"]

__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS, globals())
