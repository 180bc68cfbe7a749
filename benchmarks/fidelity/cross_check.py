"""Rate x damping cross-check of docs/fidelity.md: is low damping a stand-in for slow loading?

``python benchmarks/fidelity/cross_check.py`` runs the base setting at (rate, damping) pairs on
the R_min 0.18 mm EGBM-1 and VGBM-1 models built by run_study.py and prints P_max. Measures only.
"""

from __future__ import annotations

import sys

from egbm.experiments.fidelity import BASE, run_id, run_setting

PAIRS = [(0.01, 0.3), (0.005, 0.3)]


def main() -> int:
    import numba

    numba.set_num_threads(1)
    for specimen in ("EGBM-1", "VGBM-1"):
        for rate, damping in PAIRS:
            s = {**BASE, "rate": rate, "damping": damping}
            res = run_setting(model=f"results/fidelity/models/{specimen}/r0.18.npz", settings=s,
                              run_dir=f"results/fidelity/runs/{specimen}/{run_id(s)}")
            print(f"{specimen} rate {rate} damping {damping}: P_max {res['peak_load_N'] / 1e3:.2f}"
                  f" kN, steps {res['steps']}, wall {res['wall_s']:.1f} s,"
                  f" qs {100 * res['qs_rel_diff']:.1f} %", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
