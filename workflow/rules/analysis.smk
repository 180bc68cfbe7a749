# Analysis (paper sections 5.2-5.4): per-run results, study tables, ablation, classification.


def run_dir(specimen, variant):
    return f"results/runs/{specimen}/{variant}"


# K_IC, crack initiation threshold, crack counts by type, main crack, first crack, circles of one run.
rule analyse_run:
    conda:
        "../envs/egbm.yaml"
    input:
        summary="results/runs/{specimen}/{variant}/summary.json",
        model="results/models/{specimen}/{variant}.npz",
    output:
        "results/runs/{specimen}/{variant}/analysis.json",
    log:
        "logs/analysis/analyse_run/{specimen}-{variant}.log",
    benchmark:
        "results/benchmarks/analysis/analyse_run/{specimen}-{variant}.tsv"
    params:
        run_dir=lambda w, input: os.path.dirname(input.summary),
        lab=config["classification"]["k_ic_lab_mpa_sqrt_m"],
    threads: 1
    message:
        "Analysing the SCB run {wildcards.specimen} ({wildcards.variant})"
    shell:
        "egbm analyse run {params.run_dir} --model {input.model} --lab-kic-mpa {params.lab}"
        " --tag variant={wildcards.variant} --out {output} > {log} 2>&1"


def main_analyses():
    return [f"results/runs/{s}/dfn-on/analysis.json" for s in ALL_IDS]


def ablation_ids():
    return [s for s in config["ablation"]["dfn_off"] if s in ALL_IDS]


def sweep_analyses():
    out = []
    for s in config["ablation"]["alpha_sweep"]["specimens"]:
        if s not in ALL_IDS:
            continue
        out.append(f"results/runs/{s}/dfn-on/analysis.json")
        out += [f"results/runs/{s}/{v}/analysis.json" for v in alpha_variants(s)]
    return out


# All per-run results of the main study (16 EGBMs, 3 VGBMs) as one table.
rule table_runs:
    benchmark:
        "results/benchmarks/analysis/table_runs.tsv"
    message:
        "Table of every SCB run (K_IC, CIT, crack counts)"
    conda:
        "../envs/egbm.yaml"
    input:
        main_analyses(),
    output:
        report("results/tables/scb_runs.csv", caption="../report/scb_runs.rst", category="Tables"),
    log:
        "logs/analysis/table_runs.log",
    shell:
        "egbm analyse table --runs {input} --out {output} > {log} 2>&1"


# DFN on vs off (section 5.3): peak-load change and crack-count changes; quartz share in weakened bonds.
rule table_ablation:
    benchmark:
        "results/benchmarks/analysis/table_ablation.tsv"
    message:
        "DFN on/off ablation table"
    conda:
        "../envs/egbm.yaml"
    input:
        with_dfn=lambda w: [f"results/runs/{s}/dfn-on/analysis.json" for s in ablation_ids()],
        without_dfn=lambda w: [f"results/runs/{s}/dfn-off/analysis.json" for s in ablation_ids()],
        all_with=main_analyses(),
    output:
        table=report("results/tables/dfn_ablation.csv", caption="../report/dfn_ablation.rst", category="Tables"),
        share="results/tables/dfn_quartz_share.json",
    log:
        "logs/analysis/table_ablation.log",
    shell:
        "egbm analyse ablation --with-dfn {input.with_dfn} --without-dfn {input.without_dfn}"
        " --out {output.table} --share-out {output.share} > {log} 2>&1"


# K_IC and crack counts against the weakening factor alpha_m (beyond the paper).
rule table_alpha_sweep:
    benchmark:
        "results/benchmarks/analysis/table_alpha_sweep.tsv"
    message:
        "Weakening-factor sweep table"
    conda:
        "../envs/egbm.yaml"
    input:
        sweep_analyses(),
    output:
        report("results/tables/alpha_sweep.csv", caption="../report/alpha_sweep.rst", category="Tables"),
    log:
        "logs/analysis/table_alpha_sweep.log",
    shell:
        "egbm analyse alpha-sweep --runs {input} --out {output} > {log} 2>&1"


# Cracking-pattern types (section 5.4) and their sensitivity to the cut-offs.
rule table_classification:
    message:
        "Cracking-pattern classification (Figure 20 types)"
    conda:
        "../envs/egbm.yaml"
    input:
        rules.table_runs.output,
    output:
        classes=report("results/tables/classification.csv", caption="../report/classification.rst",
                       category="Tables"),
        sensitivity="results/tables/classification_sensitivity.csv",
        cuts="results/tables/classification_cuts.json",
    log:
        "logs/analysis/table_classification.log",
    benchmark:
        "results/benchmarks/analysis/table_classification.tsv"
    params:
        cfg=RESOLVED_CONFIG,
        trigger=lambda w: json.dumps({"classification": config["classification"],
                                      "seed": config["seeds"]["bootstrap"]}, sort_keys=True),
    shell:
        "egbm analyse classify --runs {input} --config {params.cfg}"
        " --out {output.classes} --sensitivity-out {output.sensitivity} --cuts-out {output.cuts} > {log} 2>&1"


# EGBM against VGBM as statistics: bootstrap CIs of group means and a rank test.
rule table_groups:
    message:
        "EGBM against VGBM statistics"
    conda:
        "../envs/egbm.yaml"
    input:
        rules.table_runs.output,
    output:
        report("results/tables/egbm_vs_vgbm.csv", caption="../report/egbm_vs_vgbm.rst", category="Tables"),
    log:
        "logs/analysis/table_groups.log",
    benchmark:
        "results/benchmarks/analysis/table_groups.tsv"
    params:
        seed=config["seeds"]["bootstrap"],
    shell:
        "egbm analyse compare --runs {input} --seed {params.seed} --out {output} > {log} 2>&1"


def claims_cracks():
    return [f"results/runs/{s}/dfn-on/cracks.csv" for s in IMAGE_IDS]


# The paper's mechanism claims (sections 5.2-5.4) as tested statements: statistic, 95 % CI or
# p, n and a verdict per claim (docs/results.md).
rule table_claims:
    input:
        runs=rules.table_runs.output,
        classes=rules.table_classification.output.classes,
        cuts=rules.table_classification.output.cuts,
        ablation=lambda w: rules.table_ablation.output.table if ablation_ids() else [],
        share=lambda w: rules.table_ablation.output.share if ablation_ids() else [],
        cracks=claims_cracks(),
        models=lambda w: [f"results/models/{s}/dfn-on.npz" for s in ablation_ids()],
    output:
        report("results/tables/claims.csv", caption="../report/claims.rst", category="Tables"),
    log:
        "logs/analysis/table_claims.log",
    benchmark:
        "results/benchmarks/analysis/table_claims.tsv"
    params:
        ablation=lambda w, input: f"--ablation {input.ablation}" if input.ablation else "",
        share=lambda w, input: f"--quartz-share {input.share}" if input.share else "",
        models=lambda w, input: f"--models {' '.join(input.models)}" if input.models else "",
        cfg=RESOLVED_CONFIG,
        trigger=lambda w: json.dumps({"claims": config.get("claims"),
                                      "seed": config["seeds"]["bootstrap"]}, sort_keys=True),
    message:
        "The paper's claims as tested statements (claims.csv)"
    conda:
        "../envs/egbm.yaml"
    shell:
        "egbm analyse claims --runs {input.runs} --classes {input.classes} --cuts {input.cuts}"
        " {params.ablation} {params.share} --cracks {input.cracks} {params.models}"
        " --config {params.cfg} --out {output} > {log} 2>&1"


# Every comparison with the paper's numbers that docs/results.md makes, as one table.
rule table_paper_comparison:
    input:
        runs=rules.table_runs.output,
        ablation=lambda w: rules.table_ablation.output.table if ablation_ids() else [],
        share=lambda w: rules.table_ablation.output.share if ablation_ids() else [],
        calibration=lambda w: ["results/calibration/calibration.json"] if calibration_enabled() else [],
    output:
        report("results/tables/paper_comparison.csv", caption="../report/paper_comparison.rst",
               category="Tables"),
    log:
        "logs/analysis/table_paper_comparison.log",
    benchmark:
        "results/benchmarks/analysis/table_paper_comparison.tsv"
    params:
        ablation=lambda w, input: f"--ablation {input.ablation}" if input.ablation else "",
        share=lambda w, input: f"--quartz-share {input.share}" if input.share else "",
        calibration=lambda w, input: f"--calibration {input.calibration[0]}" if input.calibration else "",
        specimen=config["calibration"]["specimen"],
    message:
        "Measured numbers next to the paper's (paper_comparison.csv)"
    conda:
        "../envs/egbm.yaml"
    shell:
        "egbm analyse paper-comparison --runs {input.runs} {params.ablation} {params.share}"
        " {params.calibration} --calibration-specimen {params.specimen} --out {output} > {log} 2>&1"
