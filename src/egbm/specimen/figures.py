"""Specimen figures: mineral map with grain boundaries and DFN traces; paper Figure 13."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from egbm.io import save_figure
from egbm.minerals import COLOURS, LABELS, NAMES
from egbm.plots.theme import use_theme

use_theme()  # the project's one figure theme (seaborn), before anything is drawn

MODEL_SJOINT = 2


def _arrays(model):
    if isinstance(model, dict):
        return model, model.get("meta", {})
    from egbm.specimen.variants import read_model_arrays

    return read_model_arrays(model)


def draw_specimen(ax, arrays: dict, meta: dict | None = None, *, traces: bool = True, title: str | None = None):
    """Draw particles coloured by mineral, smooth joints as boundary ticks and DFN traces (mm)."""
    from matplotlib.collections import EllipseCollection, LineCollection
    from matplotlib.patches import Patch

    pos = arrays["particle_pos"] * 1e3
    rad = arrays["particle_radius"] * 1e3
    mineral = arrays["particle_mineral"].astype(int)
    colours = np.array(["#ffffff"] + [COLOURS[NAMES[c]] for c in range(1, 5)])
    ax.add_collection(EllipseCollection(2 * rad, 2 * rad, np.zeros_like(rad), offsets=pos, units="xy",
                                        offset_transform=ax.transData, facecolors=colours[mineral],
                                        edgecolors="none"))
    sj = arrays["contact_model"] == MODEL_SJOINT
    if np.any(sj):
        ci, cj = arrays["contact_i"][sj], arrays["contact_j"][sj]
        xi, xj = pos[ci], pos[cj]
        d = xj - xi
        dist = np.linalg.norm(d, axis=1)
        xc = xi + (rad[ci] + (dist - rad[ci] - rad[cj]) / 2)[:, None] * d / dist[:, None]
        n = arrays["sj_normal"][sj]
        t = np.column_stack([-n[:, 1], n[:, 0]])
        half = arrays["sj_radius"][sj][:, None] * 1e3
        ax.add_collection(LineCollection(np.stack([xc - half * t, xc + half * t], axis=1), colors="#1f4e9e",
                                         linewidths=0.6))
    tr = np.asarray(arrays.get("dfn_traces", np.zeros((0, 4))))
    if traces and tr.size and np.any(arrays.get("dfn_weakened", [False])):
        seg = tr.reshape(-1, 2, 2) * 1e3
        ax.add_collection(LineCollection(seg, colors="#d62728", linewidths=0.7))
    r = float((meta or {}).get("geometry", {}).get("radius_m", np.max(np.hypot(*arrays["particle_pos"].T)))) * 1e3
    ax.set_xlim(-r * 1.02, r * 1.02)
    ax.set_ylim(-r * 0.02, r * 1.02)
    ax.set_aspect("equal")
    ax.set_xlabel("x (mm)")
    ax.set_ylabel("y (mm)")
    if title:
        ax.set_title(title)
    handles = [Patch(color=COLOURS[NAMES[c]], label=LABELS[NAMES[c]]) for c in range(1, 5)]
    from matplotlib.lines import Line2D

    handles.append(Line2D([], [], color="#1f4e9e", lw=1, label="grain boundary (smooth joint)"))
    if traces and tr.size:
        handles.append(Line2D([], [], color="#d62728", lw=1, label="DFN trace"))
    return handles


def specimen_map(model, out: str | Path) -> Path:
    """Write the map of one specimen (minerals, smooth joints, DFN traces) as PNG."""
    import matplotlib.pyplot as plt

    arrays, meta = _arrays(model)
    fig, ax = plt.subplots(figsize=(9, 5))
    title = f"{meta.get('specimen', '')} ({meta.get('kind', '')})"
    dfn = meta.get("dfn", {})
    if dfn.get("enabled"):
        title += f", DFN alpha_m = {dfn.get('alpha_m')}, {dfn.get('n_weakened', 0)} bonds weakened"
    handles = draw_specimen(ax, arrays, meta, title=title)
    ax.legend(handles=handles, loc="upper left", fontsize=7, frameon=False, bbox_to_anchor=(1.0, 1.0))
    save_figure(out, fig)
    return Path(out)


def figure13(egbm_model, vgbm_model, out: str | Path) -> Path:
    """Paper Figure 13: an image-based GBM beside a Voronoi GBM (minerals and grain boundaries)."""
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(13, 4.2))
    a1, m1 = _arrays(egbm_model)
    a2, m2 = _arrays(vgbm_model)
    h = draw_specimen(axes[0], a1, m1, traces=False, title=f"(a) extended GBM {m1.get('specimen', '')}")
    draw_specimen(axes[1], a2, m2, traces=False, title=f"(b) Voronoi GBM {m2.get('specimen', '')}")
    fig.legend(handles=h, loc="lower center", ncol=5, fontsize=8, frameon=False)
    fig.subplots_adjust(bottom=0.2)
    save_figure(out, fig)
    return Path(out)
