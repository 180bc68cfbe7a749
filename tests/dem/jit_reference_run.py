"""A short SCB run of a small bonded lattice; writes its final state, load history and cracks.

Run as a script (``python jit_reference_run.py OUT.npz``) so that a test can execute the same run
once compiled and once with ``NUMBA_DISABLE_JIT=1``, where every kernel (contact detection,
force evaluation and scatter, boundary pass, integrator) runs as plain Python. Undamped, so that
no sign test of the damping law turns a rounding difference (the compiled path fuses
multiply-adds) into a force difference; strengths are low enough that bonds break.
"""

import sys

import numpy as np

from egbm.dem.driver import run_simulation
from egbm.dem.testmodels import scb_lattice
from egbm.experiments import get_experiment


def small_run():
    model = scb_lattice(radius=4e-3, particle_radius=2.5e-4, ten=8e6, coh=8e6)
    exp = get_experiment("scb", rate=0.5, roller_radius=1e-3, max_disp=1e-3, stop_fraction=0.5,
                         min_cracks=1000)
    return run_simulation(model, exp, damping=0.0, record_every=50, max_steps=1200,
                          circles=False)


if __name__ == "__main__":
    res = small_run()
    state = res.simulation.state_model_order()
    np.savez(sys.argv[1], load=res.history["load_N"].to_numpy(),
             disp=res.history["disp_m"].to_numpy(),
             crack_step=res.cracks["step"].to_numpy() if len(res.cracks) else np.zeros(0),
             **{k: np.asarray(v) for k, v in state.items() if np.asarray(v).dtype.kind == "f"})
