"""Figure of the stand-in photos beside their ground-truth mineral maps."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from egbm.io import save_figure
from egbm.minerals import COLOURS, LABELS, NAMES
from egbm.plots.theme import use_theme
from egbm.synth.photo import load_truth

use_theme()  # the project's one figure theme (seaborn), before anything is drawn


def _hex_rgb(h: str) -> tuple[float, float, float]:
    h = h.lstrip("#")
    return tuple(int(h[i:i + 2], 16) / 255 for i in (0, 2, 4))


def save_photo_figure(*, photos: list[str | Path], out: str | Path, max_px: int = 900,
                      crop_px: int | None = None) -> Path:
    """Save a figure with each photo above its truth label map.

    Parameters
    ----------
    photos : list of paths
        Photo PNGs written by :func:`egbm.synth.write_photo` (truth beside each).
    out : path
        Figure file (PNG/SVG/PDF by extension).
    max_px : int
        Longest edge each panel is downsampled to (area averaging).
    crop_px : int, optional
        Show only the top-left ``crop_px`` square at full resolution (for close-ups).

    Returns
    -------
    Path of the figure
    """
    import matplotlib.pyplot as plt
    from matplotlib.patches import Patch

    if not photos:
        raise ValueError("photos: give at least one photo")
    lut = np.zeros((5, 3))
    for code, name in NAMES.items():
        lut[code] = _hex_rgb(COLOURS[name])
    n = len(photos)
    fig, axes = plt.subplots(2, n, figsize=(3.6 * n, 7.6), squeeze=False)
    for j, p in enumerate(photos):
        p = Path(p)
        img = cv2.imread(str(p), cv2.IMREAD_COLOR)
        if img is None:
            raise FileNotFoundError(f"{p}: not a readable image")
        rgb = cv2.cvtColor(img, cv2.COLOR_BGR2RGB)
        truth = load_truth(p)
        labels = truth["labels"]
        px_mm = truth["pixel_size_m"] * 1e3
        if crop_px:
            rgb, labels = rgb[:crop_px, :crop_px], labels[:crop_px, :crop_px]
        scale = min(1.0, max_px / max(rgb.shape[:2]))
        size = (max(1, int(rgb.shape[1] * scale)), max(1, int(rgb.shape[0] * scale)))
        shown = cv2.resize(rgb, size, interpolation=cv2.INTER_AREA) if scale < 1 else rgb
        lab_shown = cv2.resize(labels, size, interpolation=cv2.INTER_NEAREST) if scale < 1 \
            else labels
        extent = (0, rgb.shape[1] * px_mm, rgb.shape[0] * px_mm, 0)
        spec = truth["params"].get("specimen", j + 1)
        comp = truth["params"].get("composition_achieved", {})
        axes[0, j].imshow(shown, extent=extent, interpolation="antialiased")
        axes[0, j].set_title(f"Specimen {spec}: photograph", fontsize=10)
        axes[1, j].imshow(lut[lab_shown], extent=extent, interpolation="nearest")
        axes[1, j].set_title("truth: " + ", ".join(f"{k[:1].upper() if k != 'kfeldspar' else 'K'}"
                                                 f" {100 * v:.0f}%" for k, v in comp.items()),
                             fontsize=9)
        for ax in axes[:, j]:
            ax.set_xlabel("x (mm)", fontsize=8)
            ax.tick_params(labelsize=7)
        axes[0, j].set_ylabel("y (mm)", fontsize=8)
        axes[1, j].set_ylabel("y (mm)", fontsize=8)
    handles = [Patch(facecolor=COLOURS[m], edgecolor="k", label=LABELS[m]) for m in NAMES.values()]
    fig.legend(handles=handles, loc="lower center", ncol=4, fontsize=9, frameon=False)
    fig.tight_layout(rect=(0, 0.04, 1, 1))
    out = Path(out)
    save_figure(out, fig)
    return out
