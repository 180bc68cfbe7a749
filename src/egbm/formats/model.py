"""The ``egbm-model`` NPZ at the level of its arrays (docs/model-format.md), numpy only.

:func:`read_model_npz` opens a file, checks its format tag and version and returns its arrays;
the DEM stage validates them further (``egbm.dem.model_file.load_model``: every key of the
registered contact laws, value rules), the analysis and figures read what they need directly.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

MODEL_FORMAT = "egbm-model"
MODEL_FORMAT_VERSION = 1


def _fail(where, msg: str):
    raise ValueError(f"{where}: {msg}")


def read_model_npz(path: str | os.PathLike, keys=None, *, required=()) -> dict:
    """The arrays of a model file (all, or ``keys`` where present), after checking that it is
    an ``egbm-model`` NPZ of the version this egbm reads and holds ``required``.

    Raises FileNotFoundError for a missing file and ValueError naming the file for an
    unreadable NPZ, a wrong format tag or version, or a missing required key.
    """
    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"model file {path} does not exist")
    try:
        with np.load(path, allow_pickle=False) as npz:
            names = npz.files
            wanted = names if keys is None else [k for k in keys if k in names]
            data = {k: npz[k] for k in set(wanted) | {"format", "format_version"} & set(names)}
    except (OSError, ValueError) as exc:
        raise ValueError(f"{path}: not a readable NPZ model file ({exc})") from None
    fmt = str(data["format"].item()) if "format" in data else "<missing>"
    if fmt != MODEL_FORMAT:
        _fail(path, f"format is {fmt!r}, expected {MODEL_FORMAT!r}")
    if "format_version" not in data:
        _fail(path, f"missing `format_version` (this reader reads version {MODEL_FORMAT_VERSION})")
    version = int(np.asarray(data["format_version"]))
    if version != MODEL_FORMAT_VERSION:
        _fail(path, f"format_version is {version}, but this egbm reads version "
                    f"{MODEL_FORMAT_VERSION}; rewrite the file with a matching egbm")
    missing = [k for k in required if k not in names]
    if missing:
        _fail(path, f"model file lacks {missing}")
    if keys is not None:
        data = {k: v for k, v in data.items() if k in wanted}
    return data


def particle_count(path: str | os.PathLike) -> int:
    """Number of particles of a model or packing NPZ (reads only its radius array)."""
    with np.load(path, allow_pickle=False) as npz:
        for key in ("particle_radius", "radius"):
            if key in npz.files:
                return int(npz[key].shape[0])
    raise ValueError(f"{path}: no 'particle_radius' (or 'radius') array; not an egbm model or "
                     "packing file")
