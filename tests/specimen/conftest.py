from __future__ import annotations

import pytest
from specimen_helpers import synthetic_photo

from egbm.specimen import make_packing


@pytest.fixture(scope="session")
def packing():
    return make_packing(r_min=0.4e-3, r_max=0.8e-3, radius=25e-3, notch_length=12.5e-3,
                        notch_width=1.8e-3, seed=3)


@pytest.fixture(scope="session")
def photo():
    return synthetic_photo()
