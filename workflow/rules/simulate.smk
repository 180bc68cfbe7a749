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
        rate=config["loading"]["rate_m_s"],
        dem=dem_flags(),
        phases=loading_phase_flags(),
        circles=circle_flags(),
        stop=config["loading"]["stop_post_peak_fraction"],
        max_disp=config["loading"]["max_displacement_mm"],
        record=config["loading"]["record_every_steps"],
        checkpoint=config["loading"]["checkpoint_every_steps"],
        roller=config["scb"]["roller_radius_mm"],
        cap=config["scb"].get("loading_cap_half_width_mm", 0.0),
        ramp=config["loading"].get("ramp_transits", 0.0),
        min_cracks=config["loading"].get("min_cracks", 1),
        qs_tol=config["loading"].get("quasi_static_tolerance", 0.02),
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
        " --rate-m-s {params.rate} {params.phases} {params.dem} --stop-fraction {params.stop}"
        " --max-disp-mm {params.max_disp} --record-every {params.record}"
        " --checkpoint-every {params.checkpoint} --checkpoint-dir {params.checkpoints}"
        " --roller-radius-mm {params.roller} --cap-half-width-mm {params.cap} --ramp-transits {params.ramp}"
        " --min-cracks {params.min_cracks} --quasi-static-tolerance {params.qs_tol} {params.circles}"
        " > {log} 2>&1"
