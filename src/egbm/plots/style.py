"""Shared drawing helpers: crack colours, the SCB outline, crack traces, the mineral background."""

from __future__ import annotations

from collections.abc import Sequence

import matplotlib

matplotlib.use("Agg", force=False)
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402
from matplotlib.collections import EllipseCollection, LineCollection  # noqa: E402
from matplotlib.lines import Line2D  # noqa: E402
from matplotlib.patches import Polygon  # noqa: E402

from egbm.analysis.cracks import CRACK_TYPE_LABELS, CRACK_TYPES  # noqa: E402
from egbm.analysis.runio import ModelInfo, ScbGeometry  # noqa: E402
from egbm.minerals import COLOURS, NAMES  # noqa: E402
from egbm.plots.theme import use_theme  # noqa: E402

#: crack-type colours as in the paper's Figures 14 and 15: intragranular tensile red,
#: intergranular tensile green, intergranular shear blue; intragranular shear (rare) black
CRACK_COLOURS = {
    "intra_tensile": "#d62728",
    "intra_shear": "#111111",
    "inter_tensile": "#2ca02c",
    "inter_shear": "#1f4fd6",
}
WEAKENED_COLOUR = "#00b050"  # Figure 18: cracks in DFN-weakened bonds (green)
PLAIN_CRACK_COLOUR = "#303030"
DFN_TRACE_COLOUR = "#8e44ad"  # Figure 19: weakened bonds / DFN traces (purple)
EGBM_COLOUR = "#c0504d"
VGBM_COLOUR = "#4f81bd"
TYPE_COLOURS = {1: "#d62728", 2: "#ff7f0e", 3: "#1f77b4", 4: "#2ca02c"}
TYPE_MARKERS = {1: "o", 2: "s", 3: "^", 4: "D"}
MM = 1e3


def apply_style() -> None:
    """The project's one figure theme (seaborn ``ticks``; :func:`egbm.plots.theme.use_theme`)."""
    use_theme()


def outline_xy(geo: ScbGeometry, notch_width: float, n: int = 200) -> np.ndarray:
    """The SCB outline (arc, flat edge with the notch) as a closed polygon [m]."""
    t = np.linspace(0.0, np.pi, n)
    arc = np.column_stack([geo.radius * np.cos(t), geo.radius * np.sin(t)])
    w = notch_width / 2
    base = np.array(
        [
            [-geo.radius, 0.0],
            [-w, 0.0],
            [-w, geo.notch],
            [w, geo.notch],
            [w, 0.0],
            [geo.radius, 0.0],
        ]
    )
    return np.vstack([arc, base])


def draw_specimen(
    ax, geo: ScbGeometry, *, notch_width: float = 1e-3, supports: bool = True
) -> None:
    """Outline, notch and rollers of an SCB specimen, in mm."""
    poly = outline_xy(geo, notch_width) * MM
    ax.add_patch(Polygon(poly, closed=True, fill=False, edgecolor="black", linewidth=0.9, zorder=4))
    if supports:
        size = 0.06 * geo.radius * MM
        for x in (-geo.span / 2, geo.span / 2):
            ax.add_patch(
                Polygon(
                    [[x * MM, 0], [x * MM - size / 2, -size], [x * MM + size / 2, -size]],
                    closed=True,
                    color="#555555",
                    zorder=4,
                )
            )
        ax.annotate(
            "",
            xy=(0, geo.radius * MM),
            xytext=(0, geo.radius * MM * 1.12),
            arrowprops={"arrowstyle": "-|>", "color": "#555555", "lw": 1.2},
            zorder=4,
        )
    ax.set_aspect("equal")


def crack_segments(cracks: pd.DataFrame) -> np.ndarray:
    """(K, 2, 2) crack traces [mm]: length ``size_m`` through the centre, perpendicular to the normal."""
    if cracks.empty:
        return np.zeros((0, 2, 2))
    c = cracks[["x_m", "y_m"]].to_numpy(float)
    t = np.column_stack([-cracks["ny"].to_numpy(float), cracks["nx"].to_numpy(float)])
    norm = np.hypot(t[:, 0], t[:, 1])
    t = t / np.where(norm > 0, norm, 1.0)[:, None]
    half = 0.5 * cracks["size_m"].to_numpy(float)[:, None] * t
    return np.stack([c - half, c + half], axis=1) * MM


def draw_cracks(
    ax, cracks: pd.DataFrame, colours, *, linewidth: float = 1.3, zorder: int = 5
) -> None:
    """Draw crack traces; ``colours`` is one colour or a per-row sequence."""
    if cracks.empty:
        return
    ax.add_collection(
        LineCollection(
            crack_segments(cracks),
            colors=colours,
            linewidths=linewidth,
            zorder=zorder,
            capstyle="round",
        )
    )


def draw_cracks_by_type(ax, cracks: pd.DataFrame, **kwargs) -> None:
    """Draw cracks coloured by their type (needs ``crack_type``)."""
    colours = [CRACK_COLOURS[t] for t in cracks["crack_type"]] if not cracks.empty else []
    draw_cracks(ax, cracks, colours, **kwargs)


def draw_minerals(ax, model: ModelInfo, *, window=None, alpha: float = 0.35) -> None:
    """Particles as discs coloured by mineral (faded), optionally only those in ``window`` [m]."""
    pos, rad, mineral = model.particle_pos, model.particle_radius, model.particle_mineral
    if window is not None:
        (x0, x1), (y0, y1) = window
        keep = (
            (pos[:, 0] >= x0 - rad)
            & (pos[:, 0] <= x1 + rad)
            & (pos[:, 1] >= y0 - rad)
            & (pos[:, 1] <= y1 + rad)
        )
        pos, rad, mineral = pos[keep], rad[keep], mineral[keep]
    colours = [COLOURS.get(NAMES.get(int(m), ""), "#ffffff") for m in mineral]
    ax.add_collection(
        EllipseCollection(
            2 * rad * MM,
            2 * rad * MM,
            np.zeros(len(rad)),
            units="xy",
            offsets=pos * MM,
            offset_transform=ax.transData,
            facecolors=colours,
            edgecolors="none",
            alpha=alpha,
            zorder=1,
        )
    )


def draw_dfn(
    ax, model: ModelInfo, *, colour: str = DFN_TRACE_COLOUR, linewidth: float = 1.0
) -> None:
    """The weakened bonds of a model (their contact traces), or its DFN traces where no bond is flagged."""
    if model.dfn_weakened.any():
        i, j = model.contact_i[model.dfn_weakened], model.contact_j[model.dfn_weakened]
        pi, pj = model.particle_pos[i], model.particle_pos[j]
        normal = pj - pi
        frame = pd.DataFrame(
            {
                "x_m": 0.5 * (pi[:, 0] + pj[:, 0]),
                "y_m": 0.5 * (pi[:, 1] + pj[:, 1]),
                "nx": normal[:, 0],
                "ny": normal[:, 1],
                "size_m": 2 * np.minimum(model.particle_radius[i], model.particle_radius[j]),
            }
        )
        draw_cracks(ax, frame, colour, linewidth=linewidth, zorder=3)
    elif model.dfn_traces is not None and len(model.dfn_traces):
        seg = model.dfn_traces.reshape(-1, 2, 2) * MM
        ax.add_collection(LineCollection(seg, colors=colour, linewidths=linewidth, zorder=3))


def crack_type_legend(ax_or_fig, *, loc="lower center", ncol=4, **kwargs):
    handles = [
        Line2D([], [], color=CRACK_COLOURS[t], lw=2.5, label=CRACK_TYPE_LABELS[t])
        for t in CRACK_TYPES
    ]
    return ax_or_fig.legend(handles=handles, loc=loc, ncol=ncol, frameon=False, **kwargs)


def default_window(
    geo: ScbGeometry, zoom: float | None
) -> tuple[tuple[float, float], tuple[float, float]]:
    """Viewing window [m]: the whole specimen (zoom None) or the ligament, |x| <= zoom R."""
    if zoom is None:
        return ((-1.05 * geo.radius, 1.05 * geo.radius), (-0.12 * geo.radius, 1.15 * geo.radius))
    return ((-zoom * geo.radius, zoom * geo.radius), (0.0, 1.02 * geo.radius))


def set_window(ax, window) -> None:
    (x0, x1), (y0, y1) = window
    ax.set_xlim(x0 * MM, x1 * MM)
    ax.set_ylim(y0 * MM, y1 * MM)


def grid_shape(n: int, ncols: int | None = None) -> tuple[int, int]:
    ncols = ncols or min(n, 5)
    return int(np.ceil(n / ncols)), ncols


def as_list(values, n: int, name: str) -> Sequence:
    if values is None:
        return [None] * n
    values = list(values)
    if len(values) != n:
        raise ValueError(f"{name}: expected {n} entries (one per run), got {len(values)}")
    return values
