"""The post-peak stop rule's cost and error, by replaying a finished study (docs/fidelity.md).

``python benchmarks/fidelity/stop_rule_replay.py STUDY OUT [FRACTION ...]``

STUDY is a directory in which ``make run`` finished (it holds ``results/``). With
``loading.post_peak_rate_factor: 1`` nothing a run computes depends on where it stops, so a run
stopped at a higher fraction of P_max is exactly a prefix of the study's run: this script replays
the stop rule (:func:`egbm.experiments.scb.post_peak_stop`, the one the driver calls after every
record) on each run's ``history.csv``, cuts ``history.csv``, ``cracks.csv`` and ``circles.csv`` at
the first record where it fires, and analyses the cut runs and the study tables with the same
``egbm analyse`` commands as the workflow. The study's own fraction is replayed too; its tables
must equal the study's (checked, printed as ``self-check``).

Writes ``OUT/<fraction>/results/...`` (cut runs, analyses, tables) and ``OUT/replay.csv`` (one row
per run and fraction: explicit steps, cracks, shares, main crack, its distance from the study's)
and ``OUT/claims.csv`` (each claim's statistic and verdict per fraction). Measures only.
"""

from __future__ import annotations

import json
import math
import os
import shutil
import subprocess
import sys
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import pandas as pd
import yaml

from egbm.analysis.cracks import crack_path_distance
from egbm.experiments.scb import post_peak_stop

RUN_FILES = ("history.csv", "cracks.csv", "circles.csv")


def stop_index(history: pd.DataFrame, *, stop_fraction: float, min_cracks: int,
               max_disp: float, first: int) -> int:
    """Index of the first history row, from ``first`` on, at which the stop rule fires (the last
    row when it never does)."""
    rows = history.to_dict("records")
    for k in range(first, len(rows)):
        if post_peak_stop(rows[: k + 1], stop_fraction=stop_fraction, min_cracks=min_cracks,
                          max_disp=max_disp):
            return k
    return len(rows) - 1


def cut_run(src: Path, dst: Path, *, stop_fraction: float, min_cracks: int) -> dict:
    """Write ``src`` cut at the replayed stop into ``dst``; returns the cut's bookkeeping."""
    summary = json.loads((src / "summary.json").read_text())
    study_steps = int(summary["steps"])
    history = pd.read_csv(src / "history.csv")
    settings = summary["settings"]
    start = (summary.get("static_start") or {}).get("start_step", 0) or 0
    # the static start writes its rows before the first explicit record; the rule runs on
    # every record from the first explicit one on
    first = int((history["step"] <= start).sum())
    k = stop_index(history, stop_fraction=stop_fraction, min_cracks=min_cracks,
                   max_disp=float(settings["max_disp"]), first=max(first, 0))
    last_step = int(history["step"].iloc[k])
    dst.mkdir(parents=True, exist_ok=True)
    history.iloc[: k + 1].to_csv(dst / "history.csv", index=False)
    cracks = pd.read_csv(src / "cracks.csv")
    cracks[cracks["step"] <= last_step].to_csv(dst / "cracks.csv", index=False)
    if (src / "circles.csv").is_file():
        circles = pd.read_csv(src / "circles.csv")
        circles[circles["step"] <= last_step].to_csv(dst / "circles.csv", index=False)
    for name in ("circles.json", "provenance.json"):
        if (src / name).is_file():
            shutil.copy2(src / name, dst / name)
    fired = post_peak_stop(history.iloc[: k + 1].to_dict("records"), stop_fraction=stop_fraction,
                           min_cracks=min_cracks, max_disp=float(settings["max_disp"]))
    summary.update(steps=last_step - start, stop_reason=fired or summary["stop_reason"],
                   broken=int(history["broken"].iloc[k]))
    summary["settings"] = dict(settings, stop_fraction=stop_fraction)
    (dst / "summary.json").write_text(json.dumps(summary, indent=2))
    return {"explicit_steps": last_step - start, "study_explicit_steps": study_steps,
            "stop_reason": summary["stop_reason"]}


def _analyse(args) -> None:
    run_dir, model, lab, variant = args
    subprocess.run(["egbm", "analyse", "run", str(run_dir), "--model", str(model), "--lab-kic-mpa",
                    str(lab), "--tag", f"variant={variant}", "--out", str(run_dir / "analysis.json")],
                   check=True, capture_output=True)


def study_tables(root: Path, config: dict, ids: list[str]) -> None:
    """The workflow's table commands (workflow/rules/analysis.smk), run in ``root`` on the
    specimens ``ids`` in the study's order (the bootstraps resample in that order)."""
    abl = [s for s in config["ablation"]["dfn_off"] if s in ids]
    image_ids = [s for s in ids if s.startswith("EGBM")]
    tables = root / "results/tables"
    tables.mkdir(parents=True, exist_ok=True)
    main = [f"results/runs/{s}/dfn-on/analysis.json" for s in ids]
    cfg = "results/config/resolved.yaml"

    def egbm(*args):
        subprocess.run(["egbm", "analyse", *args], cwd=root, check=True, capture_output=True)

    egbm("table", "--runs", *main, "--out", "results/tables/scb_runs.csv")
    egbm("ablation", "--with-dfn", *[f"results/runs/{s}/dfn-on/analysis.json" for s in abl],
         "--without-dfn", *[f"results/runs/{s}/dfn-off/analysis.json" for s in abl],
         "--out", "results/tables/dfn_ablation.csv", "--share-out",
         "results/tables/dfn_quartz_share.json")
    egbm("classify", "--runs", "results/tables/scb_runs.csv", "--config", cfg, "--out",
         "results/tables/classification.csv", "--sensitivity-out",
         "results/tables/classification_sensitivity.csv", "--cuts-out",
         "results/tables/classification_cuts.json")
    egbm("claims", "--runs", "results/tables/scb_runs.csv", "--classes",
         "results/tables/classification.csv", "--cuts", "results/tables/classification_cuts.json",
         "--ablation", "results/tables/dfn_ablation.csv", "--quartz-share",
         "results/tables/dfn_quartz_share.json", "--cracks",
         *[f"results/runs/{s}/dfn-on/cracks.csv" for s in image_ids], "--models",
         *[f"results/models/{s}/dfn-on.npz" for s in abl], "--config", cfg,
         "--out", "results/tables/claims.csv")


def replay(study: Path, out: Path, fractions: list[float], jobs: int = 2) -> None:
    config = yaml.safe_load((study / "results/config/resolved.yaml").read_text())
    base = float(config["loading"]["stop_post_peak_fraction"])
    min_cracks = int(config["loading"]["min_cracks"])
    lab = config["classification"]["k_ic_lab_mpa_sqrt_m"]
    if float(config["loading"].get("post_peak_rate_factor", 1.0)) != 1.0:
        raise SystemExit(f"{study}: post_peak_rate_factor != 1, a later stop is not a prefix")
    fractions = sorted({base, *fractions})
    ids = pd.read_csv(study / "results/tables/scb_runs.csv")["specimen"].tolist()
    rows, claims = [], []
    runs = sorted(p for p in (study / "results/runs").glob("*/*") if (p / "summary.json").is_file())
    for fraction in fractions:
        root = out / f"{fraction:g}"
        if root.exists():
            shutil.rmtree(root)
        (root / "results/config").mkdir(parents=True)
        shutil.copy2(study / "results/config/resolved.yaml", root / "results/config/resolved.yaml")
        os.symlink((study / "results/models").resolve(), root / "results/models")
        todo, info = [], {}
        for src in runs:
            spec, variant = src.parent.name, src.name
            dst = root / "results/runs" / spec / variant
            info[(spec, variant)] = cut_run(src, dst, stop_fraction=fraction, min_cracks=min_cracks)
            todo.append((dst, study / "results/models" / spec / f"{variant}.npz", lab, variant))
        with ProcessPoolExecutor(jobs) as pool:
            list(pool.map(_analyse, todo))
        study_tables(root, config, ids)
        for (spec, variant), cut in info.items():
            a = json.loads((root / "results/runs" / spec / variant / "analysis.json").read_text())
            ref = json.loads((study / "results/runs" / spec / variant / "analysis.json").read_text())
            dist = crack_path_distance(ref["main_crack"]["path_xy"], a["main_crack"]["path_xy"]) \
                if ref["main_crack"]["path_xy"] and a["main_crack"]["path_xy"] else {}
            rows.append({"fraction": fraction, "specimen": spec, "variant": variant, **cut,
                         "k_ic": a["k_ic_Pa_sqrt_m"], "cit": a["crack_initiation_threshold"],
                         "n_cracks": a["n_cracks"], "study_n_cracks": ref["n_cracks"],
                         "inter_share": a["inter_share"], "study_inter_share": ref["inter_share"],
                         "main_length_mm": 1e3 * a["main_crack"]["length_m"],
                         "study_main_length_mm": 1e3 * ref["main_crack"]["length_m"],
                         "main_end_y_mm": 1e3 * a["main_crack"]["end_y_m"],
                         "tortuosity": a["main_crack"]["tortuosity"],
                         "study_tortuosity": ref["main_crack"]["tortuosity"],
                         "path_mean_mm": 1e3 * dist.get("mean_distance_m", math.nan),
                         "path_hausdorff_mm": 1e3 * dist.get("hausdorff_m", math.nan)})
        table = pd.read_csv(root / "results/tables/claims.csv")
        table.insert(0, "fraction", fraction)
        claims.append(table)
        classes = pd.read_csv(root / "results/tables/classification.csv")
        study_classes = pd.read_csv(study / "results/tables/classification.csv")
        same = classes.equals(study_classes)
        if fraction == base:
            same_claims = pd.read_csv(root / "results/tables/claims.csv").equals(
                pd.read_csv(study / "results/tables/claims.csv"))
            print(f"self-check at {base:g}: classification identical {same}, claims identical "
                  f"{same_claims}", flush=True)
        print(f"fraction {fraction:g}: classification identical to the study's: {same}", flush=True)
    pd.DataFrame(rows).to_csv(out / "replay.csv", index=False)
    pd.concat(claims).to_csv(out / "claims.csv", index=False)


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if len(argv) < 2:
        print(__doc__)
        return 2
    fractions = [float(x) for x in argv[2:]] or [0.3, 0.4, 0.5, 0.7]
    out = Path(argv[1])
    out.mkdir(parents=True, exist_ok=True)
    replay(Path(argv[0]), out, fractions)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
