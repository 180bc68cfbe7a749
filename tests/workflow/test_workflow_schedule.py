"""Job priorities of the whole study (egbm.cluster.PRIORITY_*): scheduling only, so they are
checked on the DAG itself (Snakemake's API, a dry run of the default config)."""

import json
import subprocess
import sys

import pandas as pd
import pytest
from wfhelpers import ROOT, make_workdir

from egbm import cluster
from egbm.config import load_config

pytestmark = [pytest.mark.workflow, pytest.mark.xdist_group("workflow")]

# every job of a dry run: rule, wildcards, priority and threads, as JSON lines
DAG_JOBS = """
import json, sys
from pathlib import Path
from snakemake.api import SnakemakeApi
from snakemake.settings.types import (ConfigSettings, DAGSettings, OutputSettings, Quietness,
                                      ResourceSettings)

snakefile, workdir, cores, overlay = sys.argv[1], sys.argv[2], int(sys.argv[3]), sys.argv[4:]
with SnakemakeApi(OutputSettings(quiet={Quietness.ALL})) as api:
    wf = api.workflow(resource_settings=ResourceSettings(cores=cores),
                      config_settings=ConfigSettings(configfiles=[Path(p) for p in overlay]),
                      snakefile=Path(snakefile), workdir=Path(workdir))
    dag = wf.dag(DAGSettings(forceall=True))
    dag.execute_workflow(executor="dryrun")
    for job in wf._workflow.dag.jobs:
        print(json.dumps({"rule": job.rule.name, "wildcards": dict(job.wildcards),
                          "priority": job.priority, "threads": job.threads}))
"""


def dag_jobs(work, *overlay, cores=2):
    cmd = [sys.executable, "-c", DAG_JOBS, str(ROOT / "Snakefile"), str(work), str(cores),
               *map(str, overlay)]
    res = subprocess.run(cmd, cwd=work, capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stdout[-3000:] + res.stderr[-3000:]
    return [json.loads(line) for line in res.stdout.splitlines() if line.startswith("{")]


def test_run_priority_puts_chains_first():
    assert cluster.run_priority("dfn-on", ["dfn-on"]) == cluster.PRIORITY_RUN
    assert cluster.run_priority("dfn-on", ["dfn-on", "dfn-off"]) == cluster.PRIORITY_RUN_CHAIN
    assert cluster.run_priority("dfn-off", ["dfn-on", "dfn-off"]) == cluster.PRIORITY_RUN_CHAIN
    assert cluster.run_priority("alpha-0", ["dfn-on", "alpha-0"]) == cluster.PRIORITY_RUN_CHAIN
    assert (cluster.PRIORITY_CALIBRATION_PATH > cluster.PRIORITY_UNLOCKS_RUN
            > cluster.PRIORITY_RUN_CHAIN > cluster.PRIORITY_RUN > 0)


def test_the_study_dag_schedules_calibration_then_runs_then_the_rest(tmp_path):
    work = make_workdir(tmp_path)
    jobs = dag_jobs(work)
    by_rule = {}
    for job in jobs:
        by_rule.setdefault(job["rule"], []).append(job)
    cal = by_rule["calibrate"][0]
    assert cal["priority"] == cluster.PRIORITY_CALIBRATION_PATH
    assert cal["threads"] == 1  # all cores but one: the independent builds go on beside it
    # the calibration specimen's photo, segmentation and build go first, the others' before
    # the runs (each unlocks one)
    cfg = load_config(work / "config" / "config.yaml")
    specimen = cfg["calibration"]["specimen"]
    photo = pd.read_csv(work / "config" / "specimens.tsv", sep="\t", index_col="id").loc[
        specimen, "photo"]
    for rule, key, own in (("synth_photo", "photo", photo), ("segment_photo", "photo", photo),
                           ("build_egbm", "specimen", specimen)):
        prio = {job["wildcards"][key]: job["priority"] for job in by_rule[rule]}
        assert prio.pop(own) == cluster.PRIORITY_CALIBRATION_PATH, rule
        assert set(prio.values()) == {cluster.PRIORITY_UNLOCKS_RUN}, (rule, prio)
    for rule in ("build_vgbm", "synth_grainmap", "grainmap_analysis"):
        assert {job["priority"] for job in by_rule[rule]} == {cluster.PRIORITY_UNLOCKS_RUN}, rule
    for rule in ("packing", "thinsection_stats", "synth_thinsections"):
        assert {job["priority"] for job in by_rule[rule]} == {cluster.PRIORITY_CALIBRATION_PATH}
    assert {job["priority"] for job in by_rule["calibrated_model"] + by_rule["model_variant"]} \
        == {cluster.PRIORITY_UNLOCKS_RUN}
    ablation = set(cfg["ablation"]["dfn_off"])
    assert len(ablation) == 10
    for job in by_rule["simulate_scb"]:
        chain = job["wildcards"]["specimen"] in ablation
        expected = cluster.PRIORITY_RUN_CHAIN if chain else cluster.PRIORITY_RUN
        assert job["priority"] == expected, job
    for rule in ("analyse_run", "crack_movie", "table_runs", "figure17"):
        assert {job["priority"] for job in by_rule[rule]} == {0}, rule


def test_without_an_ablation_every_dfn_on_run_has_the_same_priority(tmp_path):
    work = make_workdir(tmp_path)
    overlay = work / "config" / "no_ablation.yaml"
    overlay.write_text("ablation:\n  dfn_off: []\n")
    jobs = dag_jobs(work, overlay, cores=4)
    runs = [job for job in jobs if job["rule"] == "simulate_scb"]
    assert len(runs) == 19
    assert {job["priority"] for job in runs} == {cluster.PRIORITY_RUN}
    assert [job["threads"] for job in jobs if job["rule"] == "calibrate"] == [3]
