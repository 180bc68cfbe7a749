"""Reading run directories (docs/run-format.md) and the parts of model files the analysis needs.

Every reader checks the columns it uses and names the file and the missing field, so a run
written by an older or different engine fails loudly instead of giving wrong numbers.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from egbm.formats.model import read_model_npz

HISTORY_COLUMNS = ("step", "disp_m", "load_N")
SCB_SUPPORT_COLUMNS = ("support_left_N", "support_right_N")
CRACK_COLUMNS = (
    "step",
    "x_m",
    "y_m",
    "nx",
    "ny",
    "size_m",
    "kind",
    "mode",
    "particle_i",
    "particle_j",
    "mineral_i",
    "mineral_j",
)
CIRCLE_COLUMNS = ("step", "circle", "sxx_Pa", "syy_Pa", "sxy_Pa")
CIRCLE_LAYOUT_KEYS = ("id", "column", "x_m", "y_m", "radius_m")
KINDS = ("intragranular", "intergranular")
MODES = ("tensile", "shear")


def _read_csv(path: Path, required: tuple[str, ...]) -> pd.DataFrame:
    if not path.is_file():
        raise FileNotFoundError(f"{path}: file not found")
    try:
        frame = pd.read_csv(path)
    except pd.errors.EmptyDataError:
        frame = pd.DataFrame(columns=list(required))
    missing = [c for c in required if c not in frame.columns]
    if missing:
        raise ValueError(f"{path}: missing column(s) {missing}; expected at least {list(required)}")
    return frame


def read_history(path: str | Path) -> pd.DataFrame:
    """Read ``history.csv``; rows sorted by step. Raises ValueError naming the file and column."""
    path = Path(path)
    frame = _read_csv(path, HISTORY_COLUMNS)
    if frame.empty:
        raise ValueError(f"{path}: no rows; a run records at least one history row")
    for col in frame.columns:
        if col in HISTORY_COLUMNS or col.endswith("_N") or col.endswith("_m"):
            if not pd.api.types.is_numeric_dtype(frame[col]):
                raise ValueError(f"{path}: column {col!r} must be numeric")
    return frame.sort_values("step", kind="stable").reset_index(drop=True)


def read_cracks(path: str | Path) -> pd.DataFrame:
    """Read ``cracks.csv`` (may have no rows); check ``kind`` and ``mode`` values."""
    path = Path(path)
    frame = _read_csv(path, CRACK_COLUMNS)
    bad_kind = sorted(set(frame["kind"].astype(str)) - set(KINDS)) if len(frame) else []
    if bad_kind:
        raise ValueError(f"{path}: column 'kind' has {bad_kind}; expected one of {list(KINDS)}")
    bad_mode = sorted(set(frame["mode"].astype(str)) - set(MODES)) if len(frame) else []
    if bad_mode:
        raise ValueError(f"{path}: column 'mode' has {bad_mode}; expected one of {list(MODES)}")
    if "dfn_weakened" in frame.columns:
        frame["dfn_weakened"] = frame["dfn_weakened"].map(_as_bool).astype(bool)
    else:
        frame["dfn_weakened"] = False
    if "load_N" not in frame.columns:
        frame["load_N"] = np.nan
    return frame.sort_values("step", kind="stable").reset_index(drop=True)


def _as_bool(value) -> bool:
    if isinstance(value, str):
        low = value.strip().lower()
        if low in ("true", "1", "yes"):
            return True
        if low in ("false", "0", "no", ""):
            return False
        raise ValueError(f"cracks.csv: dfn_weakened value {value!r} is not a boolean")
    return bool(value)


def read_circles(csv_path: str | Path, json_path: str | Path) -> tuple[pd.DataFrame, pd.DataFrame]:
    """Read ``circles.csv`` (long format) and ``circles.json`` (layout); check ids agree."""
    csv_path, json_path = Path(csv_path), Path(json_path)
    records = _read_csv(csv_path, CIRCLE_COLUMNS)
    if not json_path.is_file():
        raise FileNotFoundError(f"{json_path}: file not found")
    layout_raw = json.loads(json_path.read_text())
    if isinstance(layout_raw, dict) and "circles" in layout_raw:
        layout_raw = layout_raw["circles"]
    if not isinstance(layout_raw, list):
        raise ValueError(
            f"{json_path}: expected a list of circles {{id, column, x_m, y_m, radius_m}}"
        )
    for n, item in enumerate(layout_raw):
        missing = [k for k in CIRCLE_LAYOUT_KEYS if k not in item]
        if missing:
            raise ValueError(f"{json_path}: circle #{n} lacks {missing}")
    layout = pd.DataFrame(layout_raw, columns=list(CIRCLE_LAYOUT_KEYS))
    unknown = sorted(set(records["circle"]) - set(layout["id"]))
    if unknown:
        raise ValueError(f"{csv_path}: circle id(s) {unknown[:5]} are not in {json_path}")
    return records, layout


@dataclass
class Run:
    """One run directory's contents (see docs/run-format.md)."""

    path: Path
    history: pd.DataFrame
    cracks: pd.DataFrame
    summary: dict
    circles: pd.DataFrame | None = None
    circle_layout: pd.DataFrame | None = None
    extra: dict = field(default_factory=dict)

    @property
    def specimen(self) -> str:
        return str(self.summary.get("specimen", self.path.name))


def load_run(run_dir: str | Path, *, circles: bool = True) -> Run:
    """Load a run directory. ``circles`` files are optional (None when absent)."""
    run_dir = Path(run_dir)
    if not run_dir.is_dir():
        raise FileNotFoundError(f"{run_dir}: run directory not found")
    summary_path = run_dir / "summary.json"
    summary = json.loads(summary_path.read_text()) if summary_path.is_file() else {}
    if not isinstance(summary, dict):
        raise ValueError(f"{summary_path}: expected a JSON object")
    history = read_history(run_dir / "history.csv")
    cracks = read_cracks(run_dir / "cracks.csv")
    records = layout = None
    if circles and (run_dir / "circles.csv").is_file() and (run_dir / "circles.json").is_file():
        records, layout = read_circles(run_dir / "circles.csv", run_dir / "circles.json")
    return Run(
        path=run_dir,
        history=history,
        cracks=cracks,
        summary=summary,
        circles=records,
        circle_layout=layout,
    )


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
