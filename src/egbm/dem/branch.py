"""Branch a variant's run from its parent's run: skip the steps both would compute alike.

A model that differs from another only in strengths (the laws' ``strength_fields``: tensile
strength and cohesion of bonds and joints), each of them equal or larger, with the DFN flags
and the audit copies of the strengths before weakening free to differ on the same contacts,
follows the other model's trajectory bit for bit until one of the differing contacts breaks in
the weaker model: the strengths enter nothing but the break checks (and the static start's
first-break load, which stays the same when the contact that breaks first does not differ),
and a larger strength never breaks a contact sooner. The DFN-off variant of a model is such a
model: it restores the quartz bonds that the DFN weakened.

A run that may be a parent writes ``branch_state.npz`` (:data:`BRANCH_FILE`) into its run
directory: its state at the last record before the first break of a weakened contact
(:func:`weakened_contacts`), or at its end when none broke, with its tables up to that record,
its settings, a digest of its model's arrays that must match and the strengths that may
differ. A variant's run started with that file checks every condition above
(:func:`branch_check`); where they hold it continues from the parent's state as from its own
checkpoint, otherwise it runs from the start and says why. Either way its files are those of
a run from the start (tests/reliability/test_reliability_branch.py; docs/fidelity.md
measures it at paper resolution).
"""

from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path

import numpy as np

from egbm.dem import laws as law_registry
from egbm.dem.checkpoint import (
    decode_tables,
    encode_tables,
    read_checkpoint_file,
    write_checkpoint,
)

#: the parent's branch point, in its run directory
BRANCH_FILE = "branch_state.npz"
#: model keys that may differ between parent and child, on the contacts whose strengths do
FLAG_FIELDS = ("dfn_weakened",)
_PREFIX = "branch_model__"


def _strength_keys() -> dict[str, str | None]:
    keys: dict[str, str | None] = {}
    for law in law_registry.REGISTRY:
        keys.update(law.strength_fields)
    return keys


def _free_keys() -> set[str]:
    """Keys that may differ between a parent and its branched child."""
    strengths = _strength_keys()
    return set(strengths) | {a for a in strengths.values() if a} | set(FLAG_FIELDS)


def model_digest(model) -> str:
    """SHA-256 over every array of ``model`` that must be the same for a branch (all but the
    strengths, their audit copies and the DFN flags), its key names and its thickness."""
    free = _free_keys()
    h = hashlib.sha256()
    h.update(repr(float(model.thickness)).encode())
    for key, value in sorted(model.arrays().items()):
        if key in free:
            continue
        arr = np.ascontiguousarray(value)
        h.update(key.encode())
        h.update(str(arr.dtype).encode())
        h.update(repr(arr.shape).encode())
        h.update(arr.tobytes())
    return h.hexdigest()


def weakened_contacts(model) -> np.ndarray:
    """(C,) bool: contacts flagged DFN-weakened or with a strength below its audit copy from
    before the weakening (the contacts a DFN-off variant restores)."""
    arrays = model.arrays()
    mask = np.asarray(arrays.get("dfn_weakened", np.zeros(model.n_contacts, bool)), bool).copy()
    for key, intact in _strength_keys().items():
        if intact and key in arrays and intact in arrays:
            mask |= np.asarray(arrays[key]) < np.asarray(arrays[intact])
    return mask


def write_branch_state(path: str | os.PathLike, state: dict, tables: dict, *, model,
                       settings: dict, reason: str) -> Path:
    """Write the parent's branch point atomically (checksummed, as a checkpoint).

    ``state``: :meth:`egbm.dem.engine.Simulation.get_state` plus ``bdisp_total``; ``tables``:
    the history, crack and circle rows up to that state, its static start and jumps;
    ``settings``: the run's settings (a child must have the same); ``reason``: why here."""
    payload = dict(state, tables_json=encode_tables(tables))
    payload["branch_json"] = np.array(json.dumps({
        "settings": settings, "reason": reason, "model_digest": model_digest(model),
        "model": str(model.source)}, sort_keys=True, default=str))
    arrays = model.arrays()
    for key in sorted(_free_keys()):
        if key in arrays:
            payload[_PREFIX + key] = np.asarray(arrays[key])
    path = Path(path)
    path.unlink(missing_ok=True)  # no `.prev` copy: a branch point is rewritten whole or not at all
    return write_checkpoint(path, payload, compress=True)


def read_branch_state(path: str | os.PathLike) -> tuple[dict, dict, dict]:
    """(state, tables, branch info) of a branch file; CheckpointError/FileNotFoundError if it
    is missing or corrupt."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no branch state")
    state = read_checkpoint_file(path)
    if "branch_json" not in state:
        raise ValueError(f"{path}: not a branch state (no branch_json; a checkpoint?)")
    info = json.loads(str(state.pop("branch_json")))
    info["arrays"] = {k[len(_PREFIX):]: state.pop(k) for k in list(state) if k.startswith(_PREFIX)}
    return state, decode_tables(state["tables_json"]), info


def branch_check(info: dict, tables: dict, *, model, settings: dict) -> tuple[bool, str, int]:
    """Whether a run of ``model`` with ``settings`` may continue from the parent's branch
    point: (ok, reason, number of contacts whose strengths differ)."""
    # as the parent's file stores them (JSON): tuples as lists, other objects as strings
    ours = json.loads(json.dumps(settings, default=str))
    theirs = info["settings"]
    if ours != theirs:
        diff = sorted(k for k in set(theirs) | set(ours) if theirs.get(k) != ours.get(k))
        return False, f"the run settings differ ({', '.join(diff[:6])})", 0
    if model_digest(model) != info["model_digest"]:
        return False, ("the models differ in more than strengths and DFN flags (particles, "
                       "contacts, stiffnesses, friction or geometry)"), 0
    arrays = model.arrays()
    parent = info["arrays"]
    strengths = _strength_keys()
    if set(parent) != {k for k in _free_keys() if k in arrays}:
        return False, "the models carry different strength or flag keys", 0
    differ = np.zeros(model.n_contacts, bool)
    for key in strengths:
        if key not in arrays:
            continue
        ours, theirs = np.asarray(arrays[key], float), np.asarray(parent[key], float)
        if ours.shape != theirs.shape:
            return False, f"`{key}` has another shape than the parent's", 0
        changed = ~((ours == theirs) | (np.isnan(ours) & np.isnan(theirs)))
        if np.any(ours[changed] < theirs[changed]):
            n = int(np.count_nonzero(ours[changed] < theirs[changed]))
            return False, (f"{n} contact(s) have a lower `{key}` than the parent's: they may "
                           "break sooner"), 0
        differ |= changed
    for key in sorted(set(parent) - set(strengths)):
        if np.shape(arrays[key]) != np.shape(parent[key]):
            return False, f"`{key}` has another shape than the parent's", 0
        changed = np.asarray(arrays[key]) != np.asarray(parent[key])
        if np.any(changed & ~differ):
            return False, f"`{key}` differs on contacts whose strengths do not", 0
    pairs = {(int(i), int(j)) for i, j in zip(model.contact_i[differ], model.contact_j[differ])}

    def differs(i, j):
        return (int(i), int(j)) in pairs or (int(j), int(i)) in pairs

    static = tables.get("static_start") or {}
    if "error" in static:
        # whether a static start succeeds can depend on the first-break load, and so on the
        # strengths: the child might start statically where the parent could not
        return False, ("the parent's static start failed (" + str(static["error"])[:80]
                       + "...); the variant's may not"), int(differ.sum())
    first = static.get("first_break")
    if first and differs(first["particle_i"], first["particle_j"]):
        return False, ("the parent's static start is set by the first break of a contact whose "
                       "strength differs"), int(differ.sum())
    broken = [c for c in tables.get("cracks", []) if differs(c["particle_i"], c["particle_j"])]
    if broken:
        return False, (f"{len(broken)} contact(s) whose strengths differ broke before the branch "
                       "point"), int(differ.sum())
    return True, "", int(differ.sum())
