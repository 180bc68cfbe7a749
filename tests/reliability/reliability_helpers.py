"""Small models and checks shared by the reliability tests (a unique module name, so that it
cannot shadow another test folder's helpers).

Every model here is a reduced SCB (R = 12.5 mm, a/R = 0.5, s/2R = 0.6) with radii of 0.4 to
1 mm: about 100 to 250 particles, built in about a second and run for a few thousand steps in
well under a second.
"""

from __future__ import annotations

import contextlib
import functools
import hashlib
import io
import json
import math
import os
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
CONFIG = ROOT / "config" / "config.yaml"
SHARED_DATA = ROOT.parent / "shared" / "data"

RADIUS = 12.5e-3        # SCB radius R [m]
NOTCH = 6.25e-3         # notch length a [m] (a/R = 0.5)
NOTCH_WIDTH = 1.5e-3    # slot width [m]
SPAN = 15e-3            # support span s [m] (s/2R = 0.6)
ROLLER = 1.0e-3         # roller radius [m]
PIXEL = 1e-4            # grain-raster pixel [m]

ENV = dict(os.environ, NUMBA_CACHE_DIR=str(ROOT / ".numba_cache"), MPLBACKEND="Agg",
           NUMBA_NUM_THREADS="1", EGBM_THREADS="1", PYTHONHASHSEED="0")


def egbm(argv: list[str]) -> tuple[int, str, str]:
    """Run ``egbm ARGV`` in-process through :func:`egbm.cli.main`; (exit code, stdout, stderr)."""
    from egbm.cli import main

    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = main([str(a) for a in argv])
    return code, out.getvalue(), err.getvalue()


def egbm_command() -> list[str]:
    """The argv prefix that starts ``egbm`` in a fresh interpreter of this venv."""
    return [sys.executable, "-m", "egbm.cli"]


def snapshot(folder: Path) -> dict[str, str]:
    """{relative path: sha256} of every file under ``folder`` (hidden ones included)."""
    folder = Path(folder)
    if not folder.exists():
        return {}
    return {str(p.relative_to(folder)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(folder.rglob("*")) if p.is_file()}


@functools.cache
def packing(r_min: float = 0.5e-3, ratio: float = 2.0, seed: int = 3):
    """A carved reduced-SCB packing (cached per argument set; callers must not modify it)."""
    from egbm.specimen import make_packing

    return make_packing(r_min=r_min, r_max=r_min * ratio, radius=RADIUS, notch_length=NOTCH,
                        notch_width=NOTCH_WIDTH, seed=seed)


def grain_raster(mineral_of_cell, *, cell_px: int = 40, notch_boundary: bool = False):
    """A photo-sized grain raster of square grains whose minerals come from ``mineral_of_cell``.

    The photo is 40 x 30 mm (400 x 300 px); the specimen window is centred at (20, 20) mm, so
    model (x, y) maps to photo (20 mm + x, 20 mm - y). ``mineral_of_cell(ix, iy)`` gives the
    mineral code of cell (column ix, row iy). With ``notch_boundary`` the cells are shifted so
    that a vertical grain boundary runs along the notch axis x = 0 and a horizontal one through
    the notch tip y = a: the tip lies exactly on a grain corner.

    Returns ``(grains dict, boundary segments (S, 4) in photo metres, centre_m)``.
    """
    h, w = 300, 400
    # with notch_boundary the flat edge moves down by half a pixel so that the tip (a = 62.5 px
    # above it) falls on a pixel edge
    centre = (0.020, 0.02005 if notch_boundary else 0.020)
    ox = int(round(centre[0] / PIXEL)) % cell_px if notch_boundary else 0
    oy = int(round((centre[1] - NOTCH) / PIXEL)) % cell_px if notch_boundary else 0
    cols = (np.arange(w) - ox) // cell_px
    rows = (np.arange(h) - oy) // cell_px
    gx, gy = np.meshgrid(cols, rows)
    grains = ((gx - gx.min()) + 100 * (gy - gy.min())).astype(np.int32) + 1
    labels = np.vectorize(mineral_of_cell)(gx, gy).astype(np.uint8)
    xs = [c for c in range(1, w) if cols[c] != cols[c - 1]]
    ys = [r for r in range(1, h) if rows[r] != rows[r - 1]]
    segs = [[x * PIXEL, 0.0, x * PIXEL, h * PIXEL] for x in xs]
    segs += [[0.0, y * PIXEL, w * PIXEL, y * PIXEL] for y in ys]
    return {"grains": grains, "labels": labels, "pixel_size_m": PIXEL}, np.asarray(segs), centre


def mixed_mineral(ix, iy):
    return (1, 2, 1, 3, 4, 1, 2)[(ix + 2 * iy) % 7]


def stats_dict(p21_per_mm: float = 1.2) -> dict:
    """Thin-section statistics (stats.json content) with a quartz DFN of P21 ``p21_per_mm``."""
    return {"minerals": {"quartz": {
        "p21_per_mm": p21_per_mm,
        "length": {"lognormal": {"mu": float(np.log(0.8e-3)), "sigma": 0.5}},
        "orientation": {"normal": {"mu_deg": 96.37, "sigma_deg": 41.87}}}}}


GRAIN_SIZES = {n: {"mu": float(np.log(3e-3)), "sigma": 0.3}
               for n in ("quartz", "kfeldspar", "plagioclase", "biotite")}
COMPOSITION = {"quartz": 60.0, "kfeldspar": 20.0, "plagioclase": 15.0, "biotite": 5.0}


def vgbm_model(pk=None, *, params=None, composition=None, dfn=None, seed: int = 1):
    """A validated in-memory VGBM :class:`egbm.dem.model_file.Model` on ``pk``."""
    from egbm.specimen import build_vgbm_arrays, table_a1

    arrays, meta = build_vgbm_arrays(
        packing=pk if pk is not None else packing(), composition=composition or COMPOSITION,
        grain_size_stats=GRAIN_SIZES, params=params or table_a1(),
        dfn_stats=stats_dict(), dfn=dfn or {"enabled": True, "alpha_m": 0.8, "minerals": ["quartz"]},
        seed=seed, tolerance_pct=8.0, span=SPAN)
    return to_model(arrays, meta)


def egbm_model(raster, *, pk=None, params=None, dfn=None, seed: int = 1):
    """A validated in-memory EGBM on ``pk`` from ``raster = grain_raster(...)``."""
    from egbm.specimen import build_egbm_arrays, table_a1

    grains, segs, centre = raster
    arrays, meta = build_egbm_arrays(
        packing=pk if pk is not None else packing(), grains_npz=grains, boundaries=segs,
        centre_m=centre, rotation_deg=0.0, params=params or table_a1(), dfn_stats=stats_dict(),
        dfn=dfn or {"enabled": True, "alpha_m": 0.8, "minerals": ["quartz"]}, seed=seed,
        span=SPAN)
    return to_model(arrays, meta)


def to_model(arrays: dict, meta: dict):
    from egbm.dem.model_file import model_from_arrays

    return model_from_arrays(dict(arrays, meta_json=json.dumps(meta, default=_plain)),
                             where="<reliability model>")


def _plain(obj):
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    return str(obj)


def scb(model, *, steps: int = 3000, rate: float = 0.2, record_every: int = 100, **kw):
    """A short SCB run through the experiments API (single thread); returns the RunResult."""
    from egbm.cli import set_threads
    from egbm.dem.driver import run_simulation
    from egbm.experiments import get_experiment

    set_threads(1)
    experiment = get_experiment("scb", rate=rate, roller_radius=ROLLER, max_disp=1.0,
                                stop_fraction=0.7)
    return run_simulation(model, experiment, max_steps=steps, record_every=record_every,
                          circles=False, **kw)


def assert_physical(result, model, *, escape_radii: float = 3.0, energy_slack: float = 0.05):
    """The run stayed finite, stable and physically sensible.

    - every history number is finite;
    - no energy is created: kinetic + strain <= boundary work (the only source) x
      (1 + ``energy_slack``), and the dissipated terms are >= 0;
    - the kinetic energy at the end is below the total boundary work (no run-away);
    - no particle left the specimen's bounding box [-R, R] x [0, R] by more than
      ``escape_radii`` largest radii.
    """
    hist = result.history
    numeric = hist.select_dtypes("number").to_numpy(float)
    assert np.all(np.isfinite(numeric)), "non-finite numbers in the history"
    work = hist["boundary_work_J"].to_numpy()
    stored = hist["kinetic_J"].to_numpy() + hist["strain_J"].to_numpy()
    tiny = 1e-12 + 1e-9 * max(float(np.abs(work).max()), float(stored.max()))
    assert np.all(stored <= work * (1 + energy_slack) + tiny), \
        f"energy created: max (E_k + E_s - W) = {float(np.max(stored - work)):.3g} J"
    for col in ("friction_J", "damping_J", "bond_break_J", "kinetic_J", "strain_J"):
        assert hist[col].min() >= -tiny, f"{col} negative: {hist[col].min()}"
    assert hist["kinetic_J"].iloc[-1] <= max(work.max(), 0.0) + tiny
    pos = result.simulation.pos
    assert np.all(np.isfinite(pos))
    margin = escape_radii * float(model.particle_radius.max())
    r = float(model.meta["geometry"]["radius_m"])
    assert pos[:, 0].min() >= -r - margin and pos[:, 0].max() <= r + margin
    assert pos[:, 1].min() >= -margin and pos[:, 1].max() <= r + margin
    assert math.isfinite(result.summary["peak_load_N"])
