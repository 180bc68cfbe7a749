# Thin-section microcrack statistics (paper section 3; Table 2, Figure 7).


# Counts, P21, length and orientation fits per mineral; stats.json drives the DFN.
rule thinsection_stats:
    conda:
        "../envs/egbm.yaml"
    input:
        traces=config["thinsection"]["traces"],
        areas=config["thinsection"]["areas"],
    output:
        stats="results/thinsection/stats.json",
        table2="results/thinsection/table2.csv",
        figure7=report("results/thinsection/figure7_quartz.png", caption="../report/figure7.rst",
                       category="Thin sections"),
        rose="results/thinsection/rose_quartz.png",
    log:
        "logs/thinsection/thinsection_stats.log",
    benchmark:
        "results/benchmarks/thinsection/thinsection_stats.tsv"
    params:
        cfg=RESOLVED_CONFIG,
        trigger=lambda w: json.dumps({"thinsection": config["thinsection"],
                                      "seed": config["seeds"]["bootstrap"]}, sort_keys=True),
    threads: 1
    priority: model_build_priority()
    message:
        "Fitting the thin-section microcrack statistics"
    shell:
        "egbm stats --traces {input.traces} --areas {input.areas} --config {params.cfg}"
        " --out results/thinsection > {log} 2>&1"


# Table 2 as a study table.
rule table2:
    benchmark:
        "results/benchmarks/thinsection/table2.tsv"
    message:
        "Table 2 (microcrack statistics)"
    conda:
        "../envs/egbm.yaml"
    input:
        rules.thinsection_stats.output.table2,
    output:
        report("results/tables/table2_microcracks.csv", caption="../report/table2.rst", category="Tables"),
    log:
        "logs/thinsection/table2.log",
    shell:
        "cp {input} {output} 2> {log}"
