"""UCS stress/strain and modulus fit; calibration search and model scaling."""

from __future__ import annotations

import numpy as np
import pytest
import yaml

from egbm.experiments.calibration import (
    CalibrationError,
    apply_calibration,
    before_after_table,
    calibrate,
    params_to_config,
    scale_model,
    scale_params,
    secant_search,
)
from egbm.experiments.ucs import UCSExperiment, stress_strain, ucs_and_modulus
from egbm.specimen.params import params_from_config, table_a1
from egbm.specimen.ucs import random_voronoi_grains


def test_stress_strain_conversion():
    stress, strain = stress_strain([5e6], [1e-4], width=0.05, height=0.1, thickness=1.0)
    assert stress[0] == pytest.approx(1e8) and strain[0] == pytest.approx(1e-3)
    with pytest.raises(ValueError):
        stress_strain([1.0], [1.0], width=0.0, height=0.1)


def test_modulus_fit_on_a_synthetic_curve():
    e_true, ucs = 40e9, 150e6
    strain = np.linspace(0, 6e-3, 400)
    seat = 2e-4  # seating offset: stress starts late
    lin = e_true * np.maximum(strain - seat, 0.0)
    knee = 0.6 * ucs  # linear up to 60 % of UCS, then a parabola to the peak, then a drop
    e_knee = seat + knee / e_true
    e_peak = e_knee + 2 * (ucs - knee) / e_true  # slope continuous at the knee
    u = np.clip((strain - e_knee) / (e_peak - e_knee), 0, 1)
    stress = np.where(strain < e_knee, lin, knee + (ucs - knee) * (2 * u - u**2))
    stress[strain > e_peak + 2e-4] = 0.5 * ucs
    out = ucs_and_modulus(stress, strain)
    assert out["ucs_Pa"] == pytest.approx(stress.max())
    assert out["youngs_modulus_Pa"] == pytest.approx(e_true, rel=1e-6)
    assert out["secant_modulus_Pa"] == pytest.approx(e_true, rel=0.02)


def test_ucs_platens_enclose_the_specimen(small_model):
    exp = UCSExperiment(rate=0.2)
    top, bottom = exp.boundaries(small_model)
    p, r = small_model.particle_pos, small_model.particle_radius
    assert top.point[1] == pytest.approx((p[:, 1] + r).max())
    assert bottom.point[1] == pytest.approx((p[:, 1] - r).min())
    assert top.velocity[1] < 0 < bottom.velocity[1]


def test_random_grains_follow_the_composition():
    rng = np.random.default_rng(0)
    pos = np.column_stack([rng.uniform(-0.025, 0.025, 20000), rng.uniform(0, 0.1, 20000)])
    g = random_voronoi_grains(pos, np.full(20000, 1e-4), width=0.05, height=0.1,
                              grain_diameter=2e-3, composition={"quartz": 60, "biotite": 40},
                              seed=1)
    share = np.mean(g["cell_mineral"] == 1)
    assert 0.55 < share < 0.65 and set(np.unique(g["mineral"])) == {1, 4}
    again = random_voronoi_grains(pos, np.full(20000, 1e-4), width=0.05, height=0.1,
                                  grain_diameter=2e-3, composition={"quartz": 60, "biotite": 40},
                                  seed=1)
    assert np.array_equal(g["grain"], again["grain"])


def _mocked_toughness(gain, calls):
    """A deterministic monotone stand-in for an SCB run: about proportional to the strength
    factor, with an offset and curvature like a real run."""
    def k_ic(s):
        calls.append(s)
        return gain * (1.1e6 * s + 0.05e6 * s**2 - 0.02e6)
    return k_ic


@pytest.mark.parametrize("gain", [0.5, 2.5], ids=["target-above-start", "target-below-start"])
def test_secant_search_meets_the_target_from_below_and_from_above(gain):
    calls = []
    k_ic = _mocked_toughness(gain, calls)
    out = secant_search(k_ic, 1.279e6, tolerance=0.01, max_evaluations=6)
    start_value = out["evaluations"][0]["value"]
    assert (start_value < 1.279e6) == (gain < 1)  # the two cases start on opposite sides
    assert out["converged"] and len(calls) <= 4
    assert abs(k_ic(out["x"]) - 1.279e6) <= 0.01 * 1.279e6


def test_secant_search_takes_two_trials_on_a_proportional_response():
    calls = []
    out = secant_search(lambda s: calls.append(s) or 0.679e6 * s, 1.279e6, tolerance=0.01)
    assert out["converged"] and len(calls) == 2
    assert out["x"] == pytest.approx(1.279 / 0.679)


def test_secant_search_names_the_target_and_trials_when_it_cannot_bracket():
    # a response that saturates below the target can never be bracketed
    with pytest.raises(CalibrationError, match=r"K_IC target 1\.279 MPa m\^0\.5 not bracketed "
                                               r"after 4 trials \(x=1: 0\.5"):
        secant_search(lambda s: 0.6e6 * s / (s + 0.2), 1.279e6, max_evaluations=4)


def test_secant_search_keeps_the_closest_trial_when_bracketed_but_not_converged():
    # a step response: bracketed after two trials, never within 1 %
    out = secant_search(lambda s: 1.0e6 if s < 1.5 else 1.6e6, 1.279e6, max_evaluations=3)
    assert out["bracketed"] and not out["converged"] and len(out["evaluations"]) == 3


def test_calibrate_sets_the_modulus_factor_from_e():
    def k_ic_of(s, m):
        return 0.9e6 * s * m**0.1

    def modulus_of(s, m):
        return {"youngs_modulus_Pa": 30e9 * m, "ucs_Pa": 120e6 * s}

    res = calibrate(k_ic_of=k_ic_of, k_ic_target=1.279e6, modulus_of=modulus_of,
                    youngs_modulus_target=45e9, ucs_target=150e6, tolerance=0.002)
    assert res["modulus_factor"] == pytest.approx(1.5)
    assert res["converged"] and res["after"]["youngs_modulus_Pa"] == pytest.approx(45e9)
    table = before_after_table(res)
    kic = table.set_index("quantity").loc["K_IC"]
    assert kic["before"] == pytest.approx(0.9) and abs(kic["rel_error_after"]) <= 0.002
    from egbm.experiments.calibration import _targets_met

    met = _targets_met(res, 0.002)
    assert met["k_ic"]["met"] and met["youngs_modulus"]["met"]
    # UCS is reported against its target, not searched: 120 MPa x s misses 150 MPa here
    assert not met["ucs"]["searched"]
    assert met["ucs"]["rel_error"] == pytest.approx(120e6 * res["strength_factor"] / 150e6 - 1)


def test_scaling_is_linear_and_round_trips(small_model):
    scaled = scale_model(small_model, strength_factor=1.5, modulus_factor=0.5)
    pb = small_model.contact_model == 1
    assert np.allclose(scaled.pb_ten[pb], 1.5 * small_model.pb_ten[pb])
    assert np.allclose(scaled.sj_coh, 1.5 * small_model.sj_coh)
    assert np.allclose(scaled.contact_kn, 0.5 * small_model.contact_kn)
    assert np.array_equal(small_model.pb_ten, small_model.copy().pb_ten)  # original untouched
    params = scale_params(table_a1(), strength_factor=2.0, modulus_factor=1.0)
    block = yaml.safe_load(yaml.safe_dump(params_to_config(params)))
    back = params_from_config(block)
    assert back["minerals"]["quartz"]["pb_tensile"] == pytest.approx(78.2e6)
    assert back["smooth_joint"]["cohesion"] == pytest.approx(26e6)


def test_calibrate_from_config_writes_a_usable_parameter_set(small_model_path, tmp_path):
    import json

    from egbm.dem.model_file import load_model
    from egbm.experiments import get_experiment
    from egbm.experiments.calibration import calibrate_from_config, params_for_config

    micro = params_to_config(table_a1())
    cfg = {"microparameters": dict(micro, parameter_set="table_a1"),
           "calibration": {"k_ic_target_mpa_sqrt_m": 1.2, "tolerance": 0.01, "max_runs": 3,
                           "trial_stop_fraction": 0.7}}
    experiment = get_experiment("scb", rate=0.1, ramp_transits=1.0, max_disp=0.05e-3,
                                roller_radius=2e-3, stop_fraction=0.2)
    try:
        res = calibrate_from_config(cfg, model=small_model_path, out=tmp_path / "cal",
                                    experiment=experiment, run_kwargs={"record_every": 25},
                                    specimen="TINY")
    except CalibrationError as exc:  # allowed: the tiny model's P_max is noisy in the factor
        assert "not bracketed after 3 trials" in str(exc)
        pytest.skip(f"tiny model not bracketed: {exc}")
    evals = res["k_ic_search"]["evaluations"]
    assert evals[0]["x"] == 1.0 and 1 <= len(evals) <= 3  # 1: factor 1 already within 1 %
    best = min(evals, key=lambda e: abs(e["value"] - 1.2e6))
    assert res["strength_factor"] == best["x"]
    assert res["before"]["k_ic_Pa_sqrt_m"] == evals[0]["value"]
    assert {"parameters.yaml", "calibration.csv", "calibration.md", "calibration.json"} <= {
        p.name for p in (tmp_path / "cal").iterdir()}
    record = json.loads((tmp_path / "cal" / "calibration.json").read_text())
    assert record["specimen"] == "TINY" and record["target"]["k_ic_mpa_sqrt_m"] == 1.2
    assert [t["strength_factor"] for t in record["trials"]] == [e["x"] for e in evals]
    assert all(t["peak_load_N"] > 0 for t in record["trials"])
    assert record["tolerance_met"] == (abs(record["rel_error"]) <= 0.01)
    cfg2 = dict(cfg, microparameters={"parameter_set": str(tmp_path / "cal" / "parameters.yaml")})
    calibrated = params_for_config(cfg2)
    assert calibrated["smooth_joint"]["tensile"] == pytest.approx(14e6 * res["strength_factor"])
    # the study model: the built model with the recorded factors applied
    apply_calibration(small_model_path, tmp_path / "study.npz",
                      calibration=tmp_path / "cal" / "calibration.json")
    base, study = load_model(small_model_path), load_model(tmp_path / "study.npz")
    assert np.allclose(study.pb_ten, base.pb_ten * res["strength_factor"])
    assert np.array_equal(study.contact_kn, base.contact_kn)
    # the study run of that model continues from the chosen trial's pause and ends with the
    # files of a run from the start
    from egbm.dem.driver import run_simulation

    chosen = record["study_continuation"]["run"]
    assert next(t for t in record["trials"] if t["run"] == chosen)["stop_reason"] == "paused"
    runs = {}
    for name, branch in (("start", None), ("continued", tmp_path / "cal" / "continuation.npz")):
        out = tmp_path / name
        runs[name] = run_simulation(study, experiment, record_every=25, out_dir=out,
                                    branch_from=branch, branch_state_out=out / "branch.npz")
    continued = runs["continued"].summary
    assert continued["branch"]["taken"], continued["branch"]
    assert 0 < continued["branch"]["step"] < continued["steps"] == runs["start"].summary["steps"]
    for name in ("history.csv", "cracks.csv", "circles.csv"):
        assert (tmp_path / "continued" / name).read_bytes() == (
            tmp_path / "start" / name).read_bytes(), name


def test_apply_calibration_rejects_a_bad_record(small_model_path, tmp_path):
    bad = tmp_path / "calibration.json"
    bad.write_text('{"strength_factor": -1, "modulus_factor": 1}')
    with pytest.raises(ValueError, match=r"calibration.json: strength_factor: expected a positive"):
        apply_calibration(small_model_path, tmp_path / "x.npz", calibration=bad)
