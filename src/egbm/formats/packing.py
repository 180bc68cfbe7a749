"""The ``egbm-packing`` NPZ: a relaxed packing of disks before it is made a specimen
(particle centres and radii [m], touching pairs, the specimen geometry), numpy only."""

from __future__ import annotations

import json
import os
from collections.abc import Mapping
from pathlib import Path

import numpy as np

from egbm.io import atomic_path

PACKING_FORMAT = "egbm-packing"
PACKING_VERSION = 1
PACKING_ARRAYS = ("particle_pos", "particle_radius", "contact_i", "contact_j")


def write_packing_npz(path: str | os.PathLike, *, particle_pos, particle_radius, contact_i,
                      contact_j, geometry: Mapping, meta: Mapping) -> Path:
    """Write a packing atomically: positions (N, 2) [m], radii (N,) [m], the touching pairs
    (int32) and the geometry and meta as JSON."""
    path = Path(path)
    with atomic_path(path, suffix=".npz") as tmp:
        with open(tmp, "wb") as fh:
            np.savez_compressed(
                fh, format=np.array(PACKING_FORMAT), format_version=np.array(PACKING_VERSION),
                particle_pos=np.asarray(particle_pos), particle_radius=np.asarray(particle_radius),
                contact_i=np.asarray(contact_i).astype(np.int32),
                contact_j=np.asarray(contact_j).astype(np.int32),
                geometry_json=np.array(json.dumps(dict(geometry))),
                meta_json=np.array(json.dumps(dict(meta))))
    return path


def read_packing_npz(path: str | os.PathLike) -> dict:
    """The arrays (positions and radii float64, pairs int32), ``geometry`` and ``meta`` of a
    packing file. Refuses a missing file, another format or version, or a missing array with
    a message naming the file."""
    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"{path}: packing file not found")
    try:
        with np.load(path, allow_pickle=False) as z:
            fmt = str(z["format"]) if "format" in z else "<none>"
            ver = int(z["format_version"]) if "format_version" in z else -1
            if fmt != PACKING_FORMAT or ver != PACKING_VERSION:
                raise ValueError(f"{path}: format {fmt!r} version {ver}; expected "
                                 f"{PACKING_FORMAT!r} version {PACKING_VERSION}")
            for key in (*PACKING_ARRAYS, "geometry_json", "meta_json"):
                if key not in z:
                    raise ValueError(f"{path}: missing array {key!r}")
            out = {"particle_pos": z["particle_pos"].astype(float),
                   "particle_radius": z["particle_radius"].astype(float),
                   "contact_i": z["contact_i"].astype(np.int32),
                   "contact_j": z["contact_j"].astype(np.int32),
                   "geometry": json.loads(str(z["geometry_json"])),
                   "meta": json.loads(str(z["meta_json"]))}
    except OSError as exc:
        raise ValueError(f"{path}: not a readable NPZ packing file ({exc})") from None
    pos, radius = out["particle_pos"], out["particle_radius"]
    if pos.ndim != 2 or pos.shape[1:] != (2,) or radius.shape != (pos.shape[0],):
        raise ValueError(f"{path}: particle_pos {pos.shape} and particle_radius {radius.shape} "
                         "must be (N, 2) and (N,)")
    return out
