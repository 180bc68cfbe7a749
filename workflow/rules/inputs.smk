# Stand-in inputs: generated under resources/ when config marks them synthetic.
# A real photo or trace file simply lives at the configured path and these rules do not apply.


def synthetic_photo_names():
    return [p for p in PHOTOS if config["photos"][p].get("synthetic")]


def photo_composition(photo):
    comp = config["photos"][photo]["synthetic"]["composition"]
    return ",".join(f"{comp[m] / 100:.6f}" for m in ("quartz", "kfeldspar", "plagioclase", "biotite"))


def photo_thresholds(photo):
    th = config["photos"][photo]["thresholds"]
    return f"{th['L_biotite_quartz']},{th['L_quartz_feldspar']},{th['b_kfeldspar']}"


# A stand-in granite photograph with its ground truth (mineral and grain rasters) beside it.
rule synth_photo:
    conda:
        "../envs/egbm.yaml"
    output:
        photo="resources/photos/{photo}.png",
        truth="resources/photos/{photo}.truth.npz",
    log:
        "logs/inputs/synth_photo/{photo}.log",
    benchmark:
        "results/benchmarks/inputs/synth_photo/{photo}.tsv"
    params:
        index=lambda w: config["photos"][w.photo]["synthetic"]["index"],
        seed=lambda w: config["photos"][w.photo]["synthetic"]["seed"],
        composition=lambda w: photo_composition(w.photo),
        thresholds=lambda w: photo_thresholds(w.photo),
        pixel_size_mm=lambda w: config["photos"][w.photo]["pixel_size_mm"],
        size_px=lambda w: config["photos"][w.photo]["synthetic"].get("size_px", 2400),
    wildcard_constraints:
        photo="|".join(synthetic_photo_names()) or "NONE",
    threads: 1
    priority: lambda w: model_build_priority(photo=w.photo)
    message:
        "Generating the stand-in photograph {wildcards.photo}"
    shell:
        "egbm synth photo --specimen {params.index} --seed {params.seed} --out {output.photo}"
        " --pixel-size-mm {params.pixel_size_mm} --size-px {params.size_px} --composition {params.composition}"
        " --thresholds {params.thresholds} > {log} 2>&1"


if config["thinsection"]["synthetic"]:

    # Two stand-in thin sections: mineral maps and 1,110 traced microcracks (Table 2 counts).
    rule synth_thinsections:
        conda:
            "../envs/egbm.yaml"
        output:
            traces="resources/thinsections/traces.csv",
            areas="resources/thinsections/areas.csv",
            manifest="resources/thinsections/thinsections.json",
        log:
            "logs/inputs/synth_thinsections.log",
        benchmark:
            "results/benchmarks/inputs/synth_thinsections.tsv"
        params:
            seed=config["seeds"]["synth_thinsections"],
        threads: 1
        priority: model_build_priority()
        message:
            "Generating the stand-in thin sections"
        shell:
            "egbm synth thinsections --seed {params.seed} --out-dir resources/thinsections > {log} 2>&1"


# The stand-in photographs beside their truth maps (a look at the inputs).
rule figure_inputs:
    benchmark:
        "results/benchmarks/inputs/figure_inputs.tsv"
    conda:
        "../envs/egbm.yaml"
    input:
        photos=expand("resources/photos/{photo}.png", photo=synthetic_photo_names()),
    output:
        report("results/figures/inputs_photos_truth.png", caption="../report/inputs_photos.rst",
               category="Inputs"),
    log:
        "logs/inputs/figure_inputs.log",
    message:
        "Drawing the stand-in photographs beside their truth"
    shell:
        "egbm synth figure --photos {input.photos} --out {output} > {log} 2>&1"
