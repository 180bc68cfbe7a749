"""A DFN-off run branched from its DFN-on run's branch point ends bit-identical to the same run
from the start; where a branch would not be exact (a weaker variant, another stiffness, other
settings) the run declines it and still ends identical.

The runs are `egbm simulate` (in-process, single thread) on a 100-particle reduced SCB whose
quartz bonds the DFN weakened (alpha_m 0.4, so that weakened bonds break in the run),
explicitly from zero: this model's static start fails (a bond would break before the start
load), which is itself a case a branch must decline. The static-start path is checked at paper
resolution against the study's DFN-off runs (docs/fidelity.md).
"""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest
from reliability_helpers import egbm, vgbm_model

from egbm.dem.branch import BRANCH_FILE, read_branch_state, weakened_contacts
from egbm.dem.model_file import load_model, write_model

RUN_FILES = ("history.csv", "cracks.csv", "circles.csv", "circles.json")
#: summary.json entries that measure the machine or say how the run was computed
VOLATILE = ("wall_s", "particle_steps_per_s", "timing", "provenance", "branch", "branch_point")


def _simulate(model, out, *extra):
    code, _, err = egbm(["simulate", str(model), "--experiment", "scb", "--out", str(out),
                         "--rate-m-s", "0.05", "--roller-radius-mm", "1.0", "--record-every", "50",
                         "--min-cracks", "3", "--stop-fraction", "0.5", "--static-start-fraction", "0",
                         "--no-progress",
                         "--checkpoint-dir", str(out) + ".ck", *extra])
    assert code == 0, err
    return json.loads((out / "summary.json").read_text()), err


def _summary(doc):
    return {k: v for k, v in doc.items() if k not in VOLATILE}


def _assert_same_run(run, reference):
    for name in RUN_FILES:
        assert (run / name).read_bytes() == (reference / name).read_bytes(), name
    with np.load(run / "final_state.npz") as a, np.load(reference / "final_state.npz") as b:
        assert sorted(a.files) == sorted(b.files)
        for key in a.files:
            np.testing.assert_array_equal(a[key], b[key], err_msg=key)


@pytest.fixture(scope="module")
def models(tmp_path_factory):
    folder = tmp_path_factory.mktemp("branch_models")
    parent = folder / "dfn-on.npz"
    write_model(parent, vgbm_model(dfn={"enabled": True, "alpha_m": 0.4, "minerals": ["quartz"]}))
    paths = {"dfn-on": parent}
    for name, flag in (("dfn-off", ["--dfn-off"]), ("alpha-0.2", ["--alpha-m", "0.2"])):
        paths[name] = folder / f"{name}.npz"
        code, _, err = egbm(["build", "variant", "--model", str(parent), *flag,
                             "--out", str(paths[name])])
        assert code == 0, err
    stiffer = load_model(parent)
    stiffer.pb_kn = stiffer.pb_kn * 1.01
    paths["stiffer"] = folder / "stiffer.npz"
    write_model(paths["stiffer"], stiffer)
    return paths


@pytest.fixture(scope="module")
def parent_run(models, tmp_path_factory):
    out = tmp_path_factory.mktemp("parent") / "run"
    summary, _ = _simulate(models["dfn-on"], out, "--branch-state-out", str(out / BRANCH_FILE))
    return out, summary


@pytest.fixture(scope="module")
def reference_dfn_off(models, tmp_path_factory):
    out = tmp_path_factory.mktemp("reference") / "run"
    summary, _ = _simulate(models["dfn-off"], out, "--branch-state-out", str(out / BRANCH_FILE))
    return out, summary


def test_a_model_without_weakened_contacts_writes_its_last_record(models, reference_dfn_off):
    out, summary = reference_dfn_off
    assert not weakened_contacts(load_model(models["dfn-off"])).any()
    state, tables, info = read_branch_state(out / BRANCH_FILE)
    last = int(pd.read_csv(out / "history.csv")["step"].iloc[-1])
    assert int(state["step_int"]) == last == summary["branch_point"]["step"]
    assert len(tables["cracks"]) == len(pd.read_csv(out / "cracks.csv"))
    assert "last record" in info["reason"]


def test_the_parent_writes_its_state_before_the_first_weakened_break(models, parent_run):
    out, summary = parent_run
    model = load_model(models["dfn-on"])
    weak = weakened_contacts(model)
    assert weak.any()
    state, tables, info = read_branch_state(out / BRANCH_FILE)
    step = int(state["step_int"])
    assert summary["branch_point"]["step"] == step
    cracks = pd.read_csv(out / "cracks.csv")
    weak_breaks = cracks.loc[cracks["dfn_weakened"], "step"]
    assert weak_breaks.size, "the parent must break a weakened bond for this test"
    assert step < weak_breaks.min()
    assert all(not c["dfn_weakened"] for c in tables["cracks"])
    assert tables["history"][-1]["step"] == step
    assert "DFN-weakened" in info["reason"]


def test_a_branched_dfn_off_run_ends_identical_to_one_from_the_start(models, parent_run,
                                                                      reference_dfn_off,
                                                                      tmp_path):
    parent_out, _ = parent_run
    ref_out, ref_summary = reference_dfn_off
    out = tmp_path / "run"
    summary, err = _simulate(models["dfn-off"], out, "--branch-from",
                             str(parent_out / BRANCH_FILE))
    assert summary["branch"]["taken"], summary["branch"]
    start = (ref_summary.get("static_start") or {}).get("start_step", 0)
    assert summary["branch"]["step"] > start  # steps the branched run did not compute
    assert summary["branch"]["differing_contacts"] == int(
        weakened_contacts(load_model(models["dfn-on"])).sum())
    _assert_same_run(out, ref_out)
    assert _summary(summary) == _summary(ref_summary)


@pytest.mark.parametrize("variant, extra, reason", [
    ("alpha-0.2", [], "lower `pb_ten`"),
    ("stiffer", [], "differ in more than strengths"),
    ("dfn-off", ["--stop-fraction", "0.6"], "run settings differ"),
])
def test_a_branch_that_would_not_be_exact_is_declined(models, parent_run, tmp_path, caplog,
                                                      variant, extra, reason):
    parent_out, _ = parent_run
    out = tmp_path / "run"
    summary, err = _simulate(models[variant], out, "--branch-from",
                             str(parent_out / BRANCH_FILE), *extra)
    assert not summary["branch"]["taken"]
    assert reason in summary["branch"]["reason"]
    assert any("running from the start" in r.getMessage() for r in caplog.records)
    ref = tmp_path / "ref"
    ref_summary, _ = _simulate(models[variant], ref, *extra)
    _assert_same_run(out, ref)
    assert _summary(summary) == _summary(ref_summary)


def test_a_corrupt_branch_file_is_declined_not_used(models, parent_run, reference_dfn_off,
                                                    tmp_path):
    parent_out, _ = parent_run
    bad = tmp_path / BRANCH_FILE
    data = (parent_out / BRANCH_FILE).read_bytes()
    bad.write_bytes(data[: len(data) // 2])
    out = tmp_path / "run"
    summary, _ = _simulate(models["dfn-off"], out, "--branch-from", str(bad))
    assert not summary["branch"]["taken"]
    assert "unreadable" in summary["branch"]["reason"]
    _assert_same_run(out, reference_dfn_off[0])


def test_a_parent_whose_static_start_failed_is_not_branched_from(models, tmp_path):
    # the static start's success can depend on the strengths, so the variant's might not fail
    start = ["--static-start-fraction", "0.5"]
    parent = tmp_path / "parent"
    parent_summary, _ = _simulate(models["dfn-on"], parent, "--branch-state-out",
                                  str(parent / BRANCH_FILE), *start)
    assert "error" in parent_summary["static_start"]
    summary, _ = _simulate(models["dfn-off"], tmp_path / "run", "--branch-from",
                           str(parent / BRANCH_FILE), *start)
    assert not summary["branch"]["taken"]
    assert "static start failed" in summary["branch"]["reason"]


def test_a_static_start_that_cannot_hold_falls_back_to_the_explicit_start(models, tmp_path,
                                                                          caplog):
    # this model with 1 % stiffer bonds: the first solve's active set predicts the first break
    # at 1.4 kN (6.5 km of roller travel; the hand-off's neighbour search once failed there with
    # a MemoryError), the start's set at 66.7 kN (2026-12-20), where a geometrically corrected
    # break comes before the start load; the explicit run from zero breaks first at 79 kN
    summary, _ = _simulate(models["stiffer"], tmp_path / "run", "--static-start-fraction", "0.95")
    assert "static solve" in summary["static_start"]["error"]
    assert any("running explicitly from zero" in r.getMessage() for r in caplog.records)
    assert summary["stop_reason"] == "post_peak"


def test_a_run_with_a_later_stop_is_a_prefix_and_the_replay_finds_its_end(models, tmp_path):
    # the premise of benchmarks/fidelity/stop_rule_replay.py: with one loading rate to the end,
    # a higher stop fraction only cuts the run short, at the record the replayed rule names
    import importlib.util

    from reliability_helpers import ROOT

    spec = importlib.util.spec_from_file_location(
        "stop_rule_replay", ROOT / "benchmarks" / "fidelity" / "stop_rule_replay.py")
    replay = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(replay)
    long_run, short_run = tmp_path / "long", tmp_path / "short"
    _simulate(models["dfn-on"], long_run, "--stop-fraction", "0.3")
    short_summary, _ = _simulate(models["dfn-on"], short_run, "--stop-fraction", "0.8")
    long_h = pd.read_csv(long_run / "history.csv")
    short_h = pd.read_csv(short_run / "history.csv")
    assert len(short_h) < len(long_h)
    pd.testing.assert_frame_equal(short_h, long_h.iloc[: len(short_h)])
    cut = replay.cut_run(long_run, tmp_path / "cut", stop_fraction=0.8, min_cracks=3)
    assert cut["explicit_steps"] == short_summary["steps"]
    for name in ("history.csv", "cracks.csv", "circles.csv"):
        assert (tmp_path / "cut" / name).read_text() == (short_run / name).read_text(), name


@pytest.mark.parametrize("variant, pause", [("dfn-on", "0.95"), ("dfn-on", "0.7"),
                                            ("dfn-off", "0.95")])
def test_a_run_continued_from_a_paused_run_ends_identical_to_one_from_the_start(
        models, parent_run, reference_dfn_off, tmp_path, variant, pause):
    # a calibration trial pauses once P_max is known; the study run of the same model goes on
    # from its end state, and takes the trial's branch point where the trial had passed it
    full_out, full_summary = parent_run if variant == "dfn-on" else reference_dfn_off
    paused = tmp_path / "paused"
    paused_summary, _ = _simulate(models[variant], paused, "--pause-fraction", pause,
                                  "--continuation-out", str(paused / "continuation.npz"),
                                  "--branch-state-out", str(paused / BRANCH_FILE))
    assert paused_summary["stop_reason"] == "paused"
    assert paused_summary["steps"] < full_summary["steps"]
    assert paused_summary["peak_load_N"] == full_summary["peak_load_N"]
    paused_h = pd.read_csv(paused / "history.csv")
    pd.testing.assert_frame_equal(paused_h, pd.read_csv(full_out / "history.csv")
                                  .iloc[: len(paused_h)])
    out = tmp_path / "continued"
    summary, _ = _simulate(models[variant], out, "--branch-from",
                           str(paused / "continuation.npz"),
                           "--branch-state-out", str(out / BRANCH_FILE))
    assert summary["branch"]["taken"], summary["branch"]
    assert summary["branch"]["step"] == int(paused_h["step"].iloc[-1])
    _assert_same_run(out, full_out)
    assert _summary(summary) == _summary(full_summary)
    # its branch point is the full run's: the trial's where the trial passed it (a weakened
    # bond broke before the pause), else its own
    ours, _, ours_info = read_branch_state(out / BRANCH_FILE)
    theirs, _, theirs_info = read_branch_state(full_out / BRANCH_FILE)
    assert int(ours["step_int"]) == int(theirs["step_int"]) == summary["branch_point"]["step"]
    assert ours_info["reason"] == theirs_info["reason"]
    weak_broke = bool(pd.read_csv(paused / "cracks.csv")["dfn_weakened"].any())
    assert ("from" in summary["branch_point"]) == weak_broke == (variant == "dfn-on")
    if variant == "dfn-on":  # and the DFN-off run branches from it as from the full run's
        child = tmp_path / "dfn-off"
        child_summary, _ = _simulate(models["dfn-off"], child, "--branch-from",
                                     str(out / BRANCH_FILE))
        assert child_summary["branch"]["taken"]
        _assert_same_run(child, reference_dfn_off[0])


def test_a_resumed_run_past_its_branch_point_keeps_the_one_it_wrote(models, parent_run,
                                                                   tmp_path, caplog):
    # killed after a weakened bond broke: the resumed run can not hold its branch point again,
    # and must not write a later one (a DFN-off run would decline it)
    import shutil
    from pathlib import Path

    parent_out, parent_summary = parent_run
    out = tmp_path / "run"
    ck = str(out) + ".ck"
    paused_summary, _ = _simulate(models["dfn-on"], out, "--pause-fraction", "0.95",
                                  "--branch-state-out", str(out / BRANCH_FILE),
                                  "--continuation-out", str(tmp_path / "end.npz"))
    assert paused_summary["stop_reason"] == "paused"
    # the end state as the run's own checkpoint (the same format): the run resumes from it
    Path(ck).mkdir(parents=True, exist_ok=True)
    shutil.copyfile(tmp_path / "end.npz", Path(ck) / "checkpoint.npz")
    before = (out / BRANCH_FILE).read_bytes()
    caplog.set_level("INFO", logger="egbm.dem.driver")
    summary, err = _simulate(models["dfn-on"], out, "--branch-state-out", str(out / BRANCH_FILE))
    assert any("resumed from" in r.getMessage() for r in caplog.records)
    assert (out / BRANCH_FILE).read_bytes() == before
    _assert_same_run(out, parent_out)
