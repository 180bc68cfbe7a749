"""The contact-law registry: a fourth law is one module plus one registration.

The test-only tension-softening bond of ``softbond_law.py`` runs in the engine against its
plain-Python reference curve and, registered with ``egbm --contact-law``, through
``egbm simulate`` on an SCB model.
"""

from __future__ import annotations

import json
import os
import pathlib
import subprocess
import sys

import numpy as np
import pandas as pd
import pytest

from egbm.dem import laws
from egbm.dem.engine import Simulation
from egbm.dem.model_file import load_model, model_from_arrays, save_model
from egbm.dem.testmodels import bonded_pairs

HERE = pathlib.Path(__file__).parent
sys.path.insert(0, str(HERE))
import softbond_law  # noqa: E402

R = 1e-4
E = 64e9
KNA = E / (2 * R) * 2 * R  # sb_kn x area, t = 1
TEN = 20e6
WC = 2e-7


@pytest.fixture
def softbond():
    laws.register(softbond_law.LAW)
    yield softbond_law
    laws.unregister(softbond_law.LAW)


def _softbond_pair():
    base = bonded_pairs([[0, 0], [2 * R, 0]], [R, R], [0], [1])
    arrays = {k: v for k, v in base.arrays().items() if not k.startswith(("pb_", "sj_"))}
    arrays.update(contact_model=np.array([softbond_law.CODE], np.int8),
                  sb_kn=np.array([E / (2 * R)]), sb_radius=np.array([R]),
                  sb_ten=np.array([TEN]), sb_wc=np.array([WC]))
    return model_from_arrays(dict(arrays, thickness=1.0, meta_json="{}"))


def test_softening_bond_follows_its_reference_curve(softbond):
    model = _softbond_pair()
    sim = Simulation(model, damping=0.0, dt_safety=0.4, fixed=[True, True])
    v = 4e-3  # about 300 steps to the peak
    sim.set_particle_velocity(1, (v, 0.0))
    openings, forces = [], []
    for _ in range(4000):
        sim.run(5)
        openings.append(sim.contact_history("softbond_opening")[0])
        forces.append(sim.contact_history("softbond_fn")[0])
        if sim.broken_count():
            break
    area = 2 * R
    expected = [softbond.bond_force(u, KNA, TEN * area, WC)[0] for u in openings]
    np.testing.assert_allclose(forces, expected, rtol=1e-9, atol=1e-9 * TEN * area)
    # it softened before it broke, and broke at u_peak + w_c
    assert min(forces) == pytest.approx(-TEN * area, rel=2e-3)
    assert sim.broken_count() == 1
    u_break = TEN * area / KNA + WC
    assert openings[-1] == pytest.approx(u_break, abs=v * sim.dt * 5)
    # the gap measured from the positions is the law's opening (the contact is evaluated at
    # x^n, the particles then move one more step)
    assert sim.pos[1, 0] - 2 * R - v * sim.dt == pytest.approx(openings[-1], rel=1e-6)
    rows = sim.crack_rows(sim.breaks_since(0))
    assert [r["kind"] for r in rows] == ["softening"]


def test_model_file_refuses_an_unregistered_law(tmp_path, softbond):
    path = tmp_path / "soft.npz"
    save_model(path, **_softbond_pair().arrays(), meta_json="{}")
    laws.unregister(softbond.LAW)
    try:
        with pytest.raises(ValueError, match=r"soft\.npz.*unknown keys \['sb_kn'"):
            load_model(path)
    finally:
        laws.register(softbond.LAW)


def test_register_refuses_a_clash():
    clash = softbond_law.LAW.__class__(**{**softbond_law.LAW.__dict__, "code": 1})
    with pytest.raises(ValueError, match="clashes with the registered 'pbond'"):
        laws.register(clash)


def _small_scb_arrays(tmp_path):
    """A few-hundred-particle SCB model (R_min 0.7 mm), as a dict for save_model."""
    from egbm.specimen import build_vgbm, make_packing
    from egbm.specimen.params import table_a1

    pk = make_packing(r_min=0.7e-3, r_max=1.4e-3, radius=25e-3, notch_length=12.5e-3,
                      notch_width=3e-3, seed=3)
    path = tmp_path / "small.npz"
    sizes = {m: {"mu": float(np.log(5e-3)), "sigma": 0.3}
             for m in ("quartz", "kfeldspar", "plagioclase", "biotite")}
    build_vgbm(path, packing=pk, composition={"quartz": 52, "kfeldspar": 25,
                                              "plagioclase": 15, "biotite": 8},
               grain_size_stats=sizes, params=table_a1(), dfn_stats=None,
               dfn={"enabled": False}, seed=5, specimen="TINY", span=30e-3)
    model = load_model(path)
    return dict(model.arrays(), thickness=model.thickness, meta_json=json.dumps(model.meta))


def test_softening_bond_runs_through_egbm_simulate(tmp_path, softbond):
    """The small SCB model with every parallel bond replaced by a softening bond."""
    arrays = _small_scb_arrays(tmp_path)
    pb = arrays["contact_model"] == 1
    rbar = arrays["pb_radius"]
    arrays.update(sb_kn=np.where(pb, arrays["pb_kn"], 0.0), sb_radius=np.where(pb, rbar, 0.0),
                  sb_ten=np.where(pb, 2e6, 0.0), sb_wc=np.where(pb, 1e-6, 0.0))
    arrays["contact_model"] = np.where(pb, softbond.CODE, arrays["contact_model"]).astype(np.int8)
    for key in [k for k in arrays if k.startswith("pb_")]:
        del arrays[key]
    model = tmp_path / "soft_scb.npz"
    save_model(model, **arrays)
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(
        [str(HERE), os.environ.get("PYTHONPATH", "")]))
    out = tmp_path / "run"
    cmd = [sys.executable, "-m", "egbm.cli", "--contact-law", "softbond_law", "simulate",
           str(model), "--experiment", "scb", "--out", str(out), "--rate-m-s", "0.5",
           "--ramp-transits", "1", "--max-steps", "3000", "--record-every", "100",
           "--no-circles"]
    done = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr[-3000:]
    summary = json.loads((out / "summary.json").read_text())
    assert summary["steps"] > 0 and summary["peak_load_N"] > 0
    cracks = pd.read_csv(out / "cracks.csv")
    assert len(cracks) > 0
    assert set(cracks["kind"]) <= {"softening", "intergranular"}
    assert "softening" in set(cracks["kind"])
    history = pd.read_csv(out / "history.csv")
    assert np.all(np.isfinite(history["strain_J"]))


def test_a_law_key_set_as_an_attribute_reaches_the_engine():
    """Calibration scales strengths by assigning model.pb_ten: the engine must see it."""
    from egbm.dem.kernels import K_TENA

    model = bonded_pairs([[0, 0], [2 * R, 0]], [R, R], [0], [1], ten=10e6)
    model.pb_ten = model.pb_ten * 3.0
    assert model.contact_field("pb_ten")[0] == pytest.approx(30e6)
    sim = Simulation(model, damping=0.0)
    assert sim.kp[0, K_TENA] == pytest.approx(30e6 * 2 * R)
