"""`snakemake --lint` reports only the allow-listed lints (docs/decisions/workflow.md)."""

import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
ALLOWED = {
    "Mixed rules and functions in same snakefile.",
    "Environment variable PATH used but not asserted with envvars directive",
    "Environment variable EGBM_CONFIG used but not asserted with envvars directive",
}


@pytest.mark.workflow
def test_lint_reports_only_the_allow_list():
    snakemake = Path(sys.executable).with_name("snakemake")
    done = subprocess.run([str(snakemake), "--lint", "text"], cwd=ROOT, capture_output=True,
                          text=True, timeout=300)
    found = re.findall(r"^\s+\* (.+?)(?: in line \d+)?\.?:$", done.stdout + done.stderr, re.M)
    assert found, f"no lint parsed from: {done.stdout[-2000:]}{done.stderr[-2000:]}"
    unexpected = sorted({f for f in found if not any(f.startswith(a.rstrip(".")) for a in ALLOWED)})
    assert not unexpected, f"new snakemake lints: {unexpected}"
