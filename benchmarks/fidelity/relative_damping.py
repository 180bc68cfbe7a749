"""Relative against classic local damping (docs/fidelity.md, docs/decisions/dem.md).

``python benchmarks/fidelity/relative_damping.py MODEL OUT RATE DAMPING MEMORY_TRANSITS
[DT_SAFETY [MASS_QUANTILE [FAST_RATE [STOP_FRACTION]]]]`` runs one SCB test with the study's fixed protocol and prints P_max, the
quasi-static difference at the peak, steps and wall time. Measures only.
"""

from __future__ import annotations

import sys

from egbm.dem.driver import run_simulation
from egbm.dem.model_file import load_model
from egbm.experiments import get_experiment
from egbm.experiments.fidelity import FIXED


def main(argv=None) -> int:
    import numba

    argv = sys.argv[1:] if argv is None else argv
    model, out, rate, damping, memory = argv[0], argv[1], *map(float, argv[2:5])
    dt_safety = float(argv[5]) if len(argv) > 5 else 0.8
    quantile = float(argv[6]) if len(argv) > 6 and float(argv[6]) > 0 else None
    fast = float(argv[7]) if len(argv) > 7 and float(argv[7]) > 0 else None
    stop = float(argv[8]) if len(argv) > 8 else 0.7
    numba.set_num_threads(1)
    experiment = get_experiment("scb", rate=rate, fast_rate=fast, ramp_transits=FIXED["ramp_transits"],
                                cap_half_width=1e-3, stop_fraction=stop,
                                min_cracks=int(FIXED["min_cracks"]), max_disp=FIXED["max_disp"],
                                roller_radius=FIXED["roller_radius"])
    res = run_simulation(load_model(model), experiment, dt_safety=dt_safety, damping=damping,
                         damping_memory_transits=memory, mass_scaling_quantile=quantile,
                         record_every=100, circles=False,
                         out_dir=out)
    s = res.summary
    print(f"{model} rate {rate} damping {damping} memory {memory} transits dt_safety "
          f"{dt_safety} mass q {quantile} fast {fast} stop {stop}: dt {s['dt_s']:.3g} s, added mass "
          f"{100 * s['added_mass_fraction']:.2f} %, P_max {s['peak_load_N'] / 1e3:.2f} kN, qs "
          f"{100 * s['quasi_static']['rel_diff']:.1f} %, steps {s['steps']}, broken "
          f"{s['broken']}, wall {s['wall_s']:.1f} s", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
