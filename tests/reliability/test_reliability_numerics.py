"""Hard numerical cases, end to end: models from the egbm.specimen builders, short SCB runs
through the experiments API, and the checks of ``assert_physical`` (finite, no energy created,
no particle escapes its bounding box by more than three radii).

The engine-level versions of some cases live in tests/dem; these go through the builders and
the SCB experiment as the workflow does.
"""

from __future__ import annotations

import logging

import numpy as np
import pytest
from reliability_helpers import (
    COMPOSITION,
    NOTCH,
    ROLLER,
    SPAN,
    assert_physical,
    egbm_model,
    grain_raster,
    mixed_mineral,
    packing,
    scb,
    to_model,
    vgbm_model,
)

from egbm.specimen import table_a1


def test_alpha_zero_unbonds_the_weakened_bonds_and_runs_stably():
    model = vgbm_model(dfn={"enabled": True, "alpha_m": 0.0, "minerals": ["quartz"]})
    weak = model.dfn_weakened
    assert weak.sum() >= 5
    assert np.all(model.contact_model[weak] == 0)  # alpha_m = 0: no strength left, plain contacts
    result = scb(model)
    assert_physical(result, model)
    assert result.history["load_N"].max() > 0


def test_hundredfold_stiffness_contrast_between_minerals():
    params = table_a1()
    for key in ("contact_modulus", "pb_modulus"):
        params["minerals"]["biotite"][key] = params["minerals"]["quartz"][key] / 100
    model = egbm_model(grain_raster(mixed_mineral), params=params)
    emod = model.mineral_emod
    assert emod[1] / emod[4] == pytest.approx(100)
    assert np.any(model.particle_mineral == 4) and np.any(model.particle_mineral == 1)
    result = scb(model)
    assert result.summary["dt_s"] <= result.summary["dt_critical_s"]
    assert_physical(result, model)


def test_size_ratio_four():
    pk = packing(r_min=0.3e-3, ratio=4.0)
    assert pk.meta["r_max_m"] / pk.meta["r_min_m"] == pytest.approx(4.0)
    assert pk.radius.max() / pk.radius.min() > 3.0  # drawn radii of a few hundred particles
    model = vgbm_model(pk)
    assert_physical(scb(model), model)


def test_loading_a_hundred_times_faster_than_default():
    model = vgbm_model()
    result = scb(model, rate=100 * 0.05, steps=3000)
    assert result.history["velocity_m_s"].iloc[-1] == pytest.approx(5.0)
    assert_physical(result, model)


def test_notch_tip_exactly_on_a_grain_corner():
    grains, segs, centre = grain_raster(mixed_mineral, notch_boundary=True)
    # a vertical boundary along the notch axis and a horizontal one through the tip
    tip_photo = (centre[0], centre[1] - NOTCH)
    assert np.any(np.isclose(segs[:, 0], tip_photo[0]) & np.isclose(segs[:, 2], tip_photo[0]))
    assert np.any(np.isclose(segs[:, 1], tip_photo[1]) & np.isclose(segs[:, 3], tip_photo[1]))
    model = egbm_model((grains, segs, centre))
    sj = model.contact_model == 2
    mid = 0.5 * (model.particle_pos[model.contact_i[sj]] + model.particle_pos[model.contact_j[sj]])
    near_tip = np.hypot(mid[:, 0], mid[:, 1] - NOTCH) < 3 * model.particle_radius.max()
    assert near_tip.sum() >= 2  # smooth joints meet at the tip
    result = scb(model)
    assert_physical(result, model)


def test_single_mineral_specimen():
    model = egbm_model(grain_raster(lambda ix, iy: 1))
    assert set(np.unique(model.particle_mineral)) == {1}
    assert model.meta["counts"]["n_smooth_joints"] > 0  # still grains, one mineral
    assert_physical(scb(model), model)


def test_no_quartz_gives_an_empty_dfn_with_a_warning(caplog):
    with caplog.at_level(logging.WARNING, logger="egbm.specimen.dfn"):
        model = egbm_model(grain_raster(lambda ix, iy: (2, 3, 4)[(ix + iy) % 3]))
    assert "DFN quartz: the specimen has no quartz particle; its DFN is empty" in caplog.text
    assert not np.any(model.particle_mineral == 1)
    assert model.dfn_traces.shape == (0, 4) and not model.dfn_weakened.any()
    assert model.meta["dfn"]["n_weakened"] == 0
    assert_physical(scb(model), model)


def test_a_few_hundred_particles():
    pk = packing(r_min=0.3e-3, ratio=2.0)
    assert 200 <= pk.n_particles <= 600
    model = vgbm_model(pk)
    assert_physical(scb(model), model)


def test_model_with_every_bond_broken():
    """All contacts plain linear (every bond and joint gone) while the genesis overlaps still
    push the particles apart: no confinement, no cohesion, nothing may fly away."""
    model = vgbm_model()
    arrays = model.arrays()
    arrays["contact_model"] = np.zeros_like(arrays["contact_model"])
    arrays["thickness"] = model.thickness
    loose = to_model(arrays, model.meta)
    result = scb(loose, steps=4000)
    assert result.summary["broken"] == 0  # nothing bonded, nothing to break
    assert_physical(result, loose)


def test_every_bond_broken_at_once_mid_run():
    """Load the bonded specimen, then break every bond and joint in one step (through the
    checkpoint state) and go on loading: the stored bond energy is released at once."""
    from egbm.dem.engine import Simulation
    from egbm.dem.laws import BONDED, BROKEN_TENSION
    from egbm.experiments import get_experiment

    model = vgbm_model()
    experiment = get_experiment("scb", rate=0.5, roller_radius=ROLLER, span=SPAN)
    sim = Simulation(model, experiment.boundaries(model), damping=0.7, dt_safety=0.4)
    sim.run(1500)
    strain_before = sim.energies()["strain"]
    state = sim.get_state()
    bonded = state["cstate_p"] == BONDED
    assert bonded.sum() > 100
    state["cstate_p"][bonded] = BROKEN_TENSION
    sim.set_state(state)
    assert not np.any(sim.get_state()["cstate_p"] == BONDED)
    e_kin = []
    for _ in range(20):
        sim.run(150)
        e = sim.energies()
        assert all(np.isfinite(v) for v in e.values())
        assert e["kinetic"] + e["strain"] <= 1.05 * e["boundary_work"] + 1e-12
        e_kin.append(e["kinetic"])
    assert sim.energies()["strain"] < strain_before  # the bond energy is gone
    pos, r = sim.pos, float(model.meta["geometry"]["radius_m"])
    margin = 3 * float(model.particle_radius.max())
    assert pos[:, 0].min() >= -r - margin and pos[:, 0].max() <= r + margin
    assert pos[:, 1].min() >= -margin and pos[:, 1].max() <= r + margin
    assert max(e_kin) <= sim.energies()["boundary_work"]


def test_composition_of_the_helpers_is_the_intended_one():
    # guards the fixtures above: the VGBM helper hits its composition within its tolerance
    model = vgbm_model()
    pct = model.meta["composition"]["particles_pct"]
    assert all(abs(pct[k] - v) <= 8.0 for k, v in COMPOSITION.items())
