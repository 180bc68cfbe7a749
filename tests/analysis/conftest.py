import pytest

from egbm.analysis.synthetic import write_synthetic_case


@pytest.fixture(scope="module")
def synthetic_case(tmp_path_factory):
    """(run_dir, model_path) of a small synthetic SCB run, EGBM-4, CIT 0.6, peak 50 kN."""
    return write_synthetic_case(tmp_path_factory.mktemp("syn"), specimen="EGBM-4", seed=3)


@pytest.fixture
def egbm_cli(monkeypatch):
    """``egbm.cli.main`` with only the analysis and plot commands registered.

    Keeps these tests independent of the other stages' command modules.
    """
    import egbm.cli

    monkeypatch.setattr(egbm.cli, "STAGE_COMMANDS", ["egbm.analysis.cli", "egbm.plots.cli"])
    return egbm.cli.main
