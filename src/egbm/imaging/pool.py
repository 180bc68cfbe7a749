"""Grain-size statistics pooled over several photographs (the input of the Voronoi GBMs, App. A3)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from egbm.imaging.grains import size_statistics
from egbm.io import provenance, write_json
from egbm.tables import read_table


def pool_grain_sizes(*, grain_tables: list[str | Path], out: str | Path) -> dict:
    """Fit per-mineral equivalent-diameter distributions to the grains of all photographs.

    Parameters
    ----------
    grain_tables : list of path-like
        ``grains.csv`` files written by :func:`egbm.imaging.segment_photo` (columns ``mineral``,
        ``equivalent_diameter_m``).
    out : path-like
        JSON to write: ``minerals.<name>.lognormal.mu`` / ``.sigma`` (ln metres), counts, means.

    Returns
    -------
    dict
        The JSON content.
    """
    frames = []
    for path in grain_tables:
        path = Path(path)
        if not path.is_file():
            raise FileNotFoundError(f"{path}: grain table not found")
        frame = read_table(path, what="grain table (grains.csv of egbm segment)")
        missing = {"mineral", "equivalent_diameter_m"} - set(frame.columns)
        if missing:
            raise ValueError(f"{path}: missing column(s) {sorted(missing)}; expected a grains.csv of egbm segment")
        frames.append(frame[["mineral", "equivalent_diameter_m"]])
    if not frames:
        raise ValueError("pool_grain_sizes: no grain tables given")
    table = pd.concat(frames, ignore_index=True)
    stats = size_statistics({"mineral": table["mineral"].to_numpy(np.uint8),
                             "equivalent_diameter_m": table["equivalent_diameter_m"].to_numpy(float)})
    minerals = {}
    for name, entry in stats.items():
        if name == "all":
            continue
        block = {"n_grains": entry["n_grains"], "mean_m": entry.get("mean_m")}
        fit = entry.get("fits", {}).get("lognormal")
        if fit:
            block["lognormal"] = {"mu": fit["mu_ln_m"], "sigma": fit["sigma_ln"]}
        minerals[name] = block
    data = {"minerals": minerals, "sources": [str(p) for p in grain_tables],
            "provenance": provenance()}
    write_json(out, data)
    return data
