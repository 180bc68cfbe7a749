"""Analysis of SCB runs: K_IC, crack initiation, crack types, the main crack, study tables."""

from egbm.lazy import lazy_exports

#: module -> its public names, imported on first use: `egbm analyse run` and the movies then do
#: not import the study tables' scipy.stats
_EXPORTS = {
    "egbm.analysis.cracks": ("CRACK_TYPE_LABELS", "CRACK_TYPES", "classify_cracks", "crack_counts",
                             "crack_path_distance", "dfn_coincidence", "first_crack",
                             "main_crack", "quasi_static_check"),
    "egbm.analysis.run": ("analyse_run", "write_run_analysis"),
    "egbm.analysis.runio": ("ScbGeometry", "load_model_info", "load_run", "resolve_geometry"),
    "egbm.analysis.stress": ("circle_stress_profiles",),
    "egbm.analysis.study": ("PAPER_TYPES", "ablation_table", "alpha_sweep_table",
                            "classification_sensitivity", "classify_patterns", "compare_groups",
                            "dfn_quartz_share", "read_results", "runs_table"),
    "egbm.analysis.toughness": ("LAB_K_IC", "scb_fracture_toughness", "scb_geometry_factor",
                                "scb_peak_load_for_toughness"),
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

__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS, globals())
