"""Checkpoint/resume: an interrupted run ends bitwise like an uninterrupted one; corrupt
checkpoints are refused or fall back, never used silently."""

import math

import numpy as np
import pytest

from egbm.dem.checkpoint import CheckpointError, previous_path, read_checkpoint, write_checkpoint
from egbm.dem.engine import Roller, Simulation
from egbm.dem.testmodels import bonded_pairs, hex_lattice

R = 1e-4


def loaded_model():
    pos, rad, ci, cj = hex_lattice(14, 12, R, jitter=0.03 * R, seed=4)
    model = bonded_pairs(pos, rad, ci, cj, ten=4e6, coh=4e6)
    row = np.round(pos[:, 1] / (R * math.sqrt(3))).astype(int)
    return model, row


def make_sim(model, row):
    top = float((model.particle_pos[:, 1] + model.particle_radius).max())
    roller = Roller("load", (14 * R, top + 10 * R), 10 * R, (0.0, -2.0), mu=0.3)
    return Simulation(model, [roller], damping=0.7, fixed=row == 0, parallel=False)


def drive(sim, row):
    # shear the top row sideways while the roller presses down: breaks, slips, new contacts
    sim.set_particle_velocity(np.flatnonzero(row == row.max()), (0.5, 0.0))


def snapshot(sim):
    e = sim.energies()
    return dict(pos=sim.pos, vel=sim.vel, omg=sim.omg, rot=sim.rot, kh=sim.kh.copy(),
                cstate=sim.cstate_p.copy(), brk=sim.brk_p.copy(), bpar=sim.bpar.copy(),
                step=sim.step, time=sim.time, energies=np.array(list(e.values())))


@pytest.fixture(scope="module")
def reference():
    model, row = loaded_model()
    sim = make_sim(model, row)
    drive(sim, row)
    sim.run(2400)
    assert sim.broken_count() > 0 and sim.rebuilds > 1  # breaks and rebuilds are covered
    return model, row, snapshot(sim)


@pytest.mark.parametrize("stop_at", [1, 737, 1999])
def test_interrupted_run_resumes_bitwise(tmp_path, reference, stop_at):
    model, row, ref = reference
    first = make_sim(model, row)
    drive(first, row)
    first.run(stop_at)
    write_checkpoint(tmp_path / "ck.npz", first.get_state())
    del first  # the run is "killed"
    state, used = read_checkpoint(tmp_path / "ck.npz")
    assert used == tmp_path / "ck.npz"
    resumed = make_sim(model, row)
    resumed.set_state(state)
    resumed.run(2400 - stop_at)
    got = snapshot(resumed)
    for key, val in ref.items():
        np.testing.assert_array_equal(got[key], val, err_msg=key)


def test_state_round_trip_is_exact(reference):
    model, row, _ = reference
    sim = make_sim(model, row)
    drive(sim, row)
    sim.run(300)
    state = sim.get_state()
    other = make_sim(model, row)
    other.set_state(state)
    again = other.get_state()
    assert state.keys() == again.keys()
    for key in state:
        np.testing.assert_array_equal(state[key], again[key], err_msg=key)


def test_truncated_checkpoint_falls_back_to_previous(tmp_path, reference):
    model, row, _ = reference
    sim = make_sim(model, row)
    drive(sim, row)
    path = tmp_path / "ck.npz"
    sim.run(100)
    write_checkpoint(path, sim.get_state())
    sim.run(100)
    write_checkpoint(path, sim.get_state())
    assert previous_path(path).exists()
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])  # killed while copying, disk full, ...
    state, used = read_checkpoint(path)
    assert used == previous_path(path)
    assert int(state["step_int"]) == 100


def test_corrupt_checkpoints_raise_clear_errors(tmp_path, reference):
    model, row, _ = reference
    sim = make_sim(model, row)
    sim.run(50)
    path = tmp_path / "ck.npz"
    write_checkpoint(path, sim.get_state())
    # flip one stored byte inside the position array: the checksum catches it
    state = dict(np.load(path))
    state["pos"] = state["pos"].copy()
    state["pos"][3, 0] += 1e-12
    np.savez(path, **state)
    with pytest.raises(CheckpointError, match=r"ck\.npz: checksum mismatch"):
        read_checkpoint(path)
    path.write_bytes(b"not a zip file")
    with pytest.raises(CheckpointError, match=r"ck\.npz: unreadable"):
        read_checkpoint(path)
    with pytest.raises(FileNotFoundError):
        read_checkpoint(tmp_path / "none.npz")


def test_set_state_refuses_incomplete_or_foreign_state(reference):
    model, row, _ = reference
    sim = make_sim(model, row)
    sim.run(20)
    good = sim.get_state()
    before = sim.pos
    missing = dict(good)
    del missing["kh_p"]
    with pytest.raises(ValueError, match="missing `kh_p`"):
        sim.set_state(missing)
    bad_shape = dict(good, pos=good["pos"][:-1])
    with pytest.raises(ValueError, match="`pos` has shape"):
        sim.set_state(bad_shape)
    nan = dict(good, vel=np.full_like(good["vel"], np.nan))
    with pytest.raises(ValueError, match="`vel` holds non-finite"):
        sim.set_state(nan)
    np.testing.assert_array_equal(sim.pos, before)  # nothing was half-restored
    pos, rad, ci, cj = hex_lattice(5, 5, R)
    other = Simulation(bonded_pairs(pos, rad, ci, cj))
    with pytest.raises(ValueError, match="another model"):
        other.set_state(good)
