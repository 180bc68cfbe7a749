"""Figure A2: equivalent-diameter distributions per mineral, histograms with the fitted lognormal."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np


def figure_a2(dirs: list[Path], out) -> None:
    """One row per analysed section, one column per mineral.

    Histograms are of the crystals the edge rule counts, weighted by their edge-rule weight
    (density, mm^-1); the curve is the reported lognormal fit.
    """
    import matplotlib.pyplot as plt
    import pandas as pd
    from scipy import stats

    from egbm.io import save_figure
    from egbm.minerals import COLOURS, LABELS, NAMES

    names = list(NAMES.values())
    fig, axes = plt.subplots(len(dirs), len(names), figsize=(3.0 * len(names), 2.4 * len(dirs)), squeeze=False)
    for row, d in enumerate(dirs):
        summary = json.loads((d / "grain_sizes.json").read_text())
        crystals = pd.read_csv(d / "crystals.csv")
        for col, name in enumerate(names):
            ax = axes[row, col]
            sel = (crystals["mineral"] == name) & crystals["counted"].astype(bool)
            de = crystals.loc[sel, "equivalent_diameter_mm"].to_numpy()
            w = crystals.loc[sel, "weight_per_mm2"].to_numpy()
            fit = summary["minerals"].get(name, {}).get("lognormal")
            if summary.get("edge_rule") != "miles_lantuejoul":
                w = np.ones_like(de)
            if de.size:
                bins = np.linspace(0, max(de.max() * 1.05, 0.1), 16)
                ax.hist(de, bins=bins, weights=w, density=True, color=COLOURS[name], edgecolor="0.3", alpha=0.8)
            if fit:
                x = np.linspace(1e-3, ax.get_xlim()[1], 200)
                pdf = stats.lognorm.pdf(x, fit["sigma"], scale=math.exp(fit["mu"]) * 1e3)
                ax.plot(x, pdf, color="C3", lw=1.5)
                ax.text(0.97, 0.95, f"n = {int(sel.sum())}\nmedian {fit['median_mm']:.2f} mm\n"
                        f"$\\sigma_{{ln}}$ = {fit['sigma']:.2f}", transform=ax.transAxes, ha="right", va="top",
                        fontsize=7)
            if row == 0:
                ax.set_title(LABELS[name])
            if col == 0:
                ax.set_ylabel(f"{summary.get('name', d.name)}\ndensity (1/mm)")
            if row == len(dirs) - 1:
                ax.set_xlabel("equivalent diameter De (mm)")
    fig.suptitle("Grain size distributions of different minerals (Figure A2)")
    fig.tight_layout()
    save_figure(out, fig)
