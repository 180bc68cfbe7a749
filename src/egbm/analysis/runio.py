"""What the analysis reads: run directories (the readers of :mod:`egbm.formats.run`) and the
parts of model files it needs (through :mod:`egbm.formats.model`), plus the SCB geometry.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from egbm.formats.model import read_model_npz
from egbm.formats.run import load_run, read_cracks, read_history


@dataclass
class ModelInfo:
    """What the analysis reads from an ``egbm-model`` file (docs/model-format.md)."""

    path: Path | None
    meta: dict
    thickness: float
    particle_pos: np.ndarray
    particle_radius: np.ndarray
    particle_mineral: np.ndarray
    contact_i: np.ndarray
    contact_j: np.ndarray
    contact_model: np.ndarray
    dfn_weakened: np.ndarray
    dfn_traces: np.ndarray | None = None
    grain_edges: np.ndarray | None = None

    @property
    def geometry(self) -> dict:
        return dict(self.meta.get("geometry", {}))

    @property
    def kind(self) -> str | None:
        return self.meta.get("kind")

    @property
    def alpha_m(self) -> float | None:
        dfn = self.meta.get("dfn") or {}
        value = dfn.get("alpha_m") if isinstance(dfn, dict) else None
        return None if value is None else float(value)

    def contact_index(self) -> dict[tuple[int, int], int]:
        """Map (i, j) with i < j to the contact row."""
        lo = np.minimum(self.contact_i, self.contact_j)
        hi = np.maximum(self.contact_i, self.contact_j)
        return {(int(a), int(b)): n for n, (a, b) in enumerate(zip(lo, hi))}


MODEL_REQUIRED = (
    "format",
    "format_version",
    "thickness",
    "meta_json",
    "particle_pos",
    "particle_radius",
    "particle_mineral",
    "contact_i",
    "contact_j",
    "contact_model",
)


def load_model_info(path: str | Path) -> ModelInfo:
    """Read the fields of a model file that the analysis and figures use.

    Through the numpy-only format floor (:func:`egbm.formats.read_model_npz`, which checks the
    format tag and version as the DEM stage's reader does), so the analysis does not depend on
    the DEM package.
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: model file not found")
    data = read_model_npz(path, (*MODEL_REQUIRED, "dfn_weakened", "dfn_traces", "grain_edges"),
                          required=MODEL_REQUIRED)
    try:
        meta = json.loads(str(data["meta_json"]))
    except json.JSONDecodeError as exc:
        raise ValueError(f"{path}: meta_json is not valid JSON ({exc})") from exc
    n_contacts = data["contact_i"].shape[0]
    weakened = (
        data["dfn_weakened"].astype(bool)
        if "dfn_weakened" in data
        else np.zeros(n_contacts, dtype=bool)
    )
    return ModelInfo(
        path=path,
        meta=meta,
        thickness=float(data["thickness"]),
        particle_pos=np.asarray(data["particle_pos"], dtype=float),
        particle_radius=np.asarray(data["particle_radius"], dtype=float),
        particle_mineral=np.asarray(data["particle_mineral"]).astype(np.int8),
        contact_i=np.asarray(data["contact_i"]).astype(np.int64),
        contact_j=np.asarray(data["contact_j"]).astype(np.int64),
        contact_model=np.asarray(data["contact_model"]).astype(np.int8),
        dfn_weakened=weakened,
        dfn_traces=np.asarray(data["dfn_traces"], dtype=float)
        if "dfn_traces" in data
        else None,
        grain_edges=np.asarray(data["grain_edges"], dtype=float)
        if "grain_edges" in data
        else None,
    )


@dataclass(frozen=True)
class ScbGeometry:
    """SCB specimen geometry [m]: radius R, notch length a, support span s, thickness B."""

    radius: float
    notch: float
    span: float
    thickness: float

    @property
    def notch_tip(self) -> tuple[float, float]:
        return (0.0, self.notch)


def resolve_geometry(
    *,
    model: ModelInfo | None = None,
    summary: dict | None = None,
    radius: float | None = None,
    notch: float | None = None,
    span: float | None = None,
    thickness: float | None = None,
) -> ScbGeometry:
    """SCB geometry from explicit values, else the model's meta, else ``summary['geometry']``.

    Raises ValueError naming the missing quantity and where it was looked for.
    """
    sources = []
    if model is not None:
        sources.append((f"{model.path} meta_json.geometry", model.geometry))
    if summary and isinstance(summary.get("geometry"), dict):
        sources.append(("summary.json geometry", summary["geometry"]))

    def pick(value, key):
        if value is not None:
            return float(value)
        for _, geo in sources:
            if geo.get(key) is not None:
                return float(geo[key])
        where = ", ".join(name for name, _ in sources) or "no model or summary geometry given"
        raise ValueError(
            f"SCB geometry: {key} not found ({where}); pass --model or the geometry options"
        )

    if thickness is None:
        if model is not None:
            thickness = model.thickness
        elif summary and summary.get("thickness_m") is not None:
            thickness = float(summary["thickness_m"])
        else:
            raise ValueError("SCB geometry: thickness not found; pass --model or --thickness-m")
    return ScbGeometry(
        radius=pick(radius, "radius_m"),
        notch=pick(notch, "notch_length_m"),
        span=pick(span, "span_m"),
        thickness=float(thickness),
    )


#: the run-directory readers come from egbm.formats.run; the analysis's modules import them here
__all__ = ["ModelInfo", "ScbGeometry", "load_model_info", "load_run", "read_cracks",
           "read_history", "resolve_geometry"]
