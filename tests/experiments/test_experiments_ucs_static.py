"""The UCS test's static start (``ucs.static_start_fraction``; egbm.dem.static with
:class:`egbm.experiments.ucs.UCSExperiment`), each check against an independent calculation:
the explicit run of the same specimen from zero.

The specimen: 12 x 24 mm, radii 0.25-0.5 mm (527 particles), random Voronoi grains of 2 mm,
Table A1, between frictionless platens closing at 0.0125 m/s: both runs take about 3 s. The
first-break check of the start's active set has its own 923-particle specimen (about 6 s).
"""

from __future__ import annotations

import json
from types import SimpleNamespace

import numpy as np
import pandas as pd
import pytest
import scipy.sparse as sp

from egbm.cli import main
from egbm.dem import static
from egbm.settings import RunSettings
from egbm.specimen.params import table_a1
from egbm.specimen.ucs import build_ucs_model

RATE = 0.0125  # m/s
NUMERICS = ["--damping-memory-transits", "3", "--mass-scaling-quantile", "0.5",
            "--dt-safety", "0.8", "--no-progress"]


@pytest.fixture(scope="module")
def ucs_runs(tmp_path_factory):
    folder = tmp_path_factory.mktemp("ucs_static")
    model = folder / "ucs.npz"
    meta = build_ucs_model(model, params=table_a1(), width=12e-3, height=24e-3, r_min=0.25e-3,
                           grain_diameter=2e-3, seed=5,
                           composition={"quartz": 44, "kfeldspar": 27, "plagioclase": 19,
                                        "biotite": 10})
    runs = {"meta": meta}
    for name, fraction in (("zero", "0"), ("static", "0.95")):
        out = folder / name
        rc = main(["simulate", str(model), "--experiment", "ucs", "--out", str(out),
                   "--rate-m-s", str(RATE), "--static-start-fraction", fraction,
                   "--checkpoint-dir", str(folder / f"{name}.ck"), *NUMERICS])
        assert rc == 0
        runs[name] = (json.loads((out / "summary.json").read_text()),
                      pd.read_csv(out / "history.csv"), pd.read_csv(out / "cracks.csv"))
    return runs


def test_the_ucs_genesis_seats_its_floaters(ucs_runs):
    packing = ucs_runs["meta"]["packing"]
    assert packing["unconnected_particles"] == 0
    assert packing["floater_rounds"] >= 1
    assert 0.0 <= packing["floater_fraction"] < 0.05


def test_the_static_stiffness_is_the_explicit_slope(ucs_runs):
    summary, _, _ = ucs_runs["static"]
    _, hist, _ = ucs_runs["zero"]
    start = summary["static_start"]
    first = hist[hist.broken > 0].iloc[0]
    band = hist[(hist.step < first.step) & (hist.load_N > 0.3 * first.load_N)
                & (hist.load_N < 0.8 * first.load_N)]
    assert len(band) >= 10
    slope = np.polyfit(band.disp_m, band.load_N, 1)[0]
    assert start["stiffness_N_m"] == pytest.approx(slope, rel=0.01)


def test_the_first_break_is_predicted_within_one_percent_at_the_same_contact(ucs_runs):
    start = ucs_runs["static"][0]["static_start"]
    cracks = ucs_runs["zero"][2]
    first = cracks.iloc[0]
    assert start["p1_N"] == pytest.approx(first.load_N, rel=0.01)
    predicted = start["first_break"]
    assert {predicted["particle_i"], predicted["particle_j"]} == {int(first.particle_i),
                                                                  int(first.particle_j)}


def test_the_hand_off_is_in_equilibrium_and_rejoins_the_explicit_curve(ucs_runs):
    summary, hist, _ = ucs_runs["static"]
    start = summary["static_start"]
    assert start["unbalanced_force_ratio"] < 1e-2
    _, zero, _ = ucs_runs["zero"]
    # after the first record of the explicit part, the load at each closure is that of the
    # run from zero (the explicit run's own rate lag, 1 % of the load at this rate)
    after = hist[(hist.step > start["start_step"] + 200) & (hist.broken == 0)]
    assert len(after) >= 1
    reference = np.interp(after.disp_m, zero.disp_m, zero.load_N)
    np.testing.assert_allclose(after.load_N, reference, rtol=2e-3)


def test_the_static_modulus_is_reported_beside_the_tangent_modulus(ucs_runs):
    summary, _, _ = ucs_runs["static"]
    ucs = summary["ucs"]
    width, height = ucs["width_m"], ucs["height_m"]
    expected = summary["static_start"]["stiffness_N_m"] * height / (width * ucs["thickness_m"])
    assert ucs["static_youngs_modulus_Pa"] == pytest.approx(expected, rel=1e-12)
    assert "static_youngs_modulus_Pa" not in ucs_runs["zero"][0]["ucs"]


def test_the_static_start_saves_explicit_steps(ucs_runs):
    assert ucs_runs["static"][0]["steps"] < ucs_runs["zero"][0]["steps"]


def test_p1_comes_from_the_start_set_where_the_first_solve_settles_too_soft(tmp_path):
    # 16 x 32 mm, 923 particles: the first solve keeps slides an iteration far from the answer
    # marked and predicts P1 = 118.7 kN; the start's active set gives 165.2 kN, and the
    # explicit run from zero breaks first at 164.7 kN (2026-12-20)
    model = tmp_path / "ucs.npz"
    build_ucs_model(model, params=table_a1(), width=16e-3, height=32e-3, r_min=0.25e-3,
                    grain_diameter=2e-3, seed=11,
                    composition={"quartz": 44, "kfeldspar": 27, "plagioclase": 19,
                                 "biotite": 10})
    runs = {}
    for name, fraction, steps in (("zero", "0", "21000"), ("static", "0.95", "400")):
        out = tmp_path / name
        rc = main(["simulate", str(model), "--experiment", "ucs", "--out", str(out),
                   "--rate-m-s", str(RATE), "--static-start-fraction", fraction,
                   "--max-steps", steps, "--checkpoint-dir", str(tmp_path / f"{name}.ck"),
                   *NUMERICS])
        assert rc == 0
        runs[name] = out
    start = json.loads((runs["static"] / "summary.json").read_text())["static_start"]
    cracks = pd.read_csv(runs["zero"] / "cracks.csv")
    first = float(cracks.load_N.iloc[0])
    assert start["p1_N"] == pytest.approx(first, rel=0.01)
    # the predicted contact breaks in the run from zero within that 1 % of the first break
    predicted = {start["first_break"]["particle_i"], start["first_break"]["particle_j"]}
    early = cracks[cracks.load_N <= 1.01 * first]
    assert any({int(i), int(j)} == predicted for i, j in zip(early.particle_i,
                                                              early.particle_j))


def test_the_ucs_static_start_is_its_own_setting():
    assert RunSettings.for_ucs({}).static_start_fraction is None
    cfg = {"loading": {"static_start_fraction": 0.95}, "ucs": {"static_start_fraction": 0.8}}
    assert RunSettings.for_ucs(cfg).static_start_fraction == 0.8
    assert RunSettings.for_ucs({"ucs": {"static_start_fraction": False}}) \
        .static_start_fraction is None
    assert RunSettings.for_ucs({"loading": {"static_start_fraction": 0.95}}) \
        .static_start_fraction is None


# ------------------------------------------------------------------ the solver's mechanisms
def _rows(node_i, node_j, k):
    """The rows' graph as _sliding_modes reads it: end nodes and stiffness."""
    return SimpleNamespace(node_i=np.asarray(node_i), node_j=np.asarray(node_j),
                           k=np.asarray(k, float))


def test_a_cluster_between_frictionless_walls_slides_and_a_wall_spring_holds_it():
    # particles 0-1-2 in a chain of x springs: a free x translation (energy 0); a spring
    # from particle 2 to a boundary node (3) holds it
    rows = _rows([0, 1], [1, 2], [1e9, 1e9])
    active = np.ones(2, bool)
    k = np.zeros((12, 12))
    for i, j in ((0, 1), (1, 2)):
        for a, b_, s in ((i, i, 1), (j, j, 1), (i, j, -1), (j, i, -1)):
            k[3 * a, 3 * b_] += s * 1e9
    for p in range(3):
        k[3 * p + 1, 3 * p + 1] = 1e9  # y held (its own spring to ground)
        k[3 * p + 2, 3 * p + 2] = 1e3
    fixed = np.zeros(12, bool)
    fixed[9:] = True
    slides = static._sliding_modes(rows, active, sp.csc_matrix(k), fixed, 3)
    assert [list(d) for d in slides] == [[0, 3, 6]]
    k[6, 6] += 1e9  # particle 2 to the wall
    assert static._sliding_modes(rows, active, sp.csc_matrix(k), fixed, 3) == []


def test_a_slide_the_load_drives_is_an_error_that_names_the_particles():
    sim = SimpleNamespace(_perm=np.array([7, 8, 9]))
    slides = [np.array([0, 3, 6])]
    free = np.arange(9)
    balanced = np.zeros((9, 2))
    balanced[[0, 3], 0] = 1.0, -1.0
    static._check_sliding_unloaded(sim, slides, free, balanced, 12)  # net 0: no error
    pushed = balanced.copy()
    pushed[6, 0] = 0.5
    with pytest.raises(static.StaticSolveError, match=r"pushed along its free slide.*\[7, 8, 9\]: a mechanism"):
        static._check_sliding_unloaded(sim, slides, free, pushed, 12)


def test_a_rolling_mode_gets_a_spring_on_that_mode_only():
    # one particle on one contact: normal along x, shear along y through the contact point
    # at x = r (u_y + r theta): rank 2, the null mode rolls about the contact point
    r = 1e-3
    n_vec = np.array([1.0, 0.0, 0.0])
    s_vec = np.array([0.0, 1.0, r])
    block = 1e9 * (np.outer(n_vec, n_vec) + np.outer(s_vec, s_vec))
    kmat = sp.csc_matrix(block)
    regular, rolling = static._pin_local_modes(kmat, np.zeros(3, bool), 1)
    assert list(rolling) == [0]
    null = np.array([0.0, -r, 1.0]) / np.hypot(r, 1.0)
    dense = regular.toarray()
    assert np.linalg.matrix_rank(dense) == 3
    # unchanged on the contact's own motions, stiff on the rolling mode
    np.testing.assert_allclose(dense @ n_vec, block @ n_vec, rtol=1e-12)
    np.testing.assert_allclose(dense @ s_vec, block @ s_vec, rtol=1e-9)
    assert null @ dense @ null == pytest.approx(np.abs(block).max(), rel=1e-9)
    full, none = static._pin_local_modes(sp.csc_matrix(block + 1e9 * np.eye(3)),
                                         np.zeros(3, bool), 1)
    assert none.size == 0
