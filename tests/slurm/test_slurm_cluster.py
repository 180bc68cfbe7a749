"""The real-Slurm test (tests/slurm/run_slurm_test.sh) as a pytest, off unless EGBM_TEST_SLURM=1.

It installs slurm-wlm and munge when missing, starts slurmctld/slurmd on localhost, runs a
workflow locally and through `snakemake --executor slurm`, and stops the cluster again; so it
needs root and must not run in the normal suite. EGBM_SLURM_MODE=workflow (with
EGBM_SLURM_TARGETS="target ...") runs the real workflow on the quick profile instead of the toy.
"""

import json
import os
import shlex
import subprocess
from pathlib import Path

import pytest

SCRIPT = Path(__file__).with_name("run_slurm_test.sh")

pytestmark = [
    pytest.mark.slow,
    pytest.mark.skipif(os.environ.get("EGBM_TEST_SLURM") != "1",
                       reason="starts Slurm daemons as root; set EGBM_TEST_SLURM=1 to run"),
]


def test_slurm_executor_results_equal_local_run(tmp_path):
    report_path = tmp_path / "report.json"
    mode = os.environ.get("EGBM_SLURM_MODE", "toy")
    targets = shlex.split(os.environ.get("EGBM_SLURM_TARGETS", ""))
    env = dict(os.environ, EGBM_SLURM_REPORT=str(report_path))
    budget = int(os.environ.get("EGBM_SLURM_RUN_TIMEOUT", "1800")) * 2 + 600
    proc = subprocess.run(["bash", str(SCRIPT), mode, *targets], env=env, text=True,
                          capture_output=True, timeout=budget)
    print(proc.stdout[-4000:], proc.stderr[-4000:])
    assert report_path.exists(), f"no report; exit {proc.returncode}:\n{proc.stderr[-3000:]}"
    report = json.loads(report_path.read_text())
    failed = {name: check for name, check in report["checks"].items() if not check["ok"]}
    assert not failed, failed
    assert report["passed"] and proc.returncode == 0
    assert report["checks"]["results_equal"]["files"] > 0
    assert report["checks"]["jobs_through_slurm"]["slurm_jobs"] > 0
