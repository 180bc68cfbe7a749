"""SCB set-up geometry, stop rule, quasi-static check, protocol and a tiny end-to-end run."""

from __future__ import annotations

import json

import numpy as np
import pytest

from egbm.dem.driver import quasi_static_difference, run_simulation
from egbm.dem.model_file import load_model
from egbm.experiments import get_experiment
from egbm.experiments.scb import SCBExperiment, post_peak_stop, smooth_step


def test_rollers_sit_at_the_span_and_touch(small_model):
    exp = SCBExperiment(roller_radius=2e-3)
    load, left, right = exp.boundaries(small_model)
    pos, rad = small_model.particle_pos, small_model.particle_radius
    span = small_model.meta["geometry"]["span_m"]
    assert left.point[0] == pytest.approx(-span / 2) and right.point[0] == pytest.approx(span / 2)
    assert load.point[0] == 0.0
    assert load.point[1] > pos[:, 1].max() and left.point[1] < 0 and right.point[1] < 0
    for roller in (load, left, right):
        gap = np.hypot(pos[:, 0] - roller.point[0], pos[:, 1] - roller.point[1]) - rad \
            - roller.radius
        assert gap.min() == pytest.approx(0.0, abs=1e-12)  # touching, no overlap


def _rows(loads, disps=None, broken=None):
    disps = np.arange(len(loads)) if disps is None else disps
    broken = [5] * len(loads) if broken is None else broken
    return [{"load_N": float(p), "disp_m": float(d), "broken": b}
            for p, d, b in zip(loads, disps, broken)]


def test_stop_rule_fires_after_the_peak_only():
    loads = [0, 10, 20, 30, 25, 22, 20.9]
    assert post_peak_stop(_rows(loads[:6]), stop_fraction=0.7, min_cracks=1, max_disp=1e9) is None
    assert post_peak_stop(_rows(loads), stop_fraction=0.7, min_cracks=1,
                          max_disp=1e9) == "post_peak"
    # not before min_cracks breaks (a contact transient is not the peak)
    assert post_peak_stop(_rows(loads, broken=[0] * 7), stop_fraction=0.7, min_cracks=1,
                          max_disp=1e9) is None
    assert post_peak_stop(_rows([0, 1, 2]), stop_fraction=0.7, min_cracks=1,
                          max_disp=2) == "max_displacement"


def test_quasi_static_difference_formula():
    out = quasi_static_difference(100.0, 49.0, 50.0, tolerance=0.02)
    assert out["support_sum_N"] == pytest.approx(99.0)
    assert out["rel_diff"] == pytest.approx(0.01) and out["passed"]
    out = quasi_static_difference(100.0, 40.0, 40.0, tolerance=0.02)
    assert out["rel_diff"] == pytest.approx(0.2) and not out["passed"]


def test_measure_averages_the_window(small_model):
    exp = SCBExperiment()

    class FakeSim:
        bdisp_total = np.array([1e-6, 0, 0])
        bpar = np.zeros((3, 16))

    react = np.zeros((4, 3, 2))
    react[:, 0, 1] = [-10, -30, -10, -30]  # the roller pushes down: load 20 N on average
    react[:, 1, 1] = [5, 15, 5, 15]
    react[:, 2, 1] = 10
    row = exp.measure(FakeSim(), react)
    assert row["load_N"] == pytest.approx(20) and row["support_left_N"] == pytest.approx(10)
    assert row["support_right_N"] == pytest.approx(10)


def test_velocity_schedule_ramps_and_switches():
    exp = SCBExperiment(rate=0.05, fast_rate=0.5, ramp_transits=2.0)
    exp._t_wave = 1e-5
    assert exp.velocity(0.0, None) == 0.0
    assert exp.velocity(1e-5, None) == pytest.approx(0.25)  # half way up the ramp
    assert exp.velocity(5e-5, None) == pytest.approx(0.5)
    assert exp.velocity(5e-5, 4e-5) == pytest.approx(0.5 + (0.05 - 0.5) * smooth_step(0.5))
    assert exp.velocity(1e-4, 4e-5) == pytest.approx(0.05)
    with pytest.raises(ValueError, match="peak_estimate"):
        SCBExperiment(fast_rate=0.5, switch_at="load")
    with pytest.raises(ValueError, match="unknown experiment"):
        get_experiment("brazilian")


def test_tiny_scb_run_writes_every_file(small_model_path, tmp_path):
    model = load_model(small_model_path)
    exp = get_experiment("scb", rate=0.5, ramp_transits=1.0, roller_radius=2e-3,
                         max_disp=4e-6)
    res = run_simulation(model, exp, record_every=20, out_dir=tmp_path / "run", max_steps=3000)
    names = {"history.csv", "cracks.csv", "circles.csv", "circles.json", "summary.json",
             "final_state.npz"}
    assert names <= {p.name for p in (tmp_path / "run").iterdir()}
    summary = json.loads((tmp_path / "run" / "summary.json").read_text())
    assert summary["stop_reason"] in ("max_displacement", "post_peak", "max_steps")
    qs = summary["quasi_static"]
    assert set(qs) >= {"load_N", "support_sum_N", "rel_diff", "passed", "window_steps"}
    assert summary["peak_load_N"] > 0
    hist = res.history
    assert hist["velocity_m_s"].iloc[0] < 0.5 * hist["velocity_m_s"].max()  # ramped start
    assert np.all(np.diff(hist["disp_m"]) >= 0)


def test_loading_cap_holds_the_top_particles(small_model):
    exp = SCBExperiment(cap_half_width=3e-3)
    cap = exp.fixed_particles(small_model)
    pos = small_model.particle_pos
    assert cap.sum() >= 2 and np.all(np.abs(pos[cap, 0]) <= 3e-3)
    assert pos[cap, 1].min() > 0.8 * small_model.meta["geometry"]["radius_m"]
    assert SCBExperiment().fixed_particles(small_model) is None
    load = exp.boundaries(small_model)[0]  # the roller rides clear of the cap
    gap = np.hypot(pos[:, 0] - load.point[0], pos[:, 1] - load.point[1]) \
        - small_model.particle_radius - load.radius
    assert gap.min() > 0


def test_simulate_takes_the_circle_settings(small_model_path, tmp_path):
    """`egbm simulate` builds the circles from its flags (the workflow passes config circles.*)."""
    from egbm.cli import main

    out = tmp_path / "run"
    rc = main(["simulate", str(small_model_path), "--experiment", "scb", "--out", str(out),
               "--rate-m-s", "0.5", "--max-disp-mm", "0.002", "--max-steps", "400",
               "--record-every", "50", "--roller-radius-mm", "2", "--circle-diameter-mm", "2.5",
               "--circle-columns-mm", "0", "--no-support-columns"])
    assert rc == 0
    layout = json.loads((out / "circles.json").read_text())
    assert layout and {c["column"] for c in layout} == {"c0"}
    assert all(c["radius_m"] == pytest.approx(1.25e-3) for c in layout)
    assert all(c["x_m"] == 0.0 for c in layout)


#: the default start fraction (loading.static_start_fraction). On this coarse model (R_min 0.7 mm)
#: the static start's P_max is +0.45 % off the explicit run's at 0.95 and +0.85 % at 0.9
#: (measured 2026-12-18 at 2cf9400); at paper resolution both are within 0.1 % (docs/fidelity.md)
START = 0.95
#: P_max tolerance of the static start against the explicit run on this coarse model. After the
#: first break its few hundred particles take a path that depends on the last bits of the
#: arithmetic: the same code (2cf9400 and 178a242) gives +0.45 % on the machine of 2026-12-18 and
#: +1.1 % on a 2-core AVX-512 AMD EPYC (2026-12-19) and +2.2 % (130.1 against 127.3 kN) on the
#: AMD EPYC of 2026-12-24 (family 26, numba target znver5); numba compiles for the host CPU and
#: numpy picks its SIMD kernels by it, so the last bits differ from one CPU to another
#: (docs/decisions/dem.md, "Reproducibility across processors"). The bound is that scatter with
#: a margin: a start from a wrong state (forces or positions not handed off) moves the peak by
#: far more. The 0.5 % criterion is checked at paper resolution (docs/fidelity.md: within
#: 0.052 % of the explicit run and 0.28 % of the slow exact reference).
PEAK_TOLERANCE = 0.05


def _static_vs_explicit(small_model):
    runs = {}
    for frac in (None, START):
        exp = get_experiment("scb", rate=0.05, ramp_transits=5.0, roller_radius=2e-3,
                             cap_half_width=3e-3, stop_fraction=0.5, min_cracks=3,
                             max_disp=2e-4)
        runs[frac] = run_simulation(small_model, exp, record_every=50, dt_safety=0.8,
                                    damping_memory_transits=3.0, circles=False,
                                    static_start_fraction=frac, max_steps=100_000)
    return runs


@pytest.fixture(scope="module")
def static_runs(small_model):
    return _static_vs_explicit(small_model)


def test_static_start_keeps_the_peak_with_fewer_explicit_steps(static_runs):
    ref, fast = static_runs[None], static_runs[START]
    st = fast.summary["static_start"]
    assert fast.summary["peak_load_N"] == pytest.approx(ref.summary["peak_load_N"],
                                                        rel=PEAK_TOLERANCE)
    assert fast.summary["steps"] < 0.7 * ref.summary["steps"]
    hist = fast.history
    assert np.all(np.diff(hist["step"]) > 0) and np.all(np.diff(hist["disp_m"]) >= 0)
    start = hist[hist["step"] == st["start_step"]].iloc[0]
    assert start["load_N"] == pytest.approx(START * st["p1_N"], rel=1e-9)
    assert start["broken"] == 0 and st["n_pinned"] == 0
    # no break before the start; the explicit run then breaks near P1
    assert fast.cracks["step"].min() > st["start_step"]


@pytest.mark.xfail(reason="measured 2026-12-18: the static stiffness is 6.3 % above the explicit "
                          "slope on this coarse model as built since a1b0aea (2.4 % on the model "
                          "built before, whose P1 was 1.2 % above the explicit first-break load, at "
                          "a neighbouring joint): friction sticks in the static solution until the "
                          "final shear passes mu f_n (docs/decisions/dem.md)", strict=False)
def test_static_stiffness_and_first_break_match_the_explicit_run(static_runs):
    ref, fast = static_runs[None], static_runs[START]
    st = fast.summary["static_start"]
    h = ref.history
    pre = h[(h["broken"] == 0) & (h["load_N"] > 0.3 * st["p1_N"])
            & (h["load_N"] < 0.8 * st["p1_N"])]
    slope = np.polyfit(pre["disp_m"], pre["load_N"], 1)[0]
    first = ref.cracks.sort_values("step").iloc[0]
    p_first = float(np.interp(first["step"], h["step"], h["load_N"]))
    assert st["stiffness_N_m"] == pytest.approx(slope, rel=0.01)
    assert st["p1_N"] == pytest.approx(p_first, rel=0.01)
    assert {st["first_break"]["particle_i"], st["first_break"]["particle_j"]} == \
        {int(first["particle_i"]), int(first["particle_j"])}


def test_post_peak_rate_switches_once_the_load_has_fallen():
    exp = SCBExperiment(rate=0.01, post_peak_rate_factor=4.0, post_peak_switch_fraction=0.8)
    rows = [{"time_s": t, "disp_m": t * 0.01, "load_N": load}
            for t, load in enumerate([1.0, 5.0, 10.0, 9.0, 8.5, 7.9, 3.0])]
    assert exp.post_peak_time(rows[:5]) is None  # 8.5 >= 0.8 x 10
    assert exp.post_peak_time(rows) == 5  # the first row below 8 N
    assert exp.post_peak_time(rows + [{"time_s": 7, "disp_m": 0.07, "load_N": 0.1}]) == 5
    assert SCBExperiment(rate=0.01).post_peak_time(rows) is None  # factor 1: never
    with pytest.raises(ValueError, match="post_peak_rate_factor"):
        SCBExperiment(post_peak_rate_factor=0.5)
    with pytest.raises(ValueError, match="post_peak_switch_fraction"):
        SCBExperiment(post_peak_switch_fraction=1.0)


def test_post_peak_rate_leaves_the_run_to_the_switch_unchanged(small_model):
    def run(factor):
        exp = get_experiment("scb", rate=0.5, ramp_transits=1.0, roller_radius=2e-3,
                             max_disp=1e-4, stop_fraction=0.3, min_cracks=1,
                             post_peak_rate_factor=factor)
        return run_simulation(small_model, exp, record_every=20, max_steps=30_000,
                              circles=False).history

    one, four = run(1.0), run(4.0)
    load = one["load_N"].to_numpy()
    peak = int(np.argmax(load))
    below = np.flatnonzero((np.arange(load.size) > peak) & (load < 0.8 * load[peak]))
    assert below.size, "the tiny model must pass its peak in this test"
    switch = int(below[0])
    # identical up to the window in which the switch is seen, then faster
    np.testing.assert_array_equal(one["load_N"].iloc[:switch + 1], four["load_N"].iloc[:switch + 1])
    assert four["velocity_m_s"].iloc[switch] == one["velocity_m_s"].iloc[switch]
    assert four["velocity_m_s"].max() > 3.9 * 0.5 and one["velocity_m_s"].max() <= 0.5


def test_a_hand_off_out_of_equilibrium_falls_back_to_the_explicit_start(small_model, monkeypatch):
    """A handed-off state whose unbalanced force is beyond the limit (2026-12-18: 3.7e3 x the
    mean bond force on a VGBM where a bonded pair hung on one smooth joint) is not used: the
    state is restored and the run starts explicitly from zero, saying why in summary.json."""
    from egbm.dem import static

    monkeypatch.setattr(static, "MAX_HANDOFF_UNBALANCE", 1e-12)  # every hand-off fails
    exp = get_experiment("scb", rate=0.05, ramp_transits=5.0, roller_radius=2e-3,
                         cap_half_width=3e-3, stop_fraction=0.5, min_cracks=3, max_disp=2e-4)
    res = run_simulation(small_model, exp, record_every=50, dt_safety=0.8, circles=False,
                         static_start_fraction=0.9, max_steps=100_000)
    info = res.summary["static_start"]
    assert "not in equilibrium" in info["error"]
    assert res.history["step"].iloc[0] == 50  # explicit from step 0, no static rows
    assert res.history["broken"].iloc[-1] >= 3 and res.summary["stop_reason"] == "post_peak"


def _jump_runs(small_model, monkeypatch, start):
    """The small model at the study's rate, with and without static jumps. Its wave transit is
    about 260 steps, so the jumps' windows are lowered to one transit each (the paper-resolution
    defaults would never find a stretch long enough here)."""
    from egbm.dem import static

    monkeypatch.setattr(static, "JUMP_QUIET_TRANSITS", 1.0)
    monkeypatch.setattr(static, "JUMP_MARGIN_TRANSITS", 1.0)
    monkeypatch.setattr(static, "JUMP_MIN_TRANSITS", 1.0)
    runs = {}
    for fraction in (None, 0.9):
        exp = get_experiment("scb", rate=0.005, ramp_transits=5.0, roller_radius=2e-3,
                             cap_half_width=3e-3, stop_fraction=0.3, min_cracks=3,
                             max_disp=2e-4)
        runs[fraction] = run_simulation(small_model, exp, record_every=50, dt_safety=0.8,
                                        damping_memory_transits=3.0, circles=False,
                                        static_start_fraction=start,
                                        static_jump_fraction=fraction, max_steps=100_000)
    return runs


def test_static_jumps_follow_the_explicit_run_with_fewer_steps(small_model, monkeypatch):
    runs = _jump_runs(small_model, monkeypatch, start=None)
    ref, fast = runs[None], runs[0.9]
    info = fast.summary["static_jumps"]
    taken = [j for j in info["records"] if j["taken"]]
    assert taken and info["jumped_steps"] == sum(j["steps"] for j in taken)
    assert fast.summary["peak_load_N"] == pytest.approx(ref.summary["peak_load_N"], rel=5e-3)
    assert abs(len(fast.cracks) - len(ref.cracks)) <= 1
    assert fast.summary["steps"] + info["jumped_steps"] == fast.history["step"].iloc[-1]
    assert fast.summary["steps"] < 0.5 * ref.summary["steps"]
    hist = fast.history
    assert np.all(np.diff(hist["step"]) == 50) and np.all(np.diff(hist["disp_m"]) >= 0)
    # along the first jumped stretch (elastic, from a loaded state with bond forces) the
    # static branch is the explicit run's: load and strain energy within 1 %
    first = taken[0]
    steps = np.arange(first["step"] + 50, first["step"] + first["steps"] + 1, 50)
    a = ref.history.set_index("step").loc[steps]
    b = hist.set_index("step").loc[steps]
    assert first["unbalanced_force_ratio"] < 0.05
    # (the explicit run still rings by about 1 % in the first records after its start ramp)
    load_err = np.abs(b["load_N"] / a["load_N"] - 1)
    assert load_err.max() < 0.02 and load_err.iloc[-1] < 0.01
    assert abs(b["strain_J"].iloc[-1] / a["strain_J"].iloc[-1] - 1) < 0.02
    # no break inside a jump: the explicit run breaks after it hands over
    for j in taken:
        inside = fast.cracks["step"].between(j["step"] + 1, j["step"] + j["steps"])
        assert not inside.any()


def test_a_jump_is_declined_where_the_state_is_not_quasi_static(small_model, monkeypatch):
    runs = _jump_runs(small_model, monkeypatch, start=None)
    records = runs[0.9].summary["static_jumps"]["records"]
    # the first try comes at the end of the start ramp, when the specimen still rings
    assert not records[0]["taken"] and records[0]["retry"]
    assert abs(records[0]["static_load_N"] / records[0]["load_N"] - 1) > 0.02
    assert any(j["taken"] for j in records[1:])


def test_a_run_with_jumps_killed_after_its_first_jump_resumes_to_the_same_result(
        small_model, monkeypatch, tmp_path):
    from egbm.dem import static

    monkeypatch.setattr(static, "JUMP_QUIET_TRANSITS", 1.0)
    monkeypatch.setattr(static, "JUMP_MARGIN_TRANSITS", 1.0)
    monkeypatch.setattr(static, "JUMP_MIN_TRANSITS", 1.0)

    class Killed(Exception):
        pass

    class KillAfterJump:
        def on_record(self, sim, history):
            if sim.step > 27_000:  # after the first jump (1,550 -> 26,300), before the peak
                raise Killed

        def on_finish(self, out_dir):
            pass

    def run(observers=()):
        exp = get_experiment("scb", rate=0.005, ramp_transits=5.0, roller_radius=2e-3,
                             cap_half_width=3e-3, stop_fraction=0.3, min_cracks=3,
                             max_disp=2e-4)
        return run_simulation(small_model, exp, record_every=50, dt_safety=0.8,
                              damping_memory_transits=3.0, circles=False,
                              static_jump_fraction=0.9, max_steps=100_000,
                              checkpoint_dir=tmp_path / "ck", checkpoint_every=500,
                              observers=observers)

    with pytest.raises(Killed):
        run([KillAfterJump()])
    assert (tmp_path / "ck" / "checkpoint.npz").exists()
    resumed = run()  # from the checkpoint; a finished run removes its checkpoints
    assert not (tmp_path / "ck" / "checkpoint.npz").exists()
    whole = run()
    drop = ("solve_s",)  # wall-clock times
    records = [[{k: v for k, v in r.items() if k not in drop} for r in res.summary[
        "static_jumps"]["records"]] for res in (resumed, whole)]
    assert records[0] == records[1]
    assert resumed.history.equals(whole.history)
    assert resumed.cracks.equals(whole.cracks)
    assert resumed.summary["static_jumps"]["taken"] == whole.summary["static_jumps"]["taken"] >= 1
