"""Edge rules against the stand-in truth: bias and spread of the lognormal fit (prints, never asserts).

For each seed a stand-in grain map (``egbm.synth.grainmap.generate_grain_map``, the default laws,
a Table A2 composition) is analysed with every edge rule (``egbm.grainmap.analysis``): ``all``
(every crystal with its cut area), ``excluded`` (uncut crystals, unweighted) and
``miles_lantuejoul`` (uncut crystals weighted by 1 / area of positions). The errors of ln-mean and
ln-sigma are taken against the generating population (full cells of the whole generation box) and
against the section's own sample (full cells whose centroid lies in the section). Printed per rule
and mineral: mean error (bias) and RMS over the seeds.

Usage: python benchmarks/grainmap_edge_rule.py [--seeds 6] [--size-mm 30 20] [--pixel-size-mm 0.05]
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time

import numpy as np

from egbm.grainmap.analysis import EDGE_RULES, analyse_grain_map
from egbm.grainmap.io import read_grain_map
from egbm.synth.grainmap import generate_grain_map

TABLE_A2_1 = {"quartz": 64.75, "kfeldspar": 18.17, "plagioclase": 11.54, "biotite": 5.54}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=6)
    ap.add_argument("--size-mm", type=float, nargs=2, default=(30.0, 20.0))
    ap.add_argument("--pixel-size-mm", type=float, default=0.05)
    args = ap.parse_args()
    errors = {ref: {rule: {} for rule in EDGE_RULES} for ref in ("population", "section_sample")}
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory() as tmp:
        for seed in range(args.seeds):
            paths = generate_grain_map(out_dir=tmp, name=f"s{seed}", composition_pct=TABLE_A2_1, seed=1000 + seed,
                                       width_mm=args.size_mm[0], height_mm=args.size_mm[1],
                                       pixel_size_mm=args.pixel_size_mm)
            truth = json.loads(paths["truth"].read_text())
            gm = read_grain_map(paths["png"], pixel_size_mm=args.pixel_size_mm)
            summary, _ = analyse_grain_map(gm, bootstrap=0)
            for mineral, entry in summary["minerals"].items():
                for ref in errors:
                    t = truth["minerals"][mineral].get(ref)
                    if not t:
                        continue
                    for rule, fit in entry["by_edge_rule"].items():
                        errors[ref][rule].setdefault(mineral, []).append((fit["mu"] - t["mu"],
                                                                          fit["sigma"] - t["sigma"]))
            print(f"seed {seed}: {summary['n_grains']} crystals, {summary['n_counted']} counted "
                  f"({time.perf_counter() - t0:.0f} s)", flush=True)
    for ref, by_rule in errors.items():
        print(f"\nagainst {ref}: mean error (bias) / RMS over {args.seeds} sections")
        print(f"{'rule':18s} {'mineral':12s} {'ln-mean bias':>12s} {'RMS':>7s} {'ln-sigma bias':>13s} {'RMS':>7s}")
        for rule, by_mineral in by_rule.items():
            for mineral, e in by_mineral.items():
                e = np.asarray(e)
                print(f"{rule:18s} {mineral:12s} {e[:, 0].mean():12.4f} {np.sqrt((e[:, 0]**2).mean()):7.4f} "
                      f"{e[:, 1].mean():13.4f} {np.sqrt((e[:, 1]**2).mean()):7.4f}")
            allm = np.concatenate([np.asarray(v) for v in by_mineral.values()])
            print(f"{rule:18s} {'(all)':12s} {allm[:, 0].mean():12.4f} {np.sqrt((allm[:, 0]**2).mean()):7.4f} "
                  f"{allm[:, 1].mean():13.4f} {np.sqrt((allm[:, 1]**2).mean()):7.4f}")


if __name__ == "__main__":
    main()
