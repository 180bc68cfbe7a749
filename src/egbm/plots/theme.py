"""The one look of every egbm figure: a seaborn theme with the project's font sizes.

Kept apart from :mod:`egbm.plots.style` (which draws specimens and cracks) so that the figure
modules of every stage can apply it with only matplotlib and seaborn imported.
"""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg", force=False)

RC = {
    "font.size": 9,
    "axes.titlesize": 10,
    "axes.labelsize": 9,
    "legend.fontsize": 8,
    "xtick.labelsize": 8,
    "ytick.labelsize": 8,
    "axes.spines.top": False,
    "axes.spines.right": False,
    "figure.dpi": 100,
    "savefig.dpi": 150,
}


def use_theme() -> None:
    """Set the seaborn ``ticks`` theme (colour-blind palette) with the sizes of :data:`RC`.

    Idempotent; the figure functions call it before drawing, so a figure looks the same
    whichever command draws it.
    """
    import seaborn as sns

    sns.set_theme(context="paper", style="ticks", palette="colorblind", rc=RC)
