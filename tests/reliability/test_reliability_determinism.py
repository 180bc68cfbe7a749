"""Same config and seeds give bit-identical tables (single thread).

A tiny chain, packing -> VGBM -> SCB run -> analysis, runs twice through the `egbm` command
in two folders (the same relative paths, so that paths written into the files agree). Compared:

- byte for byte: history.csv, cracks.csv, circles.csv, circles.json, analysis.json;
- array for array: the packing, the model and final_state.npz;
- summary.json, the model meta and the packing meta, except what measures the machine:
  ``wall_s``, ``particle_steps_per_s`` and ``timing`` (summary), ``build_seconds`` (model meta),
  ``genesis_seconds`` and other ``*_seconds`` timings (packing meta).
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
import yaml
from reliability_helpers import CONFIG, GRAIN_SIZES, egbm, stats_dict

BYTE_FILES = ("run/history.csv", "run/cracks.csv", "run/circles.csv", "run/circles.json",
              "analysis.json")
TIMING_KEYS = {"wall_s", "particle_steps_per_s", "build_seconds", "timing", "solve_s", "hand_off_s"}


def _without_timings(obj):
    if isinstance(obj, dict):
        return {k: _without_timings(v) for k, v in obj.items()
                if k not in TIMING_KEYS and not k.endswith("_seconds")}
    if isinstance(obj, list):
        return [_without_timings(v) for v in obj]
    return obj


def _chain(folder: Path) -> None:
    folder.mkdir()
    cfg = yaml.safe_load(CONFIG.read_text())
    cfg["scb"].update(diameter_mm=25.0, notch_length_mm=6.25, notch_width_mm=1.5, span_mm=15.0)
    cfg["specimens"] = str(CONFIG.parent / "specimens.tsv")
    (folder / "config.yaml").write_text(yaml.safe_dump(cfg))
    (folder / "stats.json").write_text(json.dumps(stats_dict()))
    sizes = {"minerals": {k: {"equivalent_diameter": {"lognormal": v}} for k, v in GRAIN_SIZES.items()}}
    (folder / "sizes.json").write_text(json.dumps(sizes))
    cwd = os.getcwd()
    os.chdir(folder)
    try:
        steps = [
            ["build", "packing", "--config", "config.yaml", "--r-min-mm", "0.5", "--seed", "7",
             "--out", "packing.npz"],
            ["build", "vgbm", "--packing", "packing.npz", "--grain-sizes", "sizes.json",
             "--stats", "stats.json", "--config", "config.yaml", "--composition", "VGBM-2",
             "--seed", "31", "--out", "model.npz"],
            ["simulate", "model.npz", "--experiment", "scb", "--out", "run", "--rate-m-s", "0.5",
             "--roller-radius-mm", "1.0", "--record-every", "100", "--max-steps", "8000",
             "--min-cracks", "100000", "--max-disp-mm", "10",
             "--checkpoint-every", "3000", "--checkpoint-dir", "ck"],
            ["analyse", "run", "run", "--model", "model.npz", "--out", "analysis.json"],
        ]
        for argv in steps:
            code, _, err = egbm(argv)
            assert code == 0, f"{argv[:2]}: {err}"
    finally:
        os.chdir(cwd)


def _npz(path):
    with np.load(path, allow_pickle=False) as npz:
        return {k: npz[k] for k in npz.files}


def test_chain_twice_gives_identical_tables(tmp_path):
    a, b = tmp_path / "a", tmp_path / "b"
    _chain(a)
    _chain(b)
    for name in BYTE_FILES:
        assert (a / name).read_bytes() == (b / name).read_bytes(), name
    history = (a / "run/history.csv").read_text().splitlines()
    assert len(history) > 10  # a real run, not two empty tables
    summary = [_without_timings(json.loads((d / "run/summary.json").read_text())) for d in (a, b)]
    assert summary[0] == summary[1]
    assert summary[0]["broken"] > 0  # the run got past its first cracks
    assert summary[0]["steps"] == 8000 and summary[0]["stop_reason"] == "max_steps"
    for name in ("packing.npz", "model.npz", "run/final_state.npz"):
        x, y = _npz(a / name), _npz(b / name)
        assert sorted(x) == sorted(y), name
        for key in x:
            if key in ("meta_json", "meta"):
                assert _without_timings(json.loads(str(x[key]))) == \
                    _without_timings(json.loads(str(y[key]))), f"{name}:{key}"
            else:
                np.testing.assert_array_equal(x[key], y[key], err_msg=f"{name}:{key}")


def test_another_seed_changes_the_packing(tmp_path):
    # the comparison above could pass on a seed that is ignored: a different seed must differ
    for seed in ("7", "8"):
        code, _, err = egbm(["build", "packing", "--r-min-mm", "0.5", "--size-ratio", "2",
                             "--diameter-mm", "25", "--notch-length-mm", "6.25",
                             "--notch-width-mm", "1.5", "--seed", seed,
                             "--out", tmp_path / f"pk{seed}.npz"])
        assert code == 0, err
    x, y = _npz(tmp_path / "pk7.npz"), _npz(tmp_path / "pk8.npz")
    pos = [k for k in x if k not in ("format", "format_version", "meta_json", "meta")][0]
    assert x[pos].shape != y[pos].shape or not np.array_equal(x[pos], y[pos])
