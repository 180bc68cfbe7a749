"""Steps of the toy workflow in tests/slurm/toy (run by its Snakefile, locally or under Slurm).

Each step writes its result atomically and a marker JSON that records where it ran (Slurm job
id, CPUs Slurm gave it, CPUs the process may use), so the test can check the executor sized and
placed the jobs. Results depend only on the inputs and the seed.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

import numpy as np


def _write_atomic(path: Path, write) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    write(tmp)
    os.replace(tmp, path)


def _marker(path: str, threads: int) -> None:
    info = {
        "slurm_job_id": os.environ.get("SLURM_JOB_ID"),
        "slurm_cpus_per_task": os.environ.get("SLURM_CPUS_PER_TASK"),
        "slurm_mem_per_node_mb": os.environ.get("SLURM_MEM_PER_NODE"),
        "threads": threads,
        "cpus_allowed": len(os.sched_getaffinity(0)),
    }
    _write_atomic(Path(path), lambda p: p.write_text(json.dumps(info, indent=1)))


def draw(args: argparse.Namespace) -> None:
    values = np.random.default_rng(args.seed).lognormal(mean=0.0, sigma=0.5, size=args.n)
    # np.save appends ".npy" to names without it, so write through an open file.
    def write(p: Path) -> None:
        with open(p, "wb") as fh:
            np.save(fh, values)

    _write_atomic(Path(args.out), write)


def moments(args: argparse.Namespace) -> None:
    values = np.load(args.inp[0])
    lines = ["statistic,value"]
    for k in range(1, 5):
        lines.append(f"moment_{k},{np.mean(values ** k):.12e}")
    lines.append(f"median,{np.median(values):.12e}")
    _write_atomic(Path(args.out), lambda p: p.write_text("\n".join(lines) + "\n"))


def summary(args: argparse.Namespace) -> None:
    table = {}
    for name in sorted(args.inp):
        rows = Path(name).read_text().splitlines()[1:]
        table[Path(name).stem] = {k: float(v) for k, v in (r.split(",") for r in rows)}
    _write_atomic(Path(args.out), lambda p: p.write_text(json.dumps(table, indent=1,
                                                                    sort_keys=True)))


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("step", choices=["draw", "moments", "summary"])
    parser.add_argument("--inp", nargs="*", default=[])
    parser.add_argument("--out", required=True)
    parser.add_argument("--marker", required=True)
    parser.add_argument("--threads", type=int, required=True)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--n", type=int, default=1000)
    args = parser.parse_args(argv)
    {"draw": draw, "moments": moments, "summary": summary}[args.step](args)
    _marker(args.marker, args.threads)
    return 0


if __name__ == "__main__":
    sys.exit(main())
