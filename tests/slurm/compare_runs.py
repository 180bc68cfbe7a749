"""Compare a local workflow run with one through the Slurm executor (used by run_slurm_test.sh).

Checks, each reported by name:

* ``results_equal``: the compared paths hold the same files with the same bytes in both runs,
  except for stamps that say when or how fast, not what: SVG ``<dc:date>``, and in JSON files
  (also JSON strings stored in NPZ arrays) the keys matched by :data:`VOLATILE_KEY` (wall-clock
  timings and throughputs, and ``git_commit``: on a shared checkout HEAD can move between the two runs). Every
  key ignored is named in the report; NPZ arrays are compared exactly, array by array.
* ``all_steps_done``: both Snakemake logs end with the same ``N of N steps (100%) done``.
* ``jobs_through_slurm``: every job the executor ran was a Slurm job that completed: the log's
  Slurm job ids are all in ``squeue --states=all`` as COMPLETED, and there are as many of them
  as non-local steps.
* ``memory_requested``: Slurm's memory request of each job equals the rule's ``mem_mb``.
* ``toy_markers`` (toy mode only): each job's marker shows a Slurm job id, ``cpus-per-task``
  equal to the rule's threads and a CPU affinity of that many cores; the local markers show none.

Writes a JSON report and exits 0 only if every check passed.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import re
import sys
from pathlib import Path

_SVG_DATE = re.compile(rb"<dc:date>[^<]*</dc:date>")
#: JSON keys whose values are timings or the code's commit, not results.
VOLATILE_KEY = re.compile(
    r"^(git_commit|timings?(_s)?|.*_seconds|wall(_time)?(_s)?|elapsed(_s)?|.*steps_per_s)$")
_STEPS = re.compile(r"(\d+) of (\d+) steps \((\d+)%\) done")
_SUBMITTED = re.compile(r"Job (\d+) has been submitted with SLURM jobid (\d+)")
_LOCALRULE = re.compile(r"^localrule \S+:", re.MULTILINE)
_JOB_BLOCK = re.compile(r"^rule \S+:\n(?:    .*\n)*?    jobid: (\d+)\n(?:    .*\n)*?    resources: .*"
                        r"\bmem_mb=(\d+)", re.MULTILINE)


def _strip_volatile(obj, ignored: set[str]):
    if isinstance(obj, dict):
        out = {}
        for key, value in obj.items():
            if VOLATILE_KEY.match(str(key)):
                ignored.add(str(key))
            else:
                out[key] = _strip_volatile(value, ignored)
        return out
    if isinstance(obj, list):
        return [_strip_volatile(v, ignored) for v in obj]
    return obj


def _json_digest(text: str, ignored: set[str]) -> bytes | None:
    try:
        obj = json.loads(text)
    except ValueError:
        return None
    return json.dumps(_strip_volatile(obj, ignored), sort_keys=True).encode()


def _npz_digest(path: Path, ignored: set[str]) -> bytes:
    import numpy as np

    h = hashlib.sha256()
    with np.load(path, allow_pickle=False) as npz:
        for key in sorted(npz.files):
            arr = npz[key]
            # A text array's dtype carries its length, which a changed timing alters too.
            dtype = arr.dtype.kind if arr.dtype.kind in "US" else arr.dtype.str
            h.update(f"{key}|{dtype}|{arr.shape}|".encode())
            if arr.dtype.kind == "U" and arr.ndim == 0:
                text = str(arr)
                h.update(_json_digest(text, ignored) or text.encode())
            else:
                h.update(np.ascontiguousarray(arr).tobytes())
    return h.digest()


def file_digest(path: Path, ignored: set[str] | None = None) -> str:
    """SHA-256 of a result file, with volatile stamps removed where a format has them.

    Keys dropped from JSON content are added to ``ignored``.
    """
    ignored = set() if ignored is None else ignored
    data = path.read_bytes()
    if path.suffix == ".svg":
        data = _SVG_DATE.sub(b"<dc:date></dc:date>", data)
    elif path.suffix == ".json":
        data = _json_digest(data.decode("utf-8", errors="replace"), ignored) or data
    elif path.suffix == ".npz":
        data = _npz_digest(path, ignored)
    return hashlib.sha256(data).hexdigest()


#: results/<this>/ holds Snakemake's benchmark files (job timings), excluded from the comparison.
TIMING_DIR = "benchmarks"


def tree_digests(root: Path, paths: list[str], ignored: set[str]) -> dict[str, str]:
    """Digest of every file under ``root/path`` for each of ``paths``, keyed by relative path."""
    out = {}
    for rel in paths:
        base = root / rel
        files = [base] if base.is_file() else sorted(p for p in base.rglob("*") if p.is_file())
        for f in files:
            if TIMING_DIR in f.relative_to(root).parts[:2]:
                continue  # Snakemake's per-job benchmark TSVs: wall times, different by nature
            out[str(f.relative_to(root))] = file_digest(f, ignored)
    return out


def compare_trees(local: Path, slurm: Path, paths: list[str]) -> tuple[bool, dict]:
    ignored: set[str] = set()
    a, b = tree_digests(local, paths, ignored), tree_digests(slurm, paths, ignored)
    only_local = sorted(set(a) - set(b))
    only_slurm = sorted(set(b) - set(a))
    differ = sorted(k for k in set(a) & set(b) if a[k] != b[k])
    ok = bool(a) and not (only_local or only_slurm or differ)
    return ok, {"files": len(a), "only_local": only_local, "only_slurm": only_slurm,
                "differ": differ, "ignored_keys": sorted(ignored)}


def final_steps(log_text: str) -> tuple[int, int] | None:
    matches = _STEPS.findall(log_text)
    if not matches:
        return None
    done, total, _ = matches[-1]
    return int(done), int(total)


def parse_squeue(path: Path) -> dict[str, tuple[str, str]]:
    """``{slurm_job_id: (state, min_memory)}`` from ``squeue --format='%i|%j|%T|%C|%m'``."""
    states = {}
    if path.exists():
        for line in path.read_text().splitlines():
            parts = line.strip().split("|")
            if len(parts) >= 5:
                states[parts[0]] = (parts[2], parts[4])
    return states


def memory_mismatches(slurm_log: str, submitted: dict[str, str],
                      squeue: dict[str, tuple[str, str]]) -> dict[str, str]:
    """Jobs whose Slurm memory request differs from the rule's ``mem_mb``."""
    declared = dict(_JOB_BLOCK.findall(slurm_log))
    bad = {}
    for job, slurm_id in submitted.items():
        if job in declared and slurm_id in squeue:
            got = squeue[slurm_id][1]
            if got != f"{declared[job]}M":
                bad[slurm_id] = f"mem_mb={declared[job]} but Slurm got {got}"
    return bad


def check_toy_markers(local: Path, slurm: Path) -> tuple[bool, dict]:
    problems = []
    slurm_markers = sorted((slurm / "markers").rglob("*.json"))
    for marker in slurm_markers:
        info = json.loads(marker.read_text())
        name = str(marker.relative_to(slurm))
        if not info["slurm_job_id"]:
            problems.append(f"{name}: not run inside a Slurm job")
        elif str(info["slurm_cpus_per_task"]) != str(info["threads"]):
            problems.append(f"{name}: cpus-per-task {info['slurm_cpus_per_task']} "
                            f"!= threads {info['threads']}")
        elif info["cpus_allowed"] != info["threads"]:
            problems.append(f"{name}: affinity {info['cpus_allowed']} cores "
                            f"!= threads {info['threads']}")
    for marker in sorted((local / "markers").rglob("*.json")):
        if json.loads(marker.read_text())["slurm_job_id"]:
            problems.append(f"{marker.relative_to(local)}: local run ran inside Slurm")
    ok = bool(slurm_markers) and not problems
    return ok, {"markers": len(slurm_markers), "problems": problems}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--local", type=Path, required=True)
    parser.add_argument("--slurm", type=Path, required=True)
    parser.add_argument("--local-log", type=Path, required=True)
    parser.add_argument("--slurm-log", type=Path, required=True)
    parser.add_argument("--squeue", type=Path, required=True)
    parser.add_argument("--mode", choices=["toy", "workflow"], required=True)
    parser.add_argument("--paths", nargs="+", default=["results"])
    parser.add_argument("--timings", nargs="*", default=[],
                        help="name=seconds pairs copied into the report")
    parser.add_argument("--report", type=Path, required=True)
    args = parser.parse_args(argv)

    checks: dict[str, dict] = {}
    ok, detail = compare_trees(args.local, args.slurm, args.paths)
    checks["results_equal"] = {"ok": ok, **detail}

    local_log = args.local_log.read_text(errors="replace")
    slurm_log = args.slurm_log.read_text(errors="replace")
    local_steps, slurm_steps = final_steps(local_log), final_steps(slurm_log)
    steps_ok = (local_steps is not None and local_steps == slurm_steps
                and local_steps[0] == local_steps[1])
    checks["all_steps_done"] = {"ok": steps_ok, "local": local_steps, "slurm": slurm_steps}

    submitted = dict(_SUBMITTED.findall(slurm_log))
    n_local_rules = len(_LOCALRULE.findall(slurm_log))
    squeue_states = parse_squeue(args.squeue)
    not_completed = {jid: squeue_states.get(jid, ("not in squeue",))[0]
                     for jid in submitted.values()
                     if squeue_states.get(jid, ("",))[0] != "COMPLETED"}
    expected_jobs = (slurm_steps[1] - n_local_rules) if slurm_steps else None
    jobs_ok = bool(submitted) and not not_completed and len(submitted) == expected_jobs
    checks["jobs_through_slurm"] = {"ok": jobs_ok, "slurm_jobs": len(submitted),
                                    "local_rules": n_local_rules,
                                    "expected_jobs": expected_jobs,
                                    "not_completed": not_completed}
    mem_bad = memory_mismatches(slurm_log, submitted, squeue_states)
    checks["memory_requested"] = {"ok": bool(submitted) and not mem_bad, "mismatches": mem_bad}
    if args.mode == "toy":
        ok, detail = check_toy_markers(args.local, args.slurm)
        checks["toy_markers"] = {"ok": ok, **detail}

    timings = {}
    for pair in args.timings:
        name, _, value = pair.partition("=")
        timings[name] = float(value)
    passed = all(c["ok"] for c in checks.values())
    report = {"mode": args.mode, "passed": passed, "checks": checks, "timings_s": timings}
    args.report.parent.mkdir(parents=True, exist_ok=True)
    args.report.write_text(json.dumps(report, indent=1))

    for name, check in checks.items():
        extra = {k: v for k, v in check.items() if k != "ok" and v}
        print(f"{'PASS' if check['ok'] else 'FAIL'} {name}: {json.dumps(extra)}")
    n_pass = sum(c["ok"] for c in checks.values())
    print(f"slurm comparison: {n_pass} of {len(checks)} checks passed")
    return 0 if passed else 1


if __name__ == "__main__":
    sys.exit(main())
