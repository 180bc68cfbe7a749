"""Shared helpers for the DEM tests: the plain-Python reference laws (naive.py) by path,
so that no other stage's module of the same name can shadow it."""

import importlib.util
import os
import pathlib

import pytest

os.environ.setdefault("NUMBA_CACHE_DIR", str(pathlib.Path(__file__).parents[2] / ".numba_cache"))


def _load_naive():
    spec = importlib.util.spec_from_file_location("egbm_dem_naive",
                                                  pathlib.Path(__file__).with_name("naive.py"))
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


@pytest.fixture(scope="session")
def naive():
    return _load_naive()
