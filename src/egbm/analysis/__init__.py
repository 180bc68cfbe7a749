"""Analysis of SCB runs: K_IC, crack initiation, crack types, the main crack, study tables."""

import importlib

#: public name -> the module that defines it, imported on first use (PEP 562): `egbm analyse
#: run` and the movies then do not import the study tables' scipy.stats
_EXPORTS = {
    **dict.fromkeys(("CRACK_TYPE_LABELS", "CRACK_TYPES", "classify_cracks", "crack_counts",
                     "crack_path_distance", "dfn_coincidence", "first_crack", "main_crack",
                     "quasi_static_check"),
                    "egbm.analysis.cracks"),
    **dict.fromkeys(("analyse_run", "write_run_analysis"), "egbm.analysis.run"),
    **dict.fromkeys(("ScbGeometry", "load_model_info", "load_run", "resolve_geometry"),
                    "egbm.analysis.runio"),
    **dict.fromkeys(("circle_stress_profiles",), "egbm.analysis.stress"),
    **dict.fromkeys(("PAPER_TYPES", "ablation_table", "alpha_sweep_table",
                     "classification_sensitivity", "classify_patterns", "compare_groups",
                     "dfn_quartz_share", "read_results", "runs_table"),
                    "egbm.analysis.study"),
    **dict.fromkeys(("LAB_K_IC", "scb_fracture_toughness", "scb_geometry_factor",
                     "scb_peak_load_for_toughness"),
                    "egbm.analysis.toughness"),
}

__all__ = [
    "CRACK_TYPES",
    "CRACK_TYPE_LABELS",
    "LAB_K_IC",
    "PAPER_TYPES",
    "ScbGeometry",
    "ablation_table",
    "alpha_sweep_table",
    "analyse_run",
    "circle_stress_profiles",
    "classification_sensitivity",
    "classify_cracks",
    "classify_patterns",
    "compare_groups",
    "crack_counts",
    "crack_path_distance",
    "dfn_coincidence",
    "dfn_quartz_share",
    "first_crack",
    "load_model_info",
    "load_run",
    "main_crack",
    "quasi_static_check",
    "read_results",
    "resolve_geometry",
    "runs_table",
    "scb_fracture_toughness",
    "scb_geometry_factor",
    "scb_peak_load_for_toughness",
    "write_run_analysis",
]


def __getattr__(name):
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module 'egbm.analysis' has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value
    return value


def __dir__():
    return sorted(set(globals()) | set(__all__))
