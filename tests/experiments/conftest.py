"""A few-hundred-particle SCB model (R_min 0.7 mm), built once per session."""

from __future__ import annotations

import numpy as np
import pytest

from egbm.specimen import build_vgbm, make_packing
from egbm.specimen.params import table_a1


@pytest.fixture(scope="session")
def small_model_path(tmp_path_factory):
    pk = make_packing(r_min=0.7e-3, r_max=1.4e-3, radius=25e-3, notch_length=12.5e-3,
                      notch_width=3e-3, seed=3)
    out = tmp_path_factory.mktemp("scb") / "small.npz"
    sizes = {m: {"mu": float(np.log(5e-3)), "sigma": 0.3}
             for m in ("quartz", "kfeldspar", "plagioclase", "biotite")}
    build_vgbm(out, packing=pk, composition={"quartz": 52, "kfeldspar": 25, "plagioclase": 15,
                                             "biotite": 8},
               grain_size_stats=sizes, params=table_a1(), dfn_stats=None,
               dfn={"enabled": False}, seed=5, specimen="TINY", span=30e-3)
    return out


@pytest.fixture(scope="session")
def small_model(small_model_path):
    from egbm.dem.model_file import load_model

    return load_model(small_model_path)
