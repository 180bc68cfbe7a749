import json

import numpy as np
import pytest

from egbm.analysis.run import analyse_run
from egbm.analysis.runio import load_model_info, load_run
from egbm.analysis.stress import circle_stress_profiles
from egbm.analysis.synthetic import write_synthetic_case
from egbm.analysis.toughness import scb_fracture_toughness


def test_run_result_on_synthetic_run(synthetic_case):
    run_dir, model = synthetic_case
    res = analyse_run(run_dir, model=model)
    assert res["specimen"] == "EGBM-4" and res["kind"] == "image" and res["alpha_m"] == 0.8
    assert res["peak_load_N"] == pytest.approx(5.0e4)
    assert res["k_ic_Pa_sqrt_m"] == pytest.approx(
        scb_fracture_toughness(5.0e4, radius=5e-3, thickness=1.0, notch=2.5e-3, span=6e-3)
    )
    # the relaxation break at step 1 (far from the notch) is skipped; loading breaks start at 0.6 P_max
    assert res["n_ignored_low_load"] == 1
    assert res["crack_initiation_threshold"] == pytest.approx(0.6, abs=0.01)
    assert res["first_crack_distance_m"] < 0.5e-3
    assert res["main_crack"]["touches_notch"]
    assert 1.0 <= res["main_crack"]["tortuosity"] < 1.3
    assert res["n_cracks"] == sum(
        res[f"n_{t}"] for t in ("intra_tensile", "intra_shear", "inter_tensile", "inter_shear")
    )
    assert res["quasi_static"]["passed"] is True
    info = load_model_info(model)
    cracks = load_run(run_dir).cracks
    quartz = cracks[(cracks.kind == "intragranular") & (cracks.mineral_i == 1)]
    assert res["n_intra_quartz"] == len(quartz)
    assert res["n_intra_quartz_weakened"] == int(quartz.dfn_weakened.sum())
    assert info.dfn_weakened.any()
    json.dumps(res, allow_nan=False)  # strict JSON: no NaN


def test_quasi_static_failure_is_reported(tmp_path):
    run_dir, model = write_synthetic_case(tmp_path, support_mismatch=-0.05)
    qs = analyse_run(run_dir, model=model)["quasi_static"]
    assert qs["rel_diff"] == pytest.approx(0.05) and qs["passed"] is False


def test_circle_profiles_follow_load_levels(synthetic_case):
    run = load_run(synthetic_case[0])
    prof = circle_stress_profiles(
        run.circles, run.circle_layout, run.history, load_fractions=(0.5, 1.0)
    )
    assert set(prof["column"]) == {
        "left_support",
        "notch_left",
        "notch",
        "notch_right",
        "right_support",
    }
    half = prof[prof.load_fraction == 0.5].set_index("circle")["syy_Pa"]
    full = prof[prof.load_fraction == 1.0].set_index("circle")["syy_Pa"]
    # the synthetic stresses scale with the load: half the load, half the stress
    np.testing.assert_allclose(half, 0.5 * full, rtol=1e-9)
    assert (prof[prof.load_fraction == 1.0]["load_N"] == 5.0e4).all()


def test_cli_run_writes_json_and_rejects_bad_input(synthetic_case, tmp_path, capsys, egbm_cli):
    run_dir, model = synthetic_case
    out = tmp_path / "res.json"
    assert (
        egbm_cli(
            [
                "analyse",
                "run",
                str(run_dir),
                "--model",
                str(model),
                "--out",
                str(out),
                "--tag",
                "variant=dfn_on",
                "--tag",
                "alpha_m=0.8",
            ]
        )
        == 0
    )
    data = json.loads(out.read_text())
    assert data["tags"] == {"variant": "dfn_on", "alpha_m": 0.8}
    # without a model the geometry must be given; then it matches the model's
    out2 = tmp_path / "res2.json"
    assert egbm_cli(["analyse", "run", str(run_dir), "--out", str(out2)]) == 2
    assert "geometry" in capsys.readouterr().err and not out2.exists()
    assert (
        egbm_cli(
            [
                "analyse",
                "run",
                str(run_dir),
                "--out",
                str(out2),
                "--radius-mm",
                "5",
                "--notch-mm",
                "2.5",
                "--span-mm",
                "6",
                "--thickness-m",
                "1",
            ]
        )
        == 0
    )
    assert json.loads(out2.read_text())["k_ic_Pa_sqrt_m"] == pytest.approx(data["k_ic_Pa_sqrt_m"])


def test_wrong_model_format_is_refused(tmp_path):
    path = tmp_path / "m.npz"
    np.savez(
        path,
        format=np.array("other"),
        format_version=np.array(2),
        thickness=np.array(1.0),
        meta_json=np.array("{}"),
        particle_pos=np.zeros((1, 2)),
        particle_radius=np.ones(1),
        particle_mineral=np.ones(1),
        contact_i=np.zeros(0),
        contact_j=np.zeros(0),
        contact_model=np.zeros(0),
    )
    # the one format floor refuses it as the DEM stage's reader does
    with pytest.raises(ValueError, match="format is 'other', expected 'egbm-model'"):
        load_model_info(path)


def test_cli_path_distance_of_a_run_with_itself_is_zero(synthetic_case, tmp_path, egbm_cli):
    run_dir, model = synthetic_case
    res = tmp_path / "r.json"
    assert egbm_cli(["analyse", "run", str(run_dir), "--model", str(model), "--out", str(res)]) == 0
    out = tmp_path / "d.json"
    assert egbm_cli(["analyse", "path-distance", str(res), str(res), "--out", str(out)]) == 0
    assert json.loads(out.read_text())["hausdorff_m"] == 0.0


def test_synthetic_model_passes_the_model_file_validator(synthetic_case):
    model_file = pytest.importorskip("egbm.dem.model_file")
    model = model_file.load_model(synthetic_case[1])
    assert model.n_particles == load_model_info(synthetic_case[1]).particle_pos.shape[0]
