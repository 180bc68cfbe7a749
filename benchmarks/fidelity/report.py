"""Print results/tables/fidelity.csv as the markdown tables of docs/fidelity.md.

``python benchmarks/fidelity/report.py [results/tables/fidelity.csv]``: one row per setting and
specimen (errors in per cent, path distances in mm), then the cheapest setting per knob whose
|K_IC error| is within 2 % on every specimen.
"""

from __future__ import annotations

import sys

import pandas as pd

from egbm.experiments.fidelity import cheapest_within


def _f(x, fmt):
    return "-" if pd.isna(x) else format(x, fmt)


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    t = pd.read_csv(argv[0] if argv else "results/tables/fidelity.csv")
    print("| knob | value | specimen | ref | wall s | steps | N | P_max kN | K_IC err % "
          "| CIT diff | cracks (it/is/et/es) | n diff | n rel % | path mean mm | path max mm "
          "| qs diff % | stop |")
    print("|" + "---|" * 17)
    for _, r in t.iterrows():
        counts = "/".join(str(int(r[f"n_{k}"])) for k in ("intra_tensile", "intra_shear",
                                                          "inter_tensile", "inter_shear"))
        print(f"| {r['knob']} | {r['value']:g} {r['unit'] if r['unit'] != '-' else ''} "
              f"| {r['specimen']} | {'ref' if r['is_reference'] else ('base' if r['is_base'] else '')} "
              f"| {r['wall_s']:.1f} | {int(r['steps'])} | {int(r['n_particles'])} "
              f"| {r['P_max_N'] / 1e3:.2f} | {_f(100 * r['k_ic_rel_err'], '+.1f')} "
              f"| {_f(r['cit_diff'], '+.3f')} | {counts} | {_f(r['n_cracks_diff'], '+.0f')} "
              f"| {_f(100 * r['n_cracks_rel_diff'], '+.0f')} "
              f"| {_f(1e3 * r['path_mean_distance_m'], '.2f')} "
              f"| {_f(1e3 * r['path_hausdorff_m'], '.2f')} | {_f(100 * r['qs_rel_diff'], '.0f')} "
              f"| {r['stop_reason']} |")
    print()
    best = cheapest_within(t, tolerance=0.02)
    print("| knob | cheapest value within 2 % (all specimens) | mean wall s | max abs K_IC err % |")
    print("|---|---|---|---|")
    for _, r in best.iterrows():
        print(f"| {r['knob']} | {_f(r['value'], 'g')} | {_f(r['wall_s'], '.1f')} "
              f"| {_f(100 * r['max_abs_k_ic_rel_err'], '.1f')} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
