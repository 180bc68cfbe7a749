# DEM runs (paper section 5): one SCB test per model variant.

SIMULATE_KEYS = ("dem", "loading", "scb", "circles")


def scb_threads(w):
    return config["dem"].get("threads", 1)


def branch_parent(w):
    """What a run continues from (egbm.dem.branch: the same files as a run from the start,
    without computing the steps both share): a DFN-off run from its DFN-on run's branch point;
    the calibration specimen's DFN-on run from the chosen calibration trial's end state, with
    the trial's branch point beside it (calibration.continue_trial)."""
    if w.variant == "dfn-off" and config["ablation"]["dfn_off_branch"]:
        return [f"results/runs/{w.specimen}/dfn-on/branch_state.npz"]
    cal = CalibrationSettings.from_config(config)
    if w.variant == "dfn-on" and cal.enabled and cal.continue_trial \
            and w.specimen == cal.specimen:
        return ["results/calibration/continuation.npz", "results/calibration/branch_state.npz"]
    return []


# An SCB test (Table 3, Figure 10): support rollers at +-s/2, the loading roller moving down.
# Checkpoints go to results/checkpoints/ (outside the declared outputs), so a killed run resumes.
rule simulate_scb:
    conda:
        "../envs/egbm.yaml"
    input:
        model="results/models/{specimen}/{variant}.npz",
        parent=branch_parent,
    output:
        summary="results/runs/{specimen}/{variant}/summary.json",
        history="results/runs/{specimen}/{variant}/history.csv",
        cracks="results/runs/{specimen}/{variant}/cracks.csv",
        branch_point="results/runs/{specimen}/{variant}/branch_state.npz",
    log:
        "logs/simulate/simulate_scb/{specimen}-{variant}.log",
    benchmark:
        "results/benchmarks/simulate/simulate_scb/{specimen}-{variant}.tsv"
    params:
        out="results/runs/{specimen}/{variant}",
        checkpoints="results/checkpoints/{specimen}-{variant}",
        trigger=lambda w: config_slice(*SIMULATE_KEYS),
        cfg=RESOLVED_CONFIG,
        branch=lambda w, input: f"--branch-from {input.parent[0]}" if input.parent else "",
    threads: scb_threads
    priority: run_priority
    resources:
        mem_mb=lambda w, input, threads, attempt: cluster.scb_resources(
            config, model_path=input.model, threads=threads, attempt=attempt)["mem_mb"],
        runtime=lambda w, input, threads, attempt: cluster.scb_resources(
            config, model_path=input.model, threads=threads, attempt=attempt)["runtime"],
    message:
        "SCB test of {wildcards.specimen} ({wildcards.variant})"
    shell:
        "egbm --threads {threads} simulate {input.model} --experiment scb --out {params.out}"
        " --config {params.cfg} --checkpoint-dir {params.checkpoints}"
        " --branch-state-out {output.branch_point} {params.branch} > {log} 2>&1"
