"""The experiment protocol: a subclass with only the three required methods runs; features an
experiment has not opted into are refused by name."""

import numpy as np
import pytest

from egbm.dem.driver import run_simulation
from egbm.dem.engine import Roller
from egbm.dem.experiment import Experiment
from egbm.dem.testmodels import scb_lattice


class Press(Experiment):
    """A roller pressed into the top of a lattice whose lowest particles are held."""

    name = "press"

    def __init__(self, steps_to_stop: int):
        self.steps_to_stop = steps_to_stop
        self.prepared = 0

    def boundaries(self, model):
        top = int(np.argmax(model.particle_pos[:, 1] + model.particle_radius))
        x, y = model.particle_pos[top]
        # over the highest particle, seated 1 um into it, moving down
        return [Roller("load", (float(x), float(y + model.particle_radius[top]) + 1e-3 - 1e-6), 1e-3,
                       (0.0, -2.0))]

    def fixed_particles(self, model):
        y = model.particle_pos[:, 1]
        return y <= y.min() + 0.5 * float(model.particle_radius.max())

    def prepare(self, sim):
        self.prepared += 1

    def measure(self, sim, reactions):
        return {"disp_m": float(sim.bdisp_total[0]), "load_N": float(-reactions[:, 0, 1].mean())}

    def stop(self, history):
        return "done" if history[-1]["step"] >= self.steps_to_stop else None


@pytest.fixture(scope="module")
def model():
    return scb_lattice(radius=3e-3, particle_radius=2.5e-4, ten=8e6, coh=8e6)


def test_minimal_experiment_runs_with_the_defaults(model, tmp_path):
    exp = Press(steps_to_stop=300)
    res = run_simulation(model, exp, record_every=50, max_steps=10_000, out_dir=tmp_path)
    assert exp.prepared == 1
    assert res.summary["stop_reason"] == "done" and res.summary["steps"] == 300
    assert res.summary["experiment"] == "press" and res.summary["settings"]["record_every"] == 50
    assert len(res.circles) == 0  # no circles by default
    assert res.history["load_N"].iloc[-1] > 0  # the roller presses on the lattice
    assert np.isnan(res.history["support_left_N"]).all()
    assert (tmp_path / "summary.json").exists()


def test_features_not_opted_into_are_refused_by_name(model):
    with pytest.raises(ValueError, match="'press' has no static_loading"):
        run_simulation(model, Press(100), static_start_fraction=0.9)
    with pytest.raises(ValueError, match="'press' has no transit_time"):
        run_simulation(model, Press(100), damping_memory_transits=3.0)


def test_required_methods_are_named_when_missing(model):
    class Empty(Experiment):
        name = "empty"

    with pytest.raises(NotImplementedError, match="'empty': boundaries"):
        run_simulation(model, Empty())
