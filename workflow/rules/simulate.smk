# DEM runs (paper section 5): one SCB test per model variant.

SIMULATE_KEYS = ("dem", "loading", "scb", "circles")


def scb_threads(w):
    return config["dem"].get("threads", 1)


# An SCB test (Table 3, Figure 10): support rollers at +-s/2, the loading roller moving down.
# Checkpoints go to results/checkpoints/ (outside the declared outputs), so a killed run resumes.
rule simulate_scb:
    conda:
        "../envs/egbm.yaml"
    input:
        model="results/models/{specimen}/{variant}.npz",
    output:
        summary="results/runs/{specimen}/{variant}/summary.json",
        history="results/runs/{specimen}/{variant}/history.csv",
        cracks="results/runs/{specimen}/{variant}/cracks.csv",
    log:
        "logs/simulate/simulate_scb/{specimen}-{variant}.log",
    benchmark:
        "results/benchmarks/simulate/simulate_scb/{specimen}-{variant}.tsv"
    params:
        out="results/runs/{specimen}/{variant}",
        checkpoints="results/checkpoints/{specimen}-{variant}",
        trigger=lambda w: config_slice(*SIMULATE_KEYS),
        cfg=RESOLVED_CONFIG,
    threads: scb_threads
    resources:
        mem_mb=lambda w, input, threads, attempt: cluster.scb_resources(
            config, model_path=input.model, threads=threads, attempt=attempt)["mem_mb"],
        runtime=lambda w, input, threads, attempt: cluster.scb_resources(
            config, model_path=input.model, threads=threads, attempt=attempt)["runtime"],
    message:
        "SCB test of {wildcards.specimen} ({wildcards.variant})"
    shell:
        "egbm --threads {threads} simulate {input.model} --experiment scb --out {params.out}"
        " --config {params.cfg} --checkpoint-dir {params.checkpoints} > {log} 2>&1"
