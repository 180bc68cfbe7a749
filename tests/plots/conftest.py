import pytest

from egbm.analysis.run import analyse_run
from egbm.analysis.study import classify_patterns, compare_groups, runs_table
from egbm.analysis.synthetic import write_synthetic_case


@pytest.fixture(scope="module")
def study(tmp_path_factory):
    """Four small synthetic runs (two EGBMs, two VGBMs), their tables, written to CSV."""
    base = tmp_path_factory.mktemp("plots")
    cases = []
    specs = [
        ("EGBM-1", "image", 5.0e4, 0.7, 0.0),
        ("EGBM-2", "image", 3.5e4, 0.4, 0.4e-3),
        ("VGBM-1", "voronoi", 3.0e4, 0.5, -0.4e-3),
        ("VGBM-2", "voronoi", 3.2e4, 0.6, 0.2e-3),
    ]
    for n, (name, kind, peak, cit, offset) in enumerate(specs):
        cases.append(
            write_synthetic_case(
                base / name,
                specimen=name,
                seed=n,
                kind=kind,
                peak_load=peak,
                crack_initiation_threshold=cit,
                crack_offset=offset,
            )
        )
    table = runs_table([analyse_run(r, model=m) for r, m in cases])
    table_csv = base / "runs.csv"
    table.to_csv(table_csv, index=False)
    classes, cuts = classify_patterns(table)
    classes_csv = base / "classes.csv"
    classes.to_csv(classes_csv, index=False)
    stats_csv = base / "stats.csv"
    compare_groups(table, n_resamples=500).to_csv(stats_csv, index=False)
    return {
        "cases": cases,
        "table": table,
        "table_csv": table_csv,
        "classes_csv": classes_csv,
        "cuts": cuts,
        "stats_csv": stats_csv,
        "base": base,
    }


@pytest.fixture
def egbm_cli(monkeypatch):
    """``egbm.cli.main`` with only the analysis and plot commands registered.

    Keeps these tests independent of the other stages' command modules.
    """
    import egbm.cli

    monkeypatch.setattr(egbm.cli, "STAGE_COMMANDS", ["egbm.analysis.cli", "egbm.plots.cli"])
    return egbm.cli.main
