# Calibration (paper section 5.1), the study's first stage: with calibration.enabled (default)
# every study model takes the calibrated factors (rule calibrated_model in specimen.smk).
# `snakemake -c2 calibration` runs it alone; `snakemake -c2 ucs` runs the UCS test (Figure 11).
# Keys: calibration.* (enabled, specimen, k_ic_target_mpa_sqrt_m, optional
# youngs_modulus_target_gpa, ucs_target_mpa, tolerance, max_runs) and ucs.* (r_min_mm, width_mm,
# height_mm, grain_diameter_mm, composition, rate_m_s, ramp_transits, max_displacement_mm,
# min_cracks); see docs/calibration.md.

# The calibration depends on its Table A1 model (a file input: particles, seeds, ... reach it
# through that file), on the run settings of the SCB trials and on its own block; `enabled` is
# left out so that switching it does not redo the search, and so is `continue_trial` (whether the
# study run continues from the chosen trial: the same files either way).
CALIBRATION_KEYS = ("microparameters", *SIMULATE_KEYS)


def calibration_trigger():
    cal = {k: v for k, v in config.get("calibration", {}).items()
           if k not in ("enabled", "continue_trial")}
    keys = CALIBRATION_KEYS + (("ucs",) if _needs_ucs() else ())
    return json.dumps({"calibration": cal, "slices": config_slice(*keys)}, sort_keys=True)


def calibration_threads():
    """All the cores of a local run (--cores) but one, at least one (1 where none is set, e.g.
    --report). The jobs that do not wait for the calibration (the other photos, segmentations and
    model builds) go on beside it on the spare core: the SCB trials' second thread adds only about
    a third (docs/decisions/workflow.md). `--set-threads calibrate=N` after the targets overrides it."""
    try:
        return max(1, int(workflow.cores) - 1)
    except Exception:  # no --cores given: the rule is not going to run
        return 1


def _needs_ucs():
    cal = CalibrationSettings.from_config(config)
    return cal.youngs_modulus_target is not None or cal.ucs_target is not None


rule ucs_model:
    conda:
        "../envs/egbm.yaml"
    output:
        model="results/ucs/model.npz",
        meta="results/ucs/build.json",
    log:
        "logs/calibration/ucs_model.log",
    benchmark:
        "results/benchmarks/calibration/ucs_model.tsv"
    params:
        cfg=RESOLVED_CONFIG,
        trigger=lambda w: config_slice("ucs", "microparameters", "particles", "seeds"),
    threads: 1
    message:
        "Building the rectangular UCS specimen"
    shell:
        "egbm ucs-model --config {params.cfg} --out {output.model} --report {output.meta} > {log} 2>&1"


rule simulate_ucs:
    conda:
        "../envs/egbm.yaml"
    input:
        model="results/ucs/model.npz",
    output:
        summary="results/ucs/run/summary.json",
        history="results/ucs/run/history.csv",
    log:
        "logs/calibration/simulate_ucs.log",
    benchmark:
        "results/benchmarks/calibration/simulate_ucs.tsv"
    params:
        out=lambda w, output: os.path.dirname(output.summary),
        checkpoints="results/checkpoints/ucs",
        trigger=lambda w: config_slice("ucs", "dem"),
        cfg=RESOLVED_CONFIG,
    threads: 1
    message:
        "UCS test"
    shell:
        "egbm --threads {threads} simulate {input.model} --experiment ucs --out {params.out}"
        " --config {params.cfg} --checkpoint-dir {params.checkpoints} --no-circles > {log} 2>&1"


rule ucs:
    input:
        "results/ucs/run/summary.json",


rule calibrate:
    conda:
        "../envs/egbm.yaml"
    input:
        model=lambda w: f"results/models/{config['calibration']['specimen']}/built.npz",
        ucs=lambda w: ["results/ucs/model.npz"] if _needs_ucs() else [],
    output:
        parameters="results/calibration/parameters.yaml",
        table="results/calibration/calibration.csv",
        markdown="results/calibration/calibration.md",
        record="results/calibration/calibration.json",
        continuation="results/calibration/continuation.npz",
        branch_point="results/calibration/branch_state.npz",
    log:
        "logs/calibration/calibrate.log",
    benchmark:
        "results/benchmarks/calibration/calibrate.tsv"
    params:
        cfg=RESOLVED_CONFIG,
        out=lambda w, output: os.path.dirname(output.parameters),
        trigger=lambda w: calibration_trigger(),
        ucs=lambda w, input: f"--ucs-model {input.ucs[0]}" if input.ucs else "",
        specimen=config["calibration"]["specimen"],
    # every study job waits for the calibration: it goes first, on all the cores but one
    threads: lambda w: calibration_threads()
    priority: cluster.PRIORITY_CALIBRATION_PATH
    message:
        "Calibration search on {config[calibration][specimen]}"
    shell:
        "egbm --threads {threads} calibrate --config {params.cfg} --model {input.model}"
        " --specimen {params.specimen} {params.ucs} --out {params.out} > {log} 2>&1"


rule calibration:
    input:
        "results/calibration/parameters.yaml",
        "results/calibration/calibration.csv",
