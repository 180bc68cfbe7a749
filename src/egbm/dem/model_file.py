"""Read and write model files (``egbm-model`` NPZ, docs/model-format.md).

:func:`save_model` validates every array and writes the archive atomically; :func:`load_model`
reads one back, fills the optional keys and refuses any other format version. Both raise
``ValueError`` naming the file and the offending key.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field, fields
from pathlib import Path

import numpy as np

from egbm.formats.model import (
    CORE_CONTACT_KEYS,
    EXTRA_KEYS,
    MINERAL_KEYS,
    MODEL_FORMAT,
    MODEL_FORMAT_VERSION,
    PARTICLE_KEYS,
    read_model_npz,
    write_model_npz,
)

FORMAT = MODEL_FORMAT
FORMAT_VERSION = MODEL_FORMAT_VERSION

MODEL_LINEAR = 0
MODEL_PBOND = 1
MODEL_SJOINT = 2

# The keys every model has (particles, contacts, minerals) belong to the format floor; the
# per-law contact keys (pb_*, sj_*, and those of any registered law) to the law registry,
# egbm.dem.laws.
_PARTICLE_KEYS = PARTICLE_KEYS
_CORE_CONTACT_KEYS = CORE_CONTACT_KEYS
_MINERAL_KEYS = MINERAL_KEYS
_EXTRA_KEYS = EXTRA_KEYS


def _law_keys() -> dict:
    """Model key -> (law, Field) of every registered law's contact keys."""
    from egbm.dem import laws

    return {key: (law, spec) for law in laws.REGISTRY for key, spec in law.fields.items()}


@dataclass
class Model:
    """A validated model: particle, contact and new-contact arrays (SI units), plus metadata.

    Array attributes are named and shaped exactly as the keys of docs/model-format.md
    (N particles, C contacts, 5 mineral codes). ``meta`` is the parsed ``meta_json``.
    """

    particle_pos: np.ndarray
    particle_radius: np.ndarray
    particle_density: np.ndarray
    particle_mineral: np.ndarray
    particle_grain: np.ndarray
    contact_i: np.ndarray
    contact_j: np.ndarray
    contact_model: np.ndarray
    contact_kn: np.ndarray
    contact_ks: np.ndarray
    contact_mu: np.ndarray
    dfn_weakened: np.ndarray
    mineral_emod: np.ndarray
    mineral_kratio: np.ndarray
    mineral_mu: np.ndarray
    dfn_traces: np.ndarray
    grain_edges: np.ndarray
    thickness: float = 1.0
    meta: dict = field(default_factory=dict)
    source: str = "<memory>"
    #: the contact laws' own keys (``pb_kn``, ``sj_normal``, ...), (C, ...) arrays; read them
    #: as attributes (``model.pb_kn``) or with :meth:`contact_field`
    law_fields: dict = field(default_factory=dict)

    def __getattr__(self, name):
        if name != "law_fields" and name in self.__dict__.get("law_fields", {}):
            return self.__dict__["law_fields"][name]
        raise AttributeError(f"{type(self).__name__} has no attribute or model key {name!r}")

    def __setattr__(self, name, value):
        law_fields = self.__dict__.get("law_fields")
        if law_fields is not None and name in law_fields:
            law_fields[name] = value
        else:
            object.__setattr__(self, name, value)

    def contact_field(self, key: str) -> np.ndarray:
        """The (C, ...) array of a contact key, core or law-owned."""
        return self.law_fields[key] if key in self.law_fields else getattr(self, key)

    @property
    def n_particles(self) -> int:
        return int(self.particle_radius.shape[0])

    @property
    def n_contacts(self) -> int:
        return int(self.contact_i.shape[0])

    def arrays(self) -> dict[str, np.ndarray]:
        """All array keys of the file format, as a dict."""
        out = {f.name: getattr(self, f.name) for f in fields(self)
               if f.name not in ("thickness", "meta", "source", "law_fields")}
        out.update(self.law_fields)
        return out

    def copy(self) -> Model:
        return _model_of(validate_arrays({k: v.copy() for k, v in self.arrays().items()}),
                         thickness=self.thickness, meta=json.loads(json.dumps(self.meta)),
                         source=self.source)


def _model_of(arrays: dict, **kw) -> Model:
    """A :class:`Model` from a complete dict of validated arrays."""
    core = {f.name for f in fields(Model)}
    return Model(**{k: v for k, v in arrays.items() if k in core},
                 law_fields={k: v for k, v in arrays.items() if k not in core}, **kw)


def _fail(where: str, msg: str) -> None:
    raise ValueError(f"{where}: {msg}")


def _coerce(where: str, key: str, value, dtype, trailing: tuple, rows: int | None) -> np.ndarray:
    arr = np.asarray(value)
    kind = np.dtype(dtype).kind
    ok_kinds = {"f": "biuf", "i": "biu", "u": "biu", "b": "biu"}[kind]
    if arr.dtype.kind not in ok_kinds and not (arr.dtype.kind == "f" and kind in "iu" and arr.size
                                               and np.all(arr == np.round(arr))):
        _fail(where, f"`{key}` has dtype {arr.dtype}, expected {np.dtype(dtype).name}")
    lead = rows if rows is not None else (arr.shape[0] if arr.ndim else None)
    expected = (lead,) + trailing
    if arr.ndim != len(expected) or arr.shape != expected:
        want = ", ".join(["N" if rows is None else str(rows)] + [str(t) for t in trailing])
        _fail(where, f"`{key}` has shape {arr.shape}, expected ({want},)")
    out = arr.astype(dtype, copy=True)
    if kind in "iu" and not np.array_equal(out, arr):
        _fail(where, f"`{key}` has values that do not fit {np.dtype(dtype).name}")
    return out


def _check_positive(where: str, key: str, arr: np.ndarray, mask=None, allow_inf=False) -> None:
    sel = arr if mask is None else arr[mask]
    bad = ~(sel > 0) | (~np.isfinite(sel) if not allow_inf else np.isnan(sel))
    if np.any(bad):
        idx = np.flatnonzero(bad)[0] if mask is None else np.flatnonzero(mask)[np.flatnonzero(bad)[0]]
        _fail(where, f"`{key}` must be > 0{'' if allow_inf else ' and finite'}; row {idx} is "
                     f"{arr[idx]!r} ({int(bad.sum())} bad rows)")


def validate_arrays(arrays: dict, *, where: str = "<model>") -> dict:
    """Check and normalise the arrays of a model; return a complete dict (optional keys filled).

    Raises ``ValueError`` naming ``where`` and the key for a missing, ill-shaped or
    out-of-range array.
    """
    a = dict(arrays)
    for key in ("particle_pos", "particle_radius", "particle_density", "particle_mineral",
                "contact_i", "contact_j", "contact_model", "contact_kn", "contact_ks", "contact_mu",
                "mineral_emod", "mineral_kratio", "mineral_mu"):
        if key not in a:
            _fail(where, f"missing key `{key}` (see docs/model-format.md)")
    out: dict = {}
    n = np.asarray(a["particle_radius"]).shape[0] if np.asarray(a["particle_radius"]).ndim else -1
    if n <= 0:
        _fail(where, "`particle_radius` must be a non-empty 1-D array")
    if "particle_grain" not in a:
        a["particle_grain"] = np.full(n, -1, np.int32)
    for key, (dt, tr) in _PARTICLE_KEYS.items():
        out[key] = _coerce(where, key, a[key], dt, tr, n)
    c = np.asarray(a["contact_i"]).shape[0] if np.asarray(a["contact_i"]).ndim else -1
    if c < 0:
        _fail(where, "`contact_i` must be a 1-D array")
    from egbm.dem import laws as law_registry

    model = np.asarray(a["contact_model"])
    used = {int(code) for code in np.unique(model)} if model.size else set()
    known = law_registry.codes()
    unknown = sorted(used - set(known))
    if unknown:
        listing = ", ".join(f"{code} ({name})" for code, name in sorted(known.items()))
        _fail(where, f"`contact_model` holds code(s) {unknown}; expected one of {listing}")
    law_keys = _law_keys()
    for key, (law, spec) in law_keys.items():
        if spec.default is None and law.code in used and key not in a:
            _fail(where, f"missing key `{key}`, needed because some contact_model is "
                         f"{law.code} ({law.name})")
    a.setdefault("dfn_weakened", np.zeros(c, bool))
    for key, (_law, spec) in law_keys.items():
        if key in a:
            continue
        if isinstance(spec.default, str):
            a[key] = np.asarray(a[spec.default])
        else:
            a[key] = np.full((c,) + spec.shape, 0.0 if spec.default is None else spec.default)
    for key, (dt, tr) in _CORE_CONTACT_KEYS.items():
        out[key] = _coerce(where, key, a[key], dt, tr, c)
    for key, (_law, spec) in law_keys.items():
        out[key] = _coerce(where, key, a[key], spec.dtype, spec.shape, c)
    for key, (dt, tr) in _MINERAL_KEYS.items():
        out[key] = _coerce(where, key, a[key], dt, tr, 5)
    for key, (dt, tr) in _EXTRA_KEYS.items():
        out[key] = _coerce(where, key, a.get(key, np.zeros((0, 4))), dt, tr, None)

    pos = out["particle_pos"]
    if not np.all(np.isfinite(pos)):
        _fail(where, f"`particle_pos` row {np.flatnonzero(~np.isfinite(pos).all(1))[0]} is not finite")
    _check_positive(where, "particle_radius", out["particle_radius"])
    _check_positive(where, "particle_density", out["particle_density"])
    if np.any((out["particle_mineral"] < 0) | (out["particle_mineral"] > 4)):
        _fail(where, "`particle_mineral` must be a code 0..4 (egbm.minerals)")
    ci, cj = out["contact_i"], out["contact_j"]
    if c:
        if np.any(ci < 0) or np.any(cj >= n):
            _fail(where, f"`contact_i`/`contact_j` must index particles 0..{n - 1}")
        bad = np.flatnonzero(ci >= cj)
        if bad.size:
            _fail(where, f"`contact_i` < `contact_j` is required; row {bad[0]} has "
                         f"{ci[bad[0]]}, {cj[bad[0]]}")
        keys = ci.astype(np.int64) * n + cj
        if np.unique(keys).size != c:
            _fail(where, "`contact_i`, `contact_j` hold a duplicate pair")
    m = out["contact_model"]
    lin = np.zeros(c, bool)
    for law in law_registry.REGISTRY:
        lin |= (m == law.code) & law.linear_part
    _check_positive(where, "contact_kn", out["contact_kn"], lin)
    _check_positive(where, "contact_ks", out["contact_ks"], lin)
    if np.any(out["contact_mu"][lin] < 0) or not np.all(np.isfinite(out["contact_mu"][lin])):
        _fail(where, "`contact_mu` must be finite and >= 0")
    for key, (law, spec) in law_keys.items():
        _check_field(where, key, spec.check, out[key], m == law.code, pos, ci, cj)
    _check_positive(where, "mineral_emod", out["mineral_emod"][1:])
    _check_positive(where, "mineral_kratio", out["mineral_kratio"][1:])
    if np.any(out["mineral_mu"] < 0):
        _fail(where, "`mineral_mu` must be >= 0")
    return out


def _check_field(where, key, check, arr, mask, pos, ci, cj) -> None:
    """Apply a law field's value rule (:class:`egbm.dem.laws.Field` ``check``) to its rows."""
    if check is None or not np.any(mask):
        return
    if check == "positive":
        _check_positive(where, key, arr, mask)
    elif check == "positive_or_inf":
        _check_positive(where, key, arr, mask, allow_inf=True)
    elif check == "angle":
        sel = arr[mask]
        if np.any(~np.isfinite(sel) | (sel < 0) | (sel >= 90)):
            _fail(where, f"`{key}` must lie in [0, 90) degrees")
    elif check == "fraction":
        if np.any(arr[mask] < 0) or np.any(arr[mask] > 1):
            _fail(where, f"`{key}` must lie in [0, 1]")
    elif check == "nonnegative":
        if np.any(arr[mask] < 0):
            _fail(where, f"`{key}` must be >= 0")
    elif check == "unit_normal":
        nrm = arr[mask]
        rows = np.flatnonzero(mask)
        bad = np.flatnonzero(np.abs(np.hypot(nrm[:, 0], nrm[:, 1]) - 1.0) > 1e-6)
        if bad.size:
            _fail(where, f"`{key}` must be unit vectors; contact {rows[bad[0]]} is "
                         f"{nrm[bad[0]].tolist()}")
        branch = pos[cj[mask]] - pos[ci[mask]]
        bad = np.flatnonzero(np.einsum("ij,ij->i", branch, nrm) < 0)
        if bad.size:
            _fail(where, f"`{key}` must satisfy n.(x_j - x_i) > 0; contact {rows[bad[0]]} "
                         "does not")
    else:
        raise ValueError(f"unknown field check {check!r} of model key {key!r}")


def _meta_of(where: str, value) -> dict:
    if value is None:
        return {}
    if isinstance(value, dict):
        return value
    try:
        meta = json.loads(str(np.asarray(value).item() if isinstance(value, np.ndarray) else value))
    except json.JSONDecodeError as exc:
        raise ValueError(f"{where}: `meta_json` is not valid JSON ({exc})") from None
    if not isinstance(meta, dict):
        _fail(where, "`meta_json` must be a JSON object")
    return meta


def model_from_arrays(arrays: dict, *, where: str = "<model>") -> Model:
    """Build a validated :class:`Model` from a dict of arrays (file keys); header keys optional."""
    arrays = dict(arrays)
    thickness = float(np.asarray(arrays.pop("thickness", 1.0)))
    if not (thickness > 0 and np.isfinite(thickness)):
        _fail(where, f"`thickness` must be > 0 and finite, got {thickness}")
    meta = _meta_of(where, arrays.pop("meta_json", arrays.pop("meta", None)))
    arrays.pop("format", None)
    arrays.pop("format_version", None)
    unknown = set(arrays) - set(_PARTICLE_KEYS) - set(_CORE_CONTACT_KEYS) - set(_law_keys()) \
        - set(_MINERAL_KEYS) - set(_EXTRA_KEYS)
    if unknown:
        _fail(where, f"unknown keys {sorted(unknown)} (see docs/model-format.md)")
    return _model_of(validate_arrays(arrays, where=where), thickness=thickness, meta=meta,
                     source=where)


def save_model(path: str | os.PathLike, **arrays) -> Path:
    """Validate and write a model file atomically (compressed NPZ).

    Parameters
    ----------
    path : path-like
        Target ``.npz`` file.
    **arrays
        The keys of docs/model-format.md (SI units). ``thickness`` [m] defaults to 1.0;
        ``meta_json`` may be a JSON string or a dict (passed as ``meta_json`` or ``meta``);
        optional keys are filled (zeros for the unused law, ``pb_*_intact`` = current strengths).

    Returns
    -------
    Path of the written file.

    Raises
    ------
    ValueError
        Naming the file and the key, for a missing, ill-shaped or out-of-range array.
    """
    path = Path(path)
    model = model_from_arrays(arrays, where=str(path))
    return write_model(path, model)


def write_model(path: str | os.PathLike, model: Model) -> Path:
    """Write an already validated :class:`Model` atomically (``egbm.formats.write_model_npz``)."""
    return write_model_npz(path, model.arrays(), meta=model.meta, thickness=model.thickness)


def load_model(path: str | os.PathLike) -> Model:
    """Read and validate a model file.

    Raises
    ------
    FileNotFoundError
        If ``path`` does not exist.
    ValueError
        If the file is not an ``egbm-model`` NPZ of version 1 (the message names the file, the
        version found and the version expected), or a key is missing, ill-shaped or out of range.
    """
    path = Path(path)
    data = read_model_npz(path)
    model = model_from_arrays(data, where=str(path))
    check_initial_overlaps(model.particle_pos, model.particle_radius, where=str(path))
    return model


#: largest initial overlap r_i + r_j - d of two particles, as a fraction of the smaller radius,
#: that a model file may hold (docs/model-format.md). Built packings stay below 1e-4 (measured
#: 2026-12-18 on the reliability tests' packing: 1.7e-5); the engine stops a run at 0.5.
MAX_INITIAL_OVERLAP = 0.1


def near_pairs(pos: np.ndarray, cutoff: float) -> tuple[np.ndarray, np.ndarray]:
    """Index pairs (i, j), i != j, each once, that include every pair of points closer than
    ``cutoff`` [m] (and some farther ones: the candidates of a grid of ``cutoff`` cells).

    A plain numpy cell grid: a run, a calibrated model or a variant loads a model without
    needing scipy.spatial otherwise, whose import (about 0.3 s) cost more than this search
    (8 ms for 13,585 particles, measured 2026-12-24).
    """
    pos = np.asarray(pos, dtype=float)
    if not (cutoff > 0 and np.isfinite(cutoff)) or not np.isfinite(pos).all():
        raise ValueError(f"near_pairs needs finite positions and a cutoff > 0, got {cutoff}")
    if len(pos) < 2:
        return np.empty(0, np.intp), np.empty(0, np.intp)
    extent = (pos.max(axis=0) - pos.min(axis=0)) / cutoff + 3.0
    if extent[0] * extent[1] > 2.0**60:
        # a grid too fine to index (a point far away from the rest)
        from scipy.spatial import cKDTree

        pairs = cKDTree(pos).query_pairs(cutoff, output_type="ndarray")
        return pairs[:, 0], pairs[:, 1]
    cell = np.floor((pos - pos.min(axis=0)) / cutoff).astype(np.int64)
    rows = int(cell[:, 1].max()) + 3  # a margin row so that neighbour keys never wrap
    key = (cell[:, 0] + 1) * rows + (cell[:, 1] + 1)
    order = np.argsort(key, kind="stable")
    sorted_key = key[order]
    firsts, lasts = [], []
    # the cell itself (later points only) and four of its eight neighbours: each pair once
    for dx, dy in ((0, 0), (1, -1), (1, 0), (1, 1), (0, 1)):
        target = sorted_key + dx * rows + dy
        lo = np.searchsorted(sorted_key, target, side="left")
        hi = np.searchsorted(sorted_key, target, side="right")
        if dx == 0 and dy == 0:
            lo = np.arange(len(order)) + 1
        count = np.maximum(hi - lo, 0)
        first = np.repeat(np.arange(len(order)), count)
        start = np.repeat(lo - np.cumsum(count) + count, count)
        firsts.append(order[first])
        lasts.append(order[start + np.arange(int(count.sum()))])
    return np.concatenate(firsts), np.concatenate(lasts)


def check_initial_overlaps(pos: np.ndarray, radius: np.ndarray, *, where: str = "<model>",
                           limit: float = MAX_INITIAL_OVERLAP) -> None:
    """Refuse particles that overlap by more than ``limit`` x the smaller radius.

    Two particles at one position, or one lying inside another, would blow up at the first
    steps of a run with a misleading diagnosis; this names them before anything runs.

    Parameters
    ----------
    pos : (N, 2) ndarray
        Particle centres [m].
    radius : (N,) ndarray
        Particle radii [m].
    """
    if len(radius) < 2:
        return
    i, j = near_pairs(pos, 2.0 * float(radius.max()))
    if not i.size:
        return
    dist = np.hypot(pos[j, 0] - pos[i, 0], pos[j, 1] - pos[i, 1])
    ratio = (radius[i] + radius[j] - dist) / np.minimum(radius[i], radius[j])
    bad = np.flatnonzero(ratio > limit)
    if not bad.size:
        return
    k = bad[np.argmax(ratio[bad])]
    a, b = sorted((int(i[k]), int(j[k])))
    if dist[k] == 0:
        what = f"lie at the same position ({pos[a, 0]:.6g}, {pos[a, 1]:.6g}) m"
    elif dist[k] + min(radius[a], radius[b]) <= max(radius[a], radius[b]):
        what = f"lie one inside the other (centres {dist[k]:.4g} m apart)"
    else:
        what = f"are {dist[k]:.4g} m apart"
    _fail(where, f"particles {a} and {b} {what}: overlap {radius[a] + radius[b] - dist[k]:.4g} m "
                 f"= {ratio[k]:.3g} x the smaller radius ({bad.size} "
                 f"pair{'s' if bad.size != 1 else ''} over the bound); "
                 f"expected an initial overlap of at most {limit:g} x the smaller radius "
                 "(docs/model-format.md)")
