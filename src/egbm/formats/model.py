"""The ``egbm-model`` NPZ at the level of its arrays (docs/model-format.md), numpy only.

:func:`write_model_npz` writes a model atomically (format tag, version, thickness, meta and the
core arrays cast to the format's dtypes); :func:`read_model_npz` opens a file, checks its format
tag and version and returns its arrays. The DEM stage validates a model further when it loads
one (``egbm.dem.model_file.load_model``: every key of the registered contact laws, value
rules); the specimen stage writes, the analysis and figures read through this module only.
"""

from __future__ import annotations

import json
import os
from collections.abc import Mapping
from pathlib import Path

import numpy as np

from egbm.io import _json_default, atomic_path

MODEL_FORMAT = "egbm-model"
MODEL_FORMAT_VERSION = 1

# key -> (dtype, trailing shape) of the keys every model has, whatever its contact laws: rows
# are particles (N), contacts (C), mineral codes (5) or free (traces). The contact laws' own
# keys (pb_*, sj_*, ...) belong to the DEM's law registry.
PARTICLE_KEYS = {
    "particle_pos": (np.float64, (2,)),
    "particle_radius": (np.float64, ()),
    "particle_density": (np.float64, ()),
    "particle_mineral": (np.int8, ()),
    "particle_grain": (np.int32, ()),
}
CORE_CONTACT_KEYS = {
    "contact_i": (np.int32, ()),
    "contact_j": (np.int32, ()),
    "contact_model": (np.int8, ()),
    "contact_kn": (np.float64, ()),
    "contact_ks": (np.float64, ()),
    "contact_mu": (np.float64, ()),
    "dfn_weakened": (np.bool_, ()),
}
MINERAL_KEYS = {
    "mineral_emod": (np.float64, ()),
    "mineral_kratio": (np.float64, ()),
    "mineral_mu": (np.float64, ()),
}
EXTRA_KEYS = {"dfn_traces": (np.float64, (4,)), "grain_edges": (np.float64, (4,))}
HEADER_KEYS = ("format", "format_version", "thickness", "meta_json")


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


def _core_array(where, key: str, value, dtype, trailing: tuple, rows: int | None) -> np.ndarray:
    arr = np.asarray(value)
    if arr.dtype.kind not in "biuf":
        _fail(where, f"`{key}` has dtype {arr.dtype}, expected {np.dtype(dtype).name}")
    expected_ndim = 1 + len(trailing)
    if arr.ndim != expected_ndim or arr.shape[1:] != trailing or (rows is not None
                                                                    and arr.shape[0] != rows):
        want = tuple(["N" if rows is None else rows, *trailing])
        _fail(where, f"`{key}` has shape {arr.shape}, expected {want}".replace("'", ""))
    out = arr.astype(dtype)
    if out.dtype.kind in "iub" and arr.dtype.kind == "f" and not np.array_equal(out, arr):
        _fail(where, f"`{key}` has values that do not fit {np.dtype(dtype).name}")
    return out


def write_model_npz(path: str | os.PathLike, arrays: Mapping, *, meta: Mapping | str | None = None,
                    thickness: float | None = None) -> Path:
    """Write a model file atomically (compressed NPZ, docs/model-format.md).

    Parameters
    ----------
    path : path-like
        Target ``.npz``; written to a temporary file beside it and renamed.
    arrays : mapping
        The model keys. Those every model has (particles, contacts, minerals; ``particle_grain``,
        ``dfn_weakened``, ``dfn_traces`` and ``grain_edges`` optional) are checked for shape and
        cast to the format's dtypes; the contact laws' keys are written as given (the DEM stage
        checks them against its law registry when it loads the file). ``thickness`` [m],
        ``meta_json``/``meta``, ``format`` and ``format_version`` keys in ``arrays`` are header
        values: the explicit arguments win.
    meta : mapping or JSON string, optional
        The model's metadata (``meta_json``), written with sorted keys.
    thickness : float, optional
        Out-of-plane thickness [m]; default ``arrays["thickness"]`` or 1.0.

    Raises
    ------
    ValueError
        Naming the file and the key, for a missing core key or an ill-shaped array.
    """
    path = Path(path)
    data = dict(arrays)
    header_meta = data.pop("meta_json", data.pop("meta", None))
    meta = header_meta if meta is None else meta
    if isinstance(meta, (str, np.ndarray)):
        meta = json.loads(str(np.asarray(meta).item() if isinstance(meta, np.ndarray) else meta))
    meta = {} if meta is None else dict(meta)
    header_thickness = data.pop("thickness", None)
    thickness = float(np.asarray(thickness if thickness is not None else
                                 (header_thickness if header_thickness is not None else 1.0)))
    if not (thickness > 0 and np.isfinite(thickness)):
        _fail(path, f"`thickness` must be > 0 and finite, got {thickness}")
    data.pop("format", None)
    data.pop("format_version", None)
    for key in ("particle_pos", "particle_radius", "particle_density", "particle_mineral",
                "contact_i", "contact_j", "contact_model", "contact_kn", "contact_ks",
                "contact_mu", "mineral_emod", "mineral_kratio", "mineral_mu"):
        if key not in data:
            _fail(path, f"missing key `{key}` (see docs/model-format.md)")
    n = int(np.asarray(data["particle_radius"]).shape[0]) if np.ndim(data["particle_radius"]) else 0
    c = int(np.asarray(data["contact_i"]).shape[0]) if np.ndim(data["contact_i"]) else -1
    if n <= 0:
        _fail(path, "`particle_radius` must be a non-empty 1-D array")
    if c < 0:
        _fail(path, "`contact_i` must be a 1-D array")
    data.setdefault("particle_grain", np.full(n, -1, np.int32))
    data.setdefault("dfn_weakened", np.zeros(c, bool))
    payload: dict[str, np.ndarray] = {}
    for table, rows in ((PARTICLE_KEYS, n), (CORE_CONTACT_KEYS, c), (MINERAL_KEYS, 5),
                        (EXTRA_KEYS, None)):
        for key, (dtype, trailing) in table.items():
            value = data.pop(key, np.zeros((0,) + trailing))
            payload[key] = _core_array(path, key, value, dtype, trailing, rows)
    ci, cj = payload["contact_i"], payload["contact_j"]
    if c and (ci.min() < 0 or max(ci.max(), cj.max()) >= n or cj.min() < 0):
        _fail(path, f"`contact_i`/`contact_j` must index particles 0..{n - 1}")
    for key, value in data.items():
        arr = np.asarray(value)
        if arr.dtype.kind not in "biuf" or arr.ndim == 0 or arr.shape[0] != c:
            _fail(path, f"contact-law key `{key}` must be a numeric ({c}, ...) array, got "
                        f"dtype {arr.dtype} shape {arr.shape}")
        payload[key] = arr
    payload["format"] = np.array(MODEL_FORMAT)
    payload["format_version"] = np.array(MODEL_FORMAT_VERSION, dtype=np.int64)
    payload["thickness"] = np.array(thickness)
    payload["meta_json"] = np.array(json.dumps(meta, sort_keys=True, default=_json_default))
    with atomic_path(path, suffix=".npz") as tmp:
        with open(tmp, "wb") as fh:
            np.savez_compressed(fh, **payload)
    return path


def read_model(path: str | os.PathLike) -> tuple[dict, dict]:
    """The arrays (``thickness`` [m] among them) and the parsed meta of a model file, as
    written; optional keys the file lacks stay absent (the DEM stage fills them on load)."""
    data = read_model_npz(path)
    try:
        meta = json.loads(str(data.pop("meta_json"))) if "meta_json" in data else {}
    except json.JSONDecodeError as exc:
        raise ValueError(f"{path}: `meta_json` is not valid JSON ({exc})") from None
    if not isinstance(meta, dict):
        _fail(path, "`meta_json` must be a JSON object")
    data.pop("format", None)
    data.pop("format_version", None)
    data["thickness"] = np.array(float(np.asarray(data.get("thickness", 1.0))))
    return data, meta
