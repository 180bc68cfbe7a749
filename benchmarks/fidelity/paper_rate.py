"""Rate convergence at paper resolution with dt_safety 0.8 (docs/fidelity.md).

``python benchmarks/fidelity/paper_rate.py [DAMPING [RATE ...]]`` runs EGBM-1 at R_min 0.09 mm
(model built by run_study.py) at the rates (default 0.02, 0.01, 0.005 m/s) with dt_safety 0.8
and the damping (default 0.7), other knobs at the base, and prints P_max, steps and wall time.
Measures only.
"""

from __future__ import annotations

import sys

from egbm.experiments.fidelity import BASE, run_id, run_setting


def main(argv=None) -> int:
    import numba

    argv = sys.argv[1:] if argv is None else argv
    damping = float(argv[0]) if argv else 0.7
    rates = [float(a) for a in argv[1:]] or [0.02, 0.01, 0.005]
    numba.set_num_threads(1)
    for rate in rates:
        s = {**BASE, "r_min": 0.09e-3, "dt_safety": 0.8, "rate": rate, "damping": damping}
        res = run_setting(model="results/fidelity/models/EGBM-1/r0.09.npz", settings=s,
                          run_dir=f"results/fidelity/runs/EGBM-1/{run_id(s)}")
        print(f"EGBM-1 R_min 0.09 mm dt_safety 0.8 damping {damping} rate {rate}: P_max "
              f"{res['peak_load_N'] / 1e3:.2f} kN, CIT {res['crack_initiation_threshold']:.3f}, "
              f"cracks {res['n_cracks']}, steps {res['steps']}, wall {res['wall_s']:.1f} s, "
              f"qs {100 * res['qs_rel_diff']:.1f} %", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
