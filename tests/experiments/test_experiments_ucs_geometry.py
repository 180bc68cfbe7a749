"""UCS stress and strain use the specimen's declared geometry; the boundary contact modulus is
a setting; a run too short for two history rows ends with a clear error."""

import json

import numpy as np
import pytest

from egbm.cli import main
from egbm.dem.model_file import load_model
from egbm.experiments import get_experiment
from egbm.specimen.params import table_a1
from egbm.specimen.ucs import build_ucs_model


@pytest.fixture(scope="module")
def ucs_model_path(tmp_path_factory):
    out = tmp_path_factory.mktemp("ucs") / "ucs.npz"
    build_ucs_model(out, params=table_a1(), width=8e-3, height=16e-3, r_min=0.25e-3,
                    grain_diameter=3e-3, composition={"quartz": 60, "kfeldspar": 40}, seed=2)
    return out


def test_geometry_is_the_declared_one_not_the_outline(ucs_model_path):
    model = load_model(ucs_model_path)
    exp = get_experiment("ucs")
    assert exp.geometry(model)[:2] == (pytest.approx(8e-3), pytest.approx(16e-3))
    model.meta["geometry"] = {"width_m": 9e-3, "height_m": 17e-3}  # declared != outline
    assert exp.geometry(model)[:2] == (9e-3, 17e-3)
    del model.meta["geometry"]  # nothing declared: the particles' outline
    x0, x1, y0, y1 = exp.extent(model)
    assert exp.geometry(model)[:2] == (x1 - x0, y1 - y0)


def test_boundary_modulus_sets_the_platen_stiffness(ucs_model_path):
    model = load_model(ucs_model_path)
    soft = get_experiment("ucs", platen_emod=10e9).boundaries(model)
    stiff = get_experiment("ucs", platen_emod=40e9).boundaries(model)
    assert stiff[0].row(1.0)[7] == pytest.approx(4 * soft[0].row(1.0)[7])  # k_n = 2 t E*
    assert soft[0].row(1.0)[7] == pytest.approx(2 * 1.0 * 10e9)


def test_a_one_row_ucs_run_ends_with_a_clear_error(ucs_model_path, tmp_path, capsys):
    out = tmp_path / "run"
    rc = main(["simulate", str(ucs_model_path), "--experiment", "ucs", "--out", str(out),
               "--max-steps", "100", "--record-every", "100", "--rate-m-s", "0.2"])
    err = capsys.readouterr().err
    assert rc == 2
    assert "history row" in err and "Traceback" not in err
    assert not (out / "summary.json").exists()


def test_ucs_run_reports_stress_on_the_declared_width(ucs_model_path, tmp_path):
    out = tmp_path / "run"
    rc = main(["simulate", str(ucs_model_path), "--experiment", "ucs", "--out", str(out),
               "--max-steps", "400", "--record-every", "100", "--rate-m-s", "0.2"])
    assert rc == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["ucs"]["width_m"] == pytest.approx(8e-3)
    assert np.isfinite(summary["ucs"]["ucs_Pa"])
