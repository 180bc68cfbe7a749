"""Figures 2, 3, 5 and A2 of the paper for one photograph."""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import shapely  # noqa: E402
from matplotlib.collections import LineCollection  # noqa: E402
from matplotlib.colors import ListedColormap  # noqa: E402
from scipy import stats  # noqa: E402

from egbm.minerals import COLOURS, LABELS, NAMES  # noqa: E402
from egbm.plots.theme import use_theme  # noqa: E402

use_theme()  # the project's one figure theme (seaborn), before anything is drawn

_LABEL_CMAP = ListedColormap(["#ffffff"] + [COLOURS[NAMES[c]] for c in sorted(NAMES)])


def _thin(image: np.ndarray, max_px: int = 800) -> np.ndarray:
    """Every k-th pixel so the longer side is at most ``max_px`` (display only: saving a figure
    of a full-resolution float image costs seconds and the page cannot show more)."""
    step = max(1, int(np.ceil(max(image.shape[:2]) / max_px)))
    return image[::step, ::step]


def _show_labels(ax, labels, extent=None):
    if extent is None:
        extent = (0, labels.shape[1], labels.shape[0], 0)
    ax.imshow(_thin(labels), cmap=_LABEL_CMAP, vmin=-0.5, vmax=4.5, interpolation="nearest", extent=extent)


def figure_lab_channels(rgb: np.ndarray, lab: np.ndarray):
    """Figure 2: the photo and its L*, a*, b* channels."""
    fig, axes = plt.subplots(2, 2, figsize=(9, 9))
    axes[0, 0].imshow(_thin(rgb))
    axes[0, 0].set_title("(a) original (sRGB)")
    for ax, k, title, cmap in ((axes[0, 1], 0, "(b) lightness L*", "gray"),
                               (axes[1, 0], 1, "(c) red-green a*", "RdYlGn_r"),
                               (axes[1, 1], 2, "(d) yellow-blue b*", "cividis")):
        im = ax.imshow(_thin(lab[..., k]), cmap=cmap)
        ax.set_title(title)
        fig.colorbar(im, ax=ax, fraction=0.046, pad=0.02)
    for ax in axes.ravel():
        ax.set_axis_off()
    fig.tight_layout()
    return fig


def figure_histograms(lab: np.ndarray, used: dict, configured: dict | None, auto: dict | None):
    """Figure 3: histograms of L* and b* with the thresholds marked."""
    fig, (ax_l, ax_b) = plt.subplots(1, 2, figsize=(11, 4))
    L, b = lab[..., 0].ravel(), lab[..., 2].ravel()
    if L.size > 2_000_000:  # a regular subsample keeps the histogram shape and saves time
        step = int(np.ceil(L.size / 2_000_000))
        L, b = L[::step], b[::step]
    ax_l.hist(L, bins=200, range=(0, 100), color="0.35")
    ax_l.set_xlabel("L*")
    ax_l.set_ylabel("pixels")
    ax_l.set_title("(a) L* channel")
    feldspar = L >= used["L_quartz_feldspar"]
    lo, hi = np.percentile(b, [0.05, 99.95])
    ax_b.hist(b, bins=200, range=(lo, hi), color="0.75", label="all pixels")
    ax_b.hist(b[feldspar], bins=200, range=(lo, hi), color="#c77d8a", alpha=0.8, label="L* above feldspar threshold")
    ax_b.set_xlabel("b*")
    ax_b.set_title("(b) b* channel")
    styles = []
    if configured:
        styles.append((configured, "-", "tab:blue", "configured"))
    if auto:
        styles.append((auto, "--", "tab:orange", "automatic"))
    if not styles:
        styles.append((used, "-", "tab:blue", "used"))
    for values, ls, colour, name in styles:
        for key in ("L_biotite_quartz", "L_quartz_feldspar"):
            ax_l.axvline(values[key], ls=ls, color=colour, label=f"{name} {key} = {values[key]:.1f}")
        ax_b.axvline(values["b_kfeldspar"], ls=ls, color=colour, label=f"{name} b = {values['b_kfeldspar']:.1f}")
    ax_l.legend(fontsize=7)
    ax_b.legend(fontsize=7)
    fig.tight_layout()
    return fig


def _zoom_box(shape):
    h, w = shape
    size = max(16, min(h, w) // 4)
    r0, c0 = (h - size) // 2, (w - size) // 2
    return r0, c0, size


def figure_processing(rgb, segmented, enhanced, polygons, grain_mineral):
    """Figure 5: original, segmented, zoom of the enhanced image and of the vectorised fabric."""
    r0, c0, size = _zoom_box(enhanced.shape)
    fig, axes = plt.subplots(2, 2, figsize=(10, 10))
    h, w = enhanced.shape
    axes[0, 0].imshow(_thin(rgb), extent=(0, w, h, 0))
    axes[0, 0].set_title("(a) original image")
    _show_labels(axes[0, 1], segmented)
    axes[0, 1].add_patch(plt.Rectangle((c0, r0), size, size, fill=False, ec="red", lw=1.5))
    axes[0, 1].set_title("(b) segmented")
    zoom = enhanced[r0:r0 + size, c0:c0 + size]
    _show_labels(axes[1, 0], zoom, extent=(c0, c0 + size, r0 + size, r0))
    axes[1, 0].set_title("(c) enhanced (zoom of the red box)")
    box = shapely.box(c0, r0, c0 + size, r0 + size)
    axes[1, 1].set_facecolor("white")
    hit = shapely.intersects(polygons, box)
    segs = []
    for poly in polygons[hit]:
        for ring in [poly.exterior, *poly.interiors]:
            segs.append(np.asarray(ring.coords))
    axes[1, 1].add_collection(LineCollection(segs, colors="k", linewidths=0.6))
    axes[1, 1].set_xlim(c0, c0 + size)
    axes[1, 1].set_ylim(r0 + size, r0)
    axes[1, 1].set_aspect("equal")
    axes[1, 1].set_title(f"(d) vectorised fabric ({len(polygons)} grains in all)")
    for ax in axes.ravel():
        ax.set_xticks([])
        ax.set_yticks([])
    handles = [plt.Rectangle((0, 0), 1, 1, fc=COLOURS[NAMES[c]], ec="k") for c in sorted(NAMES)]
    fig.legend(handles, [LABELS[NAMES[c]] for c in sorted(NAMES)], loc="lower center", ncol=4)
    fig.tight_layout(rect=(0, 0.04, 1, 1))
    return fig


def figure_grain_sizes(table: dict, size_stats: dict):
    """Figure A2: equivalent-diameter distributions per mineral with the lognormal fits."""
    fig, axes = plt.subplots(1, 4, figsize=(14, 3.4))
    for ax, code in zip(axes, sorted(NAMES), strict=True):
        name = NAMES[code]
        d_mm = table["equivalent_diameter_m"][table["mineral"] == code] * 1e3
        ax.set_title(f"{LABELS[name]} (n = {d_mm.size})")
        ax.set_xlabel("equivalent diameter (mm)")
        if d_mm.size == 0:
            continue
        ax.hist(d_mm, bins=min(30, max(5, d_mm.size // 3)), density=True, color=COLOURS[name], ec="k")
        fit = size_stats.get(name, {}).get("fits", {}).get("lognormal")
        if fit:
            x = np.linspace(max(d_mm.min() * 0.5, 1e-6), d_mm.max() * 1.1, 300)
            pdf = stats.lognorm.pdf(x * 1e-3, fit["sigma_ln"], 0, np.exp(fit["mu_ln_m"])) * 1e-3
            ax.plot(x, pdf, "k-", label=f"lognormal\nmu={fit['mu_ln_m']:.2f}, sigma={fit['sigma_ln']:.2f}")
            ax.legend(fontsize=7)
    axes[0].set_ylabel("density (1/mm)")
    fig.tight_layout()
    return fig
