"""Figures of the study, one function per figure (see :mod:`egbm.plots.figures`)."""

from egbm.lazy import lazy_exports

#: the figures, imported on first use: the figure modules of the other stages import only
#: egbm.plots.theme, not the study figures' analysis modules and pandas
_EXPORTS = {
    "egbm.plots.figures": (
        "fig12_load_displacement",
        "fig14_crack_maps",
        "fig15_crack_type_shares",
        "fig16_circle_stress",
        "fig17_toughness",
        "fig18_dfn_cracks",
        "fig19_dfn_comparison",
        "fig20_classification",
        "fig_alpha_sweep",
        "fig_group_comparison",
    ),
}

__all__ = [name for names in _EXPORTS.values() for name in names]

__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS, globals())
