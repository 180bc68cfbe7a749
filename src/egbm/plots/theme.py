"""The one look of every egbm figure: a seaborn theme with the project's font sizes.

Kept apart from :mod:`egbm.plots.style` (which draws specimens and cracks) so that the figure
modules of every stage can apply it with only matplotlib imported. The theme is seaborn's
``ticks`` style, ``paper`` context and ``colorblind`` palette; what seaborn sets for it (its
rc parameters, the colour codes it remaps and the colour map it registers) is kept in
``theme_seaborn.json`` for the installed seaborn version: most figures use nothing else of
seaborn, whose import takes 1.5 s alone and about 0.5 s of a movie job (2.6-2.9 s against
3.1-3.2 s, 2026-12-20; the movie and all 12 study figures byte-identical). A different seaborn
version applies the theme through seaborn itself; tests/plots/test_plots_theme.py checks that
the kept copy is what seaborn sets.
"""

from __future__ import annotations

import functools
import json
from importlib import metadata
from pathlib import Path

import matplotlib
import numpy as np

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
#: seaborn's settings of the theme, as :func:`seaborn_theme` records them
THEME_FILE = Path(__file__).with_name("theme_seaborn.json")
_THEME = {"context": "paper", "style": "ticks", "palette": "colorblind", "font": "sans-serif"}


def seaborn_theme() -> dict:
    """What ``seaborn.set_theme`` sets for the project's theme, in the order it sets it: the
    context's and the style's rc parameters, the palette's colour cycle and the colour codes
    ("b", "g", ...) it remaps (seaborn 0.13: set_context, set_style with the font family,
    set_palette with color_codes)."""
    import seaborn as sns
    from seaborn import palettes

    colours = [tuple(float(v) for v in c) for c in sns.color_palette(_THEME["palette"])]
    saved = dict(matplotlib.colors.colorConverter.colors)
    try:
        palettes.set_color_codes(_THEME["palette"])
        codes = {code: tuple(float(v) for v in matplotlib.colors.colorConverter.colors[code])
                 for code in "bgrmyck"}
    finally:
        matplotlib.colors.colorConverter.colors.clear()
        matplotlib.colors.colorConverter.colors.update(saved)
    style = dict(sns.axes_style(_THEME["style"], rc={"font.family": _THEME["font"]}))
    # the style's default colour map is one that importing seaborn registers ("rocket")
    cmap = matplotlib.colormaps[style["image.cmap"]]
    lut = [tuple(float(v) for v in c) for c in cmap(np.arange(cmap.N))[:, :3]]
    return {"seaborn": sns.__version__,
            "context": dict(sns.plotting_context(_THEME["context"])),
            "style": style, "cycle": colours, "color_codes": codes,
            "cmap": {"name": style["image.cmap"], "colors": lut}}


def write_seaborn_theme(path=THEME_FILE) -> Path:
    """Record :func:`seaborn_theme` in ``path`` (JSON)."""
    from egbm.io import write_text

    write_text(path, json.dumps(seaborn_theme(), indent=1, sort_keys=True) + "\n")
    return Path(path)


@functools.cache
def _kept_theme() -> dict | None:
    """The kept theme where it was recorded with the installed seaborn, else None (read once
    per process; every figure applies the theme)."""
    try:
        kept = json.loads(THEME_FILE.read_text())
        installed = metadata.version("seaborn")
    except (OSError, ValueError, metadata.PackageNotFoundError):
        return None
    return kept if kept.get("seaborn") == installed else None


def use_theme() -> None:
    """Set the seaborn ``ticks`` theme (colour-blind palette) with the sizes of :data:`RC`.

    Idempotent; the figure functions call it before drawing, so a figure looks the same
    whichever command draws it.
    """
    kept = _kept_theme()
    if kept is None:
        import seaborn as sns

        sns.set_theme(context=_THEME["context"], style=_THEME["style"],
                      palette=_THEME["palette"], font=_THEME["font"], rc=RC)
        return
    params = matplotlib.rcParams
    params.update(kept["context"])
    params.update(kept["style"])
    params["axes.prop_cycle"] = matplotlib.cycler("color", [tuple(c) for c in kept["cycle"]])
    for code, rgb in kept["color_codes"].items():
        matplotlib.colors.colorConverter.colors[code] = tuple(rgb)
    name = kept["cmap"]["name"]
    if name not in matplotlib.colormaps:
        matplotlib.colormaps.register(matplotlib.colors.ListedColormap(
            [tuple(c) for c in kept["cmap"]["colors"]], name=name))
    params.update(RC)
