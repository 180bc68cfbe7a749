"""Specimen-build benchmark: genesis at the paper's radii and one EGBM/VGBM build from a packing.

Measures and prints (never asserts):

- genesis time and particle count for R in [0.09, 0.18] mm on the D = 50 mm SCB (paper: 20,265
  particles), with the genesis diagnostics (porosity, stress, floaters);
- the build time of one image-based model (grain lookup, smooth joints with fabric normals,
  DFN at a quartz P21 of 1.2 /mm) and of one Voronoi model, from that packing.

The fabric is a synthetic Voronoi photo (0.05 mm pixels, about 1.5 mm grains) with its exact
boundary segments, so the benchmark needs no other stage's output.

Usage::

    .venv/bin/python benchmarks/specimen_build.py [--r-min-mm 0.09] [--packing PATH] [--out CSV]
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
from scipy.spatial import Voronoi, cKDTree

os.environ.setdefault("NUMBA_CACHE_DIR", str(Path(__file__).resolve().parents[1] / ".numba_cache"))

from egbm.specimen import build_egbm_arrays, build_vgbm_arrays, load_packing, make_packing, table_a1  # noqa: E402

PIXEL = 0.05e-3
STATS = {"minerals": {"quartz": {"p21_per_mm": 1.2, "length": {"lognormal": {"mu": float(np.log(0.4e-3)), "sigma": 0.6}},
                                 "orientation": {"normal": {"mu_deg": 96.37, "sigma_deg": 41.87}}}}}


def synthetic_fabric(seed: int = 0, width_px: int = 1400, height_px: int = 1200, grain_mm: float = 1.5):
    """Voronoi grain raster (ids, minerals) and its ridge segments in pixel coordinates."""
    rng = np.random.default_rng(seed)
    n = int(width_px * height_px * PIXEL**2 / (grain_mm * 1e-3) ** 2)
    seeds = rng.uniform([0, 0], [width_px, height_px], (n, 2))
    cc, rr = np.meshgrid(np.arange(width_px) + 0.5, np.arange(height_px) + 0.5)
    _, gid = cKDTree(seeds).query(np.column_stack([cc.ravel(), rr.ravel()]))
    grains = gid.reshape(height_px, width_px).astype(np.int32)
    mineral_of = rng.choice([1, 2, 3, 4], size=n, p=[0.45, 0.27, 0.19, 0.09]).astype(np.uint8)
    vor = Voronoi(seeds)
    segs = [np.r_[vor.vertices[a], vor.vertices[b]] for a, b in vor.ridge_vertices if a >= 0 and b >= 0]
    return {"grains": grains, "labels": mineral_of[grains], "pixel_size_m": PIXEL}, np.asarray(segs)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--r-min-mm", type=float, default=0.09)
    ap.add_argument("--packing", default=None, help="reuse a packing NPZ instead of running genesis")
    ap.add_argument("--save-packing", default=None, help="write the genesis packing here")
    ap.add_argument("--out", default="results/benchmarks/specimen_build.csv")
    args = ap.parse_args(argv)
    rows = []
    if args.packing:
        pk = load_packing(args.packing)
        print(f"packing {args.packing}: {pk.n_particles} particles (genesis {pk.meta['genesis_seconds']:.1f} s)")
    else:
        r_min = args.r_min_mm * 1e-3
        t = time.perf_counter()
        pk = make_packing(args.save_packing, r_min=r_min, r_max=2 * r_min, radius=25e-3, notch_length=12.5e-3,
                          notch_width=0.6e-3 if args.r_min_mm <= 0.1 else 4 * r_min, seed=11)
        dt = time.perf_counter() - t
        m = pk.meta
        print(f"genesis R in [{args.r_min_mm}, {2 * args.r_min_mm}] mm: {pk.n_particles} particles "
              f"(paper 20,265; {100 * (pk.n_particles / 20265 - 1):+.1f} %), {m['n_contacts']} contacts, "
              f"{dt:.1f} s; specimen porosity {m['specimen_porosity']:.4f}, stress {m['isotropic_stress_pa'] / 1e3:.1f} kPa, "
              f"floaters {100 * m['floater_fraction_before_carving']:.2f} %, deleted rattlers {m['deleted_rattlers']}, "
              f"FIRE steps {m['fire_steps']}")
        rows.append({"step": "genesis", "r_min_mm": args.r_min_mm, "n_particles": pk.n_particles, "seconds": dt,
                     "specimen_porosity": m["specimen_porosity"], "stress_pa": m["isotropic_stress_pa"]})
    grains, segs = synthetic_fabric()
    t = time.perf_counter()
    arrays, meta = build_egbm_arrays(packing=pk, grains_npz=grains, boundaries=segs * PIXEL, centre_m=(35e-3, 45e-3),
                                     rotation_deg=15.0, params=table_a1(), dfn_stats=STATS,
                                     dfn={"enabled": True, "alpha_m": 0.8}, seed=1)
    dt = time.perf_counter() - t
    c, d = meta["counts"], meta["dfn"]["per_mineral"]["quartz"]
    print(f"EGBM build: {dt:.2f} s ({c['n_parallel_bonds']} PB, {c['n_smooth_joints']} SJ, {c['n_grains']} grains, "
          f"P21 {d['achieved_p21_per_m'] / 1e3:.3f}/mm of {d['target_p21_per_m'] / 1e3:.3f}, "
          f"{meta['dfn']['n_weakened']} bonds weakened)")
    rows.append({"step": "egbm_build", "n_particles": pk.n_particles, "seconds": dt})
    sizes = {n: {"mu": float(np.log(1.5e-3)), "sigma": 0.35} for n in ("quartz", "kfeldspar", "plagioclase", "biotite")}
    t = time.perf_counter()
    _, vmeta = build_vgbm_arrays(packing=pk, composition={"quartz": 64.75, "kfeldspar": 18.17, "plagioclase": 11.54,
                                                          "biotite": 5.54},
                                 grain_size_stats=sizes, params=table_a1(), dfn_stats=STATS, dfn={"enabled": True}, seed=2)
    dt = time.perf_counter() - t
    print(f"VGBM build: {dt:.2f} s ({vmeta['voronoi']['n_grains']} grains, composition "
          f"{ {k: round(v, 2) for k, v in vmeta['voronoi']['achieved_pct'].items()} })")
    rows.append({"step": "vgbm_build", "n_particles": pk.n_particles, "seconds": dt})
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    pd.DataFrame(rows).to_csv(out, index=False)
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
