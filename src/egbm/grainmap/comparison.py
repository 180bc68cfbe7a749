"""The VGBM comparison table: K_IC and intergranular share per VGBM beside the EGBMs' mean."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np


def vgbm_comparison(runs_table, builds: list, *, grain_sizes_from: str):
    """One row per VGBM (DFN-on run) and one for the mean of the EGBMs.

    Parameters
    ----------
    runs_table : path
        ``results/tables/scb_runs.csv`` (columns specimen, kind, variant, k_ic_Pa_sqrt_m, inter_share, n_cracks); rows
        without a variant are the DFN-on runs.
    builds : list of paths
        The VGBMs' ``build.json`` (meta with ``voronoi.cell_size_check`` and ``inputs.grain_size_stats``).
    grain_sizes_from : str
        Where the VGBMs' grain sizes came from (thinsections | photos), written into every row.

    Returns
    -------
    pandas.DataFrame with K_IC in MPa m^0.5 and the input median De per mineral in mm.
    """
    import pandas as pd

    runs = pd.read_csv(runs_table)
    need = {"specimen", "kind", "variant", "k_ic_Pa_sqrt_m", "inter_share"}
    missing = need - set(runs.columns)
    if missing:
        raise ValueError(f"{runs_table}: missing columns {sorted(missing)}; expected the scb_runs table")
    main = runs[runs["variant"].isna()]  # the DFN-on models carry no variant (alpha and DFN-off ones do)
    rows = []
    for path in builds:
        meta = json.loads(Path(path).read_text())
        name = meta.get("specimen", Path(path).parent.name)
        run = main[main["specimen"] == name]
        check = meta.get("voronoi", {}).get("cell_size_check", {})
        sizes = meta.get("inputs", {}).get("grain_size_stats", {})
        row = {"specimen": name, "grain_sizes_from": grain_sizes_from,
               "k_ic_MPa_sqrt_m": float(run["k_ic_Pa_sqrt_m"].iloc[0]) / 1e6 if len(run) else math.nan,
               "inter_share": float(run["inter_share"].iloc[0]) if len(run) else math.nan,
               "n_cracks": float(run["n_cracks"].iloc[0]) if len(run) and "n_cracks" in run else math.nan,
               "n_grains": meta.get("voronoi", {}).get("n_grains"),
               "cell_size_check_passed": check.get("passed")}
        for mineral, law in sizes.items():
            row[f"median_de_mm_{mineral}"] = 1e3 * math.exp(float(law["mu"]))
            row[f"ln_sigma_{mineral}"] = float(law["sigma"])
        rows.append(row)
    egbm = main[main["kind"] == "image"]
    if len(egbm):
        rows.append({"specimen": f"EGBM mean ({len(egbm)})", "grain_sizes_from": "photo (image-based)",
                     "k_ic_MPa_sqrt_m": float(np.mean(egbm["k_ic_Pa_sqrt_m"])) / 1e6,
                     "inter_share": float(np.mean(egbm["inter_share"])),
                     "n_cracks": float(np.mean(egbm["n_cracks"])) if "n_cracks" in egbm else math.nan})
    return pd.DataFrame(rows)
