"""Checkpoint files of a DEM run: atomic, checksummed, with one previous generation kept.

:func:`write_checkpoint` writes ``Simulation.get_state()`` (plus any extra arrays the caller
adds, e.g. the driver's tables) to ``path`` through a temporary file and a rename, after
moving the existing checkpoint to ``path.prev``; a SHA-256 over every array is stored with
it. :func:`read_checkpoint` verifies that checksum; a truncated, corrupt or tampered file is
never used silently: the previous generation is tried, and if that fails too a
:class:`CheckpointError` names both files and why each was refused.
"""

from __future__ import annotations

import hashlib
import json
import logging
import os
import zipfile
from pathlib import Path

import numpy as np

from egbm.io import atomic_path

logger = logging.getLogger(__name__)

_CHECKSUM_KEY = "checkpoint_sha256"


class CheckpointError(ValueError):
    """No usable checkpoint: the message names the files tried and what was wrong."""


def _digest(state: dict) -> str:
    h = hashlib.sha256()
    for key in sorted(k for k in state if k != _CHECKSUM_KEY):
        arr = np.ascontiguousarray(np.asarray(state[key]))
        h.update(key.encode())
        h.update(str(arr.dtype).encode())
        h.update(str(arr.shape).encode())
        h.update(arr.tobytes())
    return h.hexdigest()


def previous_path(path: str | os.PathLike) -> Path:
    path = Path(path)
    return path.with_name(path.name + ".prev")


def encode_tables(tables: dict) -> np.ndarray:
    """A run's tables (history, crack and circle rows, ...) as the UTF-8 bytes of their JSON, a
    uint8 array (a numpy str would take 4 bytes a character; the circle rows make most of it)."""
    text = json.dumps(tables, default=lambda o: o.item() if hasattr(o, "item") else str(o))
    return np.frombuffer(text.encode(), np.uint8)


def decode_tables(stored) -> dict:
    """The tables of :func:`encode_tables` (or of a numpy str, as checkpoints stored them before
    2026-12-19)."""
    stored = np.asarray(stored)
    return json.loads(stored.tobytes().decode() if stored.dtype == np.uint8 else str(stored))


def write_checkpoint(path: str | os.PathLike, state: dict, *, compress: bool = False) -> Path:
    """Write ``state`` (dict of arrays) atomically to ``path``; the old file becomes
    ``path.prev``. ``compress``: zip-deflate the arrays (slower to write, smaller). Returns the
    path."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    payload = {k: np.asarray(v) for k, v in state.items()}
    payload[_CHECKSUM_KEY] = np.array(_digest(payload))
    with atomic_path(path, suffix=".npz") as tmp:
        with open(tmp, "wb") as fh:
            (np.savez_compressed if compress else np.savez)(fh, **payload)
        if path.exists():
            os.replace(path, previous_path(path))
    return path


def read_checkpoint_file(path: str | os.PathLike) -> dict:
    """The state in one checkpoint file (no fallback); CheckpointError if it is unreadable,
    has no checksum or a wrong one."""
    path = Path(path)
    try:
        with np.load(path, allow_pickle=False) as npz:
            state = {k: npz[k] for k in npz.files}
    except (OSError, ValueError, EOFError, zipfile.BadZipFile) as exc:
        raise CheckpointError(f"{path}: unreadable ({type(exc).__name__}: {exc})") from None
    if _CHECKSUM_KEY not in state:
        raise CheckpointError(f"{path}: no checksum (not written by egbm.dem.checkpoint)")
    if str(state[_CHECKSUM_KEY]) != _digest(state):
        raise CheckpointError(f"{path}: checksum mismatch (file corrupt)")
    del state[_CHECKSUM_KEY]
    return state


def read_checkpoint(path: str | os.PathLike) -> tuple[dict, Path]:
    """The newest valid checkpoint state and the file it came from.

    Tries ``path``, then ``path.prev`` (logging a warning when it falls back).

    Raises
    ------
    FileNotFoundError
        If neither file exists.
    CheckpointError
        If the files that exist are all unreadable or fail their checksum.
    """
    path = Path(path)
    errors = []
    for candidate in (path, previous_path(path)):
        if not candidate.exists():
            continue
        try:
            state = read_checkpoint_file(candidate)
        except CheckpointError as exc:
            errors.append(str(exc))
            logger.warning("checkpoint refused: %s", exc)
            continue
        if candidate != path:
            logger.warning("falling back to the previous checkpoint %s", candidate)
        return state, candidate
    if not errors:
        raise FileNotFoundError(f"no checkpoint at {path} or {previous_path(path)}")
    raise CheckpointError("no usable checkpoint: " + "; ".join(errors))
