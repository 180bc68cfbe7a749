"""Helpers to run the Snakemake workflow from tests in a scratch working directory."""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
from pathlib import Path



ROOT = Path(__file__).resolve().parents[2]
SNAKEMAKE = Path(sys.executable).with_name("snakemake")


def make_workdir(tmp_path: Path, sheet_rows: list[str] | None = None) -> Path:
    """A scratch working directory holding a copy of config/ (the workflow writes only there)."""
    work = tmp_path / "work"
    shutil.copytree(ROOT / "config", work / "config")
    if sheet_rows is not None:
        header = (ROOT / "config" / "specimens.tsv").read_text().splitlines()[0]
        (work / "config" / "specimens.tsv").write_text("\n".join([header, *sheet_rows]) + "\n")
    return work


def snakemake(work: Path, *args: str, timeout: int = 600) -> subprocess.CompletedProcess:
    env = dict(os.environ)
    env["PATH"] = f"{SNAKEMAKE.parent}{os.pathsep}{env.get('PATH', '')}"
    env.setdefault("NUMBA_CACHE_DIR", str(ROOT / ".numba_cache"))
    env.setdefault("MPLBACKEND", "Agg")
    cmd = [str(SNAKEMAKE), "-s", str(ROOT / "Snakefile"), "--directory", str(work), *args]
    return subprocess.run(cmd, cwd=work, env=env, capture_output=True, text=True, timeout=timeout)


def job_counts(output: str) -> dict[str, int]:
    """Parse the 'Job stats' table of a dry run into {rule: count}."""
    counts: dict[str, int] = {}
    in_table = False
    for line in output.splitlines():
        if line.startswith("job ") and "count" in line:
            in_table = True
            continue
        if in_table:
            match = re.match(r"^([A-Za-z_][\w]*)\s+(\d+)$", line.strip())
            if match:
                counts[match.group(1)] = int(match.group(2))
            elif line.strip().startswith("total"):
                break
    return counts


