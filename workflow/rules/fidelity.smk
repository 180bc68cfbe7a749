# Fidelity study (docs/fidelity.md): wall time against error, one knob at a time.
# Not part of the default run: `snakemake -c2 fidelity`. Everything lives under results/fidelity/
# except the study table and figure. Specimens: config fidelity.specimens (default EGBM-1, VGBM-1).

from egbm.experiments.fidelity import (DEFAULT_KNOBS, base_from_config, expand_grid,
                                      grading_flags, grading_zone_from_config, run_arguments)
from egbm.experiments.fidelity import packing_tag as fidelity_packing_tag

FIDELITY_SPECIMENS = [s for s in FidelitySettings.from_config(config).specimens if s in ALL_IDS]
# the base setting is the default profile's numerics (dem.*, loading.*) at fidelity.base_r_min_mm
FIDELITY_BASE = base_from_config(config)
FIDELITY_GRID = {}  # run_id -> (`egbm fidelity run` arguments of its settings, packing tag)
for _row in expand_grid(FIDELITY_BASE, DEFAULT_KNOBS):
    FIDELITY_GRID.setdefault(_row["run_id"], (
        " ".join(run_arguments(_row, FIDELITY_BASE)),
        fidelity_packing_tag(_row["settings"]["r_min"], _row["settings"]["coarse_factor"])))
FIDELITY_ZONE = grading_zone_from_config(config)


def fidelity_packing_flags(w):
    """--r-min-mm and the grading flags of a packing tag r<mm>[-g<factor>]."""
    rmin, _, coarse = w.tag[1:].partition("-g")
    return " ".join(["--r-min-mm", rmin, *grading_flags(float(coarse or 1.0), FIDELITY_ZONE)])


def fidelity_runs():
    return [f"results/fidelity/runs/{s}/{r}/analysis.json"
            for s in FIDELITY_SPECIMENS for r in FIDELITY_GRID]


# A packing at one particle size (the particle-size knob); seed and geometry from the config.
rule fidelity_packing:
    message:
        "Fidelity study: packing {wildcards}"
    conda:
        "../envs/egbm.yaml"
    output:
        "results/fidelity/packings/{tag}.npz",
    log:
        "logs/fidelity/packing-{tag}.log",
    wildcard_constraints:
        tag=r"r[0-9.]+(-g[0-9.]+)?",
    benchmark:
        "results/benchmarks/fidelity/packing-{tag}.tsv"
    params:
        cfg=RESOLVED_CONFIG,
        flags=fidelity_packing_flags,
    shell:
        "egbm build packing --config {params.cfg} {params.flags} --out {output} > {log} 2>&1"


def fidelity_model_inputs(w):
    inputs = {"packing": f"results/fidelity/packings/{w.tag}.npz",
              "stats": "results/thinsection/stats.json"}
    if w.specimen in IMAGE_IDS:
        photo = image_row(w)["photo"]
        inputs["grains"] = f"results/imaging/{photo}/grains.npz"
        inputs["boundaries"] = f"results/imaging/{photo}/boundaries.csv"
    else:
        inputs["grain_sizes"] = vgbm_grain_sizes(w)
    return inputs


def fidelity_model_args(w, input):
    seed = specimen_seed("dfn" if w.specimen in IMAGE_IDS else "voronoi", w.specimen)
    if w.specimen in IMAGE_IDS:
        row = image_row(w)
        return (f"egbm --grains {input.grains} --boundaries {input.boundaries}"
                f" --centre-mm {row['centre_x_mm']} {row['centre_y_mm']}"
                f" --rotation-deg {row['rotation_deg']} --seed {seed}")
    return (f"vgbm --grain-sizes {input.grain_sizes}"
            f" --composition {SPECIMENS.loc[w.specimen, 'voronoi']} --seed {seed}"
            + (" --composition-from-grain-map" if GRAIN_SIZES_FROM == "thinsections" else ""))


# One specimen's model at one particle size (same build as specimen.smk, other packing).
rule fidelity_model:
    message:
        "Fidelity study: model {wildcards}"
    conda:
        "../envs/egbm.yaml"
    input:
        unpack(fidelity_model_inputs),
    output:
        "results/fidelity/models/{specimen}/{tag}.npz",
    log:
        "logs/fidelity/model-{specimen}-{tag}.log",
    wildcard_constraints:
        tag=r"r[0-9.]+(-g[0-9.]+)?",
    benchmark:
        "results/benchmarks/fidelity/model-{specimen}-{tag}.tsv"
    params:
        cfg=RESOLVED_CONFIG,
        args=fidelity_model_args,
    shell:
        "egbm build {params.args} --packing {input.packing} --stats {input.stats}"
        " --config {params.cfg} --specimen {wildcards.specimen} --out {output} > {log} 2>&1"


# One setting of the grid: the base with one knob changed, run and analysed.
rule fidelity_run:
    message:
        "Fidelity study: run {wildcards}"
    conda:
        "../envs/egbm.yaml"
    input:
        model=lambda w: f"results/fidelity/models/{w.specimen}/{FIDELITY_GRID[w.run_id][1]}.npz",
    output:
        "results/fidelity/runs/{specimen}/{run_id}/analysis.json",
    log:
        "logs/fidelity/run-{specimen}-{run_id}.log",
    benchmark:
        "results/benchmarks/fidelity/run-{specimen}-{run_id}.tsv"
    params:
        out="results/fidelity/runs/{specimen}/{run_id}",
        cfg=RESOLVED_CONFIG,
        setting=lambda w: FIDELITY_GRID[w.run_id][0],
    threads: 1
    shell:
        "egbm fidelity run --config {params.cfg} --model {input.model} {params.setting}"
        " --out {params.out} > {log} 2>&1"


# Errors against each knob's reference, the table and the speed-against-error figure.
rule fidelity_table:
    message:
        "Fidelity study: error and cost table"
    conda:
        "../envs/egbm.yaml"
    input:
        fidelity_runs(),
    output:
        table="results/tables/fidelity.csv",
        figure="results/figures/fidelity_pareto.png",
    log:
        "logs/fidelity/table.log",
    benchmark:
        "results/benchmarks/fidelity/table.tsv"
    params:
        cfg=RESOLVED_CONFIG,
    shell:
        "egbm fidelity table --config {params.cfg} --runs {input} --out {output.table}"
        " --figure {output.figure} > {log} 2>&1"


rule fidelity:
    input:
        rules.fidelity_table.output,
