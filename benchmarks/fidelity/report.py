"""Print results/tables/fidelity.csv as the markdown tables of docs/fidelity.md.

``python benchmarks/fidelity/report.py [results/tables/fidelity.csv]``: one row per knob value
(each setting once; the base is marked), with the mean cost over specimens, the K_IC error per
specimen, and the worst CIT, crack-count, path and quasi-static figures over specimens; then
the cheapest value per knob whose |K_IC error| is within 2 % on every specimen.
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
    specimens = list(dict.fromkeys(t["specimen"]))
    head = ["knob", "value", "", "M particle-steps", *[f"{s} K_IC err %" for s in specimens],
            "max abs CIT diff", "crack count diff", "max path mean mm", "max qs %"]
    print("| " + " | ".join(head) + " |")
    print("|" + "---|" * len(head))
    for (knob, value, ref), g in t.groupby(["knob", "value", "is_reference"], sort=False):
        g = g.set_index("specimen")
        unit = g["unit"].iloc[0]
        mark = "ref" if ref else ("base" if g["is_base"].any() else "")
        errs = [_f(100 * g["k_ic_rel_err"].get(s, float("nan")), "+.1f") for s in specimens]
        nd = g["n_cracks_diff"]
        print(f"| {knob} | {value:g}{'' if unit == '-' else ' ' + unit} | {mark} "
              f"| {g['particle_steps'].mean() / 1e6:.0f} | " + " | ".join(errs)
              + f" | {_f(g['cit_diff'].abs().max(), '.3f')} "
              f"| {_f(nd.min(), '+.0f')} to {_f(nd.max(), '+.0f')} "
              f"| {_f(1e3 * g['path_mean_distance_m'].max(), '.2f')} "
              f"| {_f(100 * g['qs_rel_diff'].max(), '.1f')} |")
    print()
    best = cheapest_within(t, tolerance=0.02)
    print("| knob | cheapest value within 2 % (all specimens) | mean M particle-steps "
          "| mean wall s | max abs K_IC err % |")
    print("|---|---|---|---|---|")
    for _, r in best.iterrows():
        print(f"| {r['knob']} | {_f(r['value'], 'g')} | {_f(r['particle_steps'] / 1e6, '.0f')} "
              f"| {_f(r['wall_s'], '.1f')} | {_f(100 * r['max_abs_k_ic_rel_err'], '.1f')} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
