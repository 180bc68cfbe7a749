"""cracks.csv holds each bond's forces and moment at its break, and they satisfy the bond's own
strength criterion (contact-laws.md section 1.3): a tensile break has reached sigma_c, a shear
break tau_c."""

import math

import numpy as np
import pytest

from egbm.dem.driver import run_simulation
from egbm.dem.testmodels import scb_lattice
from egbm.experiments import get_experiment


@pytest.fixture(scope="module")
def breaking_run():
    model = scb_lattice(radius=4e-3, particle_radius=2.5e-4, ten=8e6, coh=8e6)
    exp = get_experiment("scb", rate=0.5, roller_radius=1e-3, max_disp=1e-3, stop_fraction=0.5,
                         min_cracks=1000)
    return model, run_simulation(model, exp, record_every=50, max_steps=1500, circles=False)


def test_break_forces_meet_the_strength_criterion(breaking_run):
    model, res = breaking_run
    cracks = res.cracks
    assert {"fn_N", "fs_N", "moment_Nm"} <= set(cracks.columns)
    assert len(cracks) >= 5
    index = {(min(i, j), max(i, j)): c for c, (i, j) in
             enumerate(zip(model.contact_i, model.contact_j, strict=True))}
    for row in cracks.itertuples():
        c = index[(min(row.particle_i, row.particle_j), max(row.particle_i, row.particle_j))]
        rbar = model.pb_radius[c]
        area = 2 * rbar * model.thickness
        inertia = 2 / 3 * rbar**3 * model.thickness
        sigma = -row.fn_N / area
        sigma_max = sigma + model.pb_mcf[c] * abs(row.moment_Nm) * rbar / inertia
        ten, coh = model.pb_ten[c], model.pb_coh[c]
        if row.mode == "tensile":
            assert sigma_max >= ten * (1 - 1e-9)
        else:
            tau_c = coh - min(sigma, ten) * math.tan(math.radians(model.pb_fa_deg[c]))
            assert sigma_max < ten and abs(row.fs_N) / area >= tau_c * (1 - 1e-9)
    assert np.isfinite(cracks[["fn_N", "fs_N", "moment_Nm"]].to_numpy(float)).all()
