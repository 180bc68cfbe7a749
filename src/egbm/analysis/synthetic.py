"""Small synthetic SCB models and run directories in the project's file formats.

They stand in for real DEM runs in tests and examples: a hexagonal packing of a small
semi-circular specimen with a notch, a few grains, a DFN flag on some quartz bonds, a load
record with a chosen peak, a crack log climbing from the notch tip and measurement circles.
Nothing here is physics; it only exercises the readers and the analysis.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd
from scipy.spatial import cKDTree

from egbm.io import atomic_path, write_csv, write_json


@dataclass
class SyntheticSpec:
    """Geometry [m] and outcome of a synthetic SCB run."""

    radius: float = 5e-3
    notch: float = 2.5e-3
    span: float = 6e-3
    particle_radius: float = 0.2e-3
    thickness: float = 1.0
    peak_load: float = 5.0e4
    crack_initiation_threshold: float = 0.6
    n_steps: int = 200
    relaxation_crack: bool = True
    support_mismatch: float = 0.0
    kind: str = "image"
    alpha_m: float = 0.8
    dfn: bool = True
    crack_offset: float = 0.0


def write_synthetic_model(
    path: str | Path, spec: SyntheticSpec, *, specimen: str = "SYN-1", seed: int = 0
) -> dict:
    """Write a small ``egbm-model`` file; returns its arrays (as written)."""
    rng = np.random.default_rng(seed)
    r = spec.particle_radius
    dx, dy = 2 * r, np.sqrt(3) * r
    pts = []
    for row, y in enumerate(np.arange(r, spec.radius, dy)):
        shift = r if row % 2 else 0.0
        for x in np.arange(-spec.radius + shift, spec.radius, dx):
            if np.hypot(x, y) <= spec.radius - r and not (abs(x) < 0.6 * r and y < spec.notch):
                pts.append((x, y))
    pos = np.asarray(pts)
    n = len(pos)
    seeds = rng.uniform([-spec.radius, 0], [spec.radius, spec.radius], size=(8, 2))
    grain = np.argmin(((pos[:, None, :] - seeds[None]) ** 2).sum(-1), axis=1).astype(np.int32)
    grain_mineral = np.array([1, 2, 1, 3, 1, 4, 2, 1], dtype=np.int8)
    mineral = grain_mineral[grain]
    pairs = cKDTree(pos).query_pairs(2.02 * r, output_type="ndarray")
    pairs = pairs[np.lexsort((pairs[:, 1], pairs[:, 0]))]
    ci, cj = pairs[:, 0].astype(np.int32), pairs[:, 1].astype(np.int32)
    model_code = np.where(grain[ci] == grain[cj], 1, 2).astype(np.int8)
    c = len(ci)
    weakened = (
        (model_code == 1) & (mineral[ci] == 1) & (rng.random(c) < 0.3)
        if spec.dfn
        else np.zeros(c, bool)
    )
    normal = pos[cj] - pos[ci]
    normal /= np.hypot(*normal.T)[:, None]
    meta = {
        "specimen": specimen,
        "kind": spec.kind,
        "geometry": {
            "radius_m": spec.radius,
            "notch_length_m": spec.notch,
            "notch_width_m": 1.2 * r,
            "span_m": spec.span,
        },
        "dfn": {"alpha_m": spec.alpha_m, "trace_count": 3 if spec.dfn else 0},
        "provenance": {"seed": seed},
    }
    arrays = dict(
        format=np.array("egbm-model"),
        format_version=np.array(1),
        thickness=np.array(spec.thickness),
        meta_json=np.array(json.dumps(meta)),
        particle_pos=pos,
        particle_radius=np.full(n, r),
        particle_density=np.full(n, 2650.0),
        particle_mineral=mineral,
        particle_grain=grain,
        contact_i=ci,
        contact_j=cj,
        contact_model=model_code,
        contact_kn=np.full(c, 1e9),
        contact_ks=np.full(c, 1e9),
        contact_mu=np.full(c, 1.2),
        pb_kn=np.full(c, 1e14),
        pb_ks=np.full(c, 1e14),
        pb_radius=np.full(c, r),
        pb_ten=np.full(c, 39.1e6),
        pb_coh=np.full(c, 39.1e6),
        pb_fa_deg=np.full(c, 30.0),
        pb_mcf=np.ones(c),
        sj_kn=np.full(c, 6e13),
        sj_ks=np.full(c, 8e13),
        sj_radius=np.full(c, r),
        sj_ten=np.full(c, 14e6),
        sj_coh=np.full(c, 13e6),
        sj_fa_deg=np.full(c, 30.0),
        sj_mu=np.full(c, 1.2),
        sj_normal=normal,
        pb_ten_intact=np.full(c, 39.1e6 / spec.alpha_m) * np.where(weakened, 1.0, spec.alpha_m),
        pb_coh_intact=np.full(c, 39.1e6 / spec.alpha_m) * np.where(weakened, 1.0, spec.alpha_m),
        dfn_weakened=weakened,
        mineral_emod=np.full(5, 5e10),
        mineral_kratio=np.ones(5),
        mineral_mu=np.full(5, 1.2),
        dfn_traces=np.array(
            [[-1e-3, 3e-3, 1e-3, 3.5e-3], [-2e-3, 1e-3, -1e-3, 2e-3], [1e-3, 4e-3, 2e-3, 4.2e-3]]
        ),
    )
    path = Path(path)
    with atomic_path(path, suffix=".npz") as tmp:
        with open(tmp, "wb") as fh:
            np.savez_compressed(fh, **arrays)
    return arrays


def write_synthetic_run(
    run_dir: str | Path, model: dict, spec: SyntheticSpec, *, specimen: str = "SYN-1", seed: int = 0
) -> dict:
    """Write a run directory for ``model`` (the dict from :func:`write_synthetic_model`).

    The load rises linearly to ``spec.peak_load`` at 60 % of the steps and falls after. Cracks
    break the contacts closest to the line x = ``crack_offset`` above the notch tip, bottom to top,
    the first at ``crack_initiation_threshold`` x P_max; with ``relaxation_crack`` one more break
    happens at step 1 (load about 0) far from the notch. Returns the frames written.
    """
    rng = np.random.default_rng(seed)
    run_dir = Path(run_dir)
    n = spec.n_steps
    steps = np.arange(n + 1)
    peak_step = int(0.6 * n)
    load = np.where(
        steps <= peak_step,
        spec.peak_load * steps / peak_step,
        spec.peak_load * np.maximum(0.0, 1 - 2.5 * (steps - peak_step) / n),
    )
    disp = steps * 1e-7
    support = load * (1 + spec.support_mismatch) / 2
    pos = model["particle_pos"]
    ci, cj = model["contact_i"], model["contact_j"]
    mid = 0.5 * (pos[ci] + pos[cj])
    # contacts near the crack line, above the tip
    band = (np.abs(mid[:, 0] - spec.crack_offset) < 1.1 * spec.particle_radius) & (
        mid[:, 1] > spec.notch
    )
    chosen = np.flatnonzero(band)
    chosen = chosen[np.argsort(mid[chosen, 1])]
    first = int(round(spec.crack_initiation_threshold * peak_step))
    crack_steps = np.linspace(first, n - 10, len(chosen)).astype(int)
    rows = []
    if spec.relaxation_crack:
        far = int(np.argmax(np.abs(mid[:, 0])))
        chosen = np.concatenate([[far], chosen])
        crack_steps = np.concatenate([[1], crack_steps])
    for k, s in zip(chosen, crack_steps):
        code = int(model["contact_model"][k])
        normal = pos[cj[k]] - pos[ci[k]]
        normal /= np.hypot(*normal)
        rows.append(
            {
                "step": int(s),
                "time_s": s * 1e-8,
                "x_m": mid[k, 0],
                "y_m": mid[k, 1],
                "nx": normal[0],
                "ny": normal[1],
                "size_m": 2 * spec.particle_radius,
                "kind": "intragranular" if code == 1 else "intergranular",
                "mode": "tensile" if rng.random() < 0.8 else "shear",
                "particle_i": int(ci[k]),
                "particle_j": int(cj[k]),
                "mineral_i": int(model["particle_mineral"][ci[k]]),
                "mineral_j": int(model["particle_mineral"][cj[k]]),
                "grain_i": int(model["particle_grain"][ci[k]]),
                "grain_j": int(model["particle_grain"][cj[k]]),
                "dfn_weakened": bool(model["dfn_weakened"][k]),
                "load_N": float(load[s]),
            }
        )
    cracks = pd.DataFrame(rows)
    broken = np.searchsorted(np.sort(crack_steps), steps, side="right")
    history = pd.DataFrame(
        {
            "step": steps,
            "time_s": steps * 1e-8,
            "disp_m": disp,
            "load_N": load,
            "support_left_N": support,
            "support_right_N": support,
            "broken": broken,
            "kinetic_J": 0.0,
            "strain_J": 0.0,
            "friction_J": 0.0,
            "damping_J": 0.0,
            "boundary_work_J": 0.0,
        }
    )
    layout = []
    circle_r = 0.625e-3
    columns = {
        "left_support": -spec.span / 2,
        "notch_left": -1.5 * circle_r * 2,
        "notch": 0.0,
        "notch_right": 1.5 * circle_r * 2,
        "right_support": spec.span / 2,
    }
    cid = 0
    for name, x in columns.items():
        y0 = spec.notch + circle_r if name.startswith("notch") else circle_r
        for y in np.arange(y0, np.sqrt(spec.radius**2 - x**2) - circle_r, 2 * circle_r):
            layout.append(
                {"id": cid, "column": name, "x_m": float(x), "y_m": float(y), "radius_m": circle_r}
            )
            cid += 1
    rec = []
    for s in steps[::10]:
        for c in layout:
            h = (c["y_m"] - spec.notch) / (spec.radius - spec.notch)
            near_tip = np.exp(-abs(c["x_m"]) / 1e-3) if c["column"].startswith("notch") else 0.2
            syy = load[s] / (2 * spec.radius * spec.thickness) * (3 * near_tip * (1 - h) - 2 * h)
            rec.append(
                {
                    "step": int(s),
                    "time_s": s * 1e-8,
                    "circle": c["id"],
                    "sxx_Pa": 0.5 * syy,
                    "syy_Pa": syy,
                    "sxy_Pa": 0.0,
                }
            )
    circles = pd.DataFrame(rec)
    run_dir.mkdir(parents=True, exist_ok=True)
    write_csv(run_dir / "history.csv", history)
    write_csv(run_dir / "cracks.csv", cracks)
    write_csv(run_dir / "circles.csv", circles)
    write_json(run_dir / "circles.json", layout)
    write_json(
        run_dir / "summary.json",
        {
            "experiment": "scb",
            "specimen": specimen,
            "particles": int(len(pos)),
            "contacts": int(len(ci)),
            "dt_s": 1e-8,
            "steps": n,
            "wall_s": 0.0,
            "particle_steps_per_s": 0.0,
            "peak_load_N": float(load.max()),
            "disp_at_peak_m": float(disp[peak_step]),
            "stop_reason": "post_peak",
            "quasi_static": {
                "load_N": float(load[peak_step]),
                "support_sum_N": float(2 * support[peak_step]),
                "rel_diff": abs(spec.support_mismatch),
            },
        },
    )
    np.savez_compressed(
        run_dir / "final_state.npz",
        particle_pos=pos,
        particle_rot=np.zeros(len(pos)),
        contact_state=np.zeros(len(ci), dtype=np.int8),
        contact_i=ci,
        contact_j=cj,
    )
    return {"history": history, "cracks": cracks, "circles": circles, "layout": layout}


def write_synthetic_case(
    directory: str | Path, *, specimen: str = "SYN-1", seed: int = 0, **spec_kwargs
) -> tuple[Path, Path]:
    """Write ``model.npz`` and ``run/`` under ``directory``; returns (run_dir, model_path)."""
    directory = Path(directory)
    spec = SyntheticSpec(**spec_kwargs)
    model_path = directory / "model.npz"
    model = write_synthetic_model(model_path, spec, specimen=specimen, seed=seed)
    run_dir = directory / "run"
    write_synthetic_run(run_dir, model, spec, specimen=specimen, seed=seed)
    return run_dir, model_path
