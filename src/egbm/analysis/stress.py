"""Measurement-circle stresses along the columns (paper Figure 16)."""

from __future__ import annotations

import numpy as np
import pandas as pd


def circle_stress_profiles(
    circles: pd.DataFrame,
    layout: pd.DataFrame,
    history: pd.DataFrame,
    *,
    load_fractions=(0.25, 0.5, 0.75, 1.0),
) -> pd.DataFrame:
    """y-stress of every measurement circle at selected pre-peak load levels.

    For a load fraction f the level is the first history step at which the load reaches
    f x P_max (f = 1 is the peak itself); the circle record nearest to that step is used.

    Parameters
    ----------
    circles : DataFrame
        ``circles.csv`` rows (``step``, ``circle``, ``syy_Pa`` ...).
    layout : DataFrame
        ``circles.json`` as a table (``id``, ``column``, ``x_m``, ``y_m``, ``radius_m``).
    history : DataFrame
        ``history.csv`` rows.
    load_fractions : sequence of float
        Fractions of P_max in (0, 1].

    Returns
    -------
    DataFrame
        Columns ``load_fraction``, ``level_step``, ``record_step``, ``load_N``, ``circle``, ``column``,
        ``x_m``, ``y_m``, ``syy_Pa``, ``sxx_Pa``, ``sxy_Pa``; sorted by level, column, y.
    """
    fractions = [float(f) for f in load_fractions]
    if any(not 0 < f <= 1 for f in fractions):
        raise ValueError(f"load_fractions must lie in (0, 1], got {fractions}")
    load = history["load_N"].to_numpy(float)
    steps = history["step"].to_numpy()
    peak_row = int(np.argmax(load))
    peak = load[peak_row]
    record_steps = np.unique(circles["step"].to_numpy())
    if record_steps.size == 0:
        raise ValueError("circles.csv has no records")
    frames = []
    for f in fractions:
        reached = np.flatnonzero(load[: peak_row + 1] >= f * peak)
        row = int(reached[0]) if reached.size else peak_row
        level_step = steps[row]
        record = record_steps[int(np.argmin(np.abs(record_steps - level_step)))]
        snap = circles[circles["step"] == record].merge(
            layout, left_on="circle", right_on="id", how="left"
        )
        snap = snap.assign(
            load_fraction=f,
            level_step=int(level_step),
            record_step=int(record),
            load_N=float(load[row]),
        )
        frames.append(snap)
    out = pd.concat(frames, ignore_index=True)
    cols = [
        "load_fraction",
        "level_step",
        "record_step",
        "load_N",
        "circle",
        "column",
        "x_m",
        "y_m",
        "syy_Pa",
        "sxx_Pa",
        "sxy_Pa",
    ]
    return (
        out[cols]
        .sort_values(["load_fraction", "column", "y_m"], kind="stable")
        .reset_index(drop=True)
    )
