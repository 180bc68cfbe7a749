"""Run a subset of the fidelity study of docs/fidelity.md outside the workflow, one run at a time.

``python benchmarks/fidelity/run_study.py [--knobs stop_fraction,dt_safety,...]`` builds (or
reuses) EGBM-1 and VGBM-1 from the workflow's imaging/thin-section outputs at each particle size
under results/fidelity/, runs every setting on one numba thread with the base setting of
config/config.yaml, and prints the table. The study itself is `snakemake -c2 fidelity`, which
writes results/tables/fidelity.csv and results/figures/fidelity_pareto.png. Measures, never
asserts.
"""

from __future__ import annotations

import argparse
import logging
import os
import sys

import pandas as pd

from egbm.config import load_config
from egbm.experiments.fidelity import (
    DEFAULT_KNOBS,
    SpecimenSpec,
    base_from_config,
    fixed_from_config,
    run_study,
)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--knobs", help="comma-separated knob names (default: all)")
    ap.add_argument("--specimens", default="EGBM-1,VGBM-1")
    ap.add_argument("--out-dir", default="results/fidelity")
    args = ap.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(name)s: %(message)s")
    import numba

    numba.set_num_threads(1)
    specs = {
        "EGBM-1": SpecimenSpec(
            specimen="EGBM-1", kind="image", config="config/config.yaml",
            stats="results/thinsection/stats.json", seed=23,
            grains="results/imaging/granite-1/grains.npz",
            boundaries="results/imaging/granite-1/boundaries.csv", centre_mm=(32.0, 55.0)),
        "VGBM-1": SpecimenSpec(
            specimen="VGBM-1", kind="voronoi", config="config/config.yaml",
            stats="results/thinsection/stats.json", seed=47, composition="VGBM-1",
            grain_sizes="results/imaging/granite-1/summary.json"),
    }
    chosen = [specs[s] for s in args.specimens.split(",")]
    only = args.knobs.split(",") if args.knobs else None
    print(f"load average at start: {os.getloadavg()}", flush=True)
    cfg = load_config("config/config.yaml")
    table = run_study(specimens=chosen, out_dir=args.out_dir, knobs=DEFAULT_KNOBS,
                      base=base_from_config(cfg), fixed=fixed_from_config(cfg), only_knobs=only)
    print(f"load average at end: {os.getloadavg()}", flush=True)
    with pd.option_context("display.width", 200, "display.max_columns", 30):
        print(table[["knob", "value", "specimen", "wall_s", "steps", "n_particles", "P_max_N",
                     "k_ic_rel_err", "cit_diff", "n_cracks_diff", "path_mean_distance_m"]])
    return 0


if __name__ == "__main__":
    sys.exit(main())
