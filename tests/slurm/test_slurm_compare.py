"""tests/slurm/compare_runs.py: the verdict of the real-Slurm test, on hand-made run folders."""

import importlib.util
import json
from pathlib import Path

import pytest

_spec = importlib.util.spec_from_file_location(
    "compare_runs", Path(__file__).with_name("compare_runs.py"))
compare_runs = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(compare_runs)

SLURM_LOG = """\
Building DAG of jobs...
[Mon Dec 14 01:50:21 2026]
rule work:
    output: results/a.csv
    jobid: 1
    reason: Missing output files: results/a.csv
    resources: tmpdir=<TBD>, mem_mb=300, mem=300 MB, runtime=5
Job 1 has been submitted with SLURM jobid 11 (log: x.log).
1 of 2 steps (50%) done
localrule all:
    input: results/a.csv
    jobid: 0
2 of 2 steps (100%) done
"""
LOCAL_LOG = "rule work:\n1 of 2 steps (50%) done\nlocalrule all:\n2 of 2 steps (100%) done\n"


def _runs(tmp_path, *, slurm_text="1,2\n", squeue="11|run|COMPLETED|1|300M\n", svg_date="b"):
    for name, text, date in (("local", "1,2\n", "a"), ("slurm", slurm_text, svg_date)):
        res = tmp_path / name / "results"
        res.mkdir(parents=True)
        (res / "a.csv").write_text(text)
        (res / "f.svg").write_text(f"<svg><dc:date>{date}</dc:date><path d='M0 0'/></svg>")
    (tmp_path / "local.log").write_text(LOCAL_LOG)
    (tmp_path / "slurm.log").write_text(SLURM_LOG)
    (tmp_path / "squeue.txt").write_text(squeue)
    return ["--local", str(tmp_path / "local"), "--slurm", str(tmp_path / "slurm"),
            "--local-log", str(tmp_path / "local.log"), "--slurm-log", str(tmp_path / "slurm.log"),
            "--squeue", str(tmp_path / "squeue.txt"), "--mode", "workflow",
            "--report", str(tmp_path / "report.json"), "--timings", "slurm_run_s=3"]


def _report(tmp_path):
    return json.loads((tmp_path / "report.json").read_text())


def test_equal_runs_pass_and_svg_dates_are_ignored(tmp_path):
    assert compare_runs.main(_runs(tmp_path)) == 0
    report = _report(tmp_path)
    assert report["passed"] and report["checks"]["results_equal"]["files"] == 2
    assert report["timings_s"] == {"slurm_run_s": 3.0}


def test_a_different_result_fails(tmp_path):
    assert compare_runs.main(_runs(tmp_path, slurm_text="1,3\n")) == 1
    assert _report(tmp_path)["checks"]["results_equal"]["differ"] == ["results/a.csv"]


def test_a_changed_svg_body_fails(tmp_path):
    args = _runs(tmp_path)
    svg = tmp_path / "slurm" / "results" / "f.svg"
    svg.write_text(svg.read_text().replace("M0 0", "M0 1"))
    assert compare_runs.main(args) == 1


@pytest.mark.parametrize("squeue, check", [
    ("11|run|FAILED|1|300M\n", "jobs_through_slurm"),
    ("", "jobs_through_slurm"),
    ("11|run|COMPLETED|1|200M\n", "memory_requested"),
])
def test_jobs_must_complete_in_slurm_with_the_declared_memory(tmp_path, squeue, check):
    assert compare_runs.main(_runs(tmp_path, squeue=squeue)) == 1
    assert not _report(tmp_path)["checks"][check]["ok"]


def test_missing_outputs_fail(tmp_path):
    args = _runs(tmp_path)
    (tmp_path / "slurm" / "results" / "a.csv").unlink()
    assert compare_runs.main(args) == 1
    assert _report(tmp_path)["checks"]["results_equal"]["only_local"] == ["results/a.csv"]


def test_json_timings_and_commit_are_ignored_but_values_are_not(tmp_path):
    args = _runs(tmp_path)
    for name, value, secs in (("local", 1.0, 0.5), ("slurm", 1.0, 0.9)):
        (tmp_path / name / "results" / "s.json").write_text(json.dumps(
            {"value": value, "timings_s": {"lab": secs}, "provenance": {"git_commit": name}}))
    assert compare_runs.main(args) == 0
    assert _report(tmp_path)["checks"]["results_equal"]["ignored_keys"] == ["git_commit",
                                                                            "timings_s"]
    (tmp_path / "slurm" / "results" / "s.json").write_text(json.dumps(
        {"value": 1.0000001, "timings_s": {"lab": 0.9}, "provenance": {"git_commit": "x"}}))
    assert compare_runs.main(args) == 1


def test_npz_arrays_compared_exactly_with_json_metadata_normalised(tmp_path):
    import numpy as np

    args = _runs(tmp_path)
    pos = np.linspace(0.0, 1.0, 7)
    for name, secs in (("local", 1.5), ("slurm", 13.25)):  # text of another length
        meta = json.dumps({"n": 7, "genesis_seconds": secs})
        np.savez(tmp_path / name / "results" / "p.npz", pos=pos, meta_json=np.array(meta))
    assert compare_runs.main(args) == 0
    meta = json.dumps({"n": 7, "genesis_seconds": 3.5})
    np.savez(tmp_path / "slurm" / "results" / "p.npz", pos=np.nextafter(pos, 2.0),
             meta_json=np.array(meta))
    assert compare_runs.main(args) == 1
    assert _report(tmp_path)["checks"]["results_equal"]["differ"] == ["results/p.npz"]
