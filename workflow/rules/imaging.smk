# Image processing (paper section 2; Table 1, Figures 2, 3, 5, A2).


# Segment one photograph in L*a*b*, enhance it and vectorise its grain fabric.
rule segment_photo:
    conda:
        "../envs/egbm.yaml"
    input:
        photo=lambda w: config["photos"][w.photo]["file"],
    output:
        labels="results/imaging/{photo}/labels.png",
        grains="results/imaging/{photo}/grains.npz",
        fabric="results/imaging/{photo}/fabric.geojson",
        boundaries="results/imaging/{photo}/boundaries.csv",
        summary="results/imaging/{photo}/summary.json",
        table="results/imaging/{photo}/grains.csv",
    log:
        "logs/imaging/segment_photo/{photo}.log",
    benchmark:
        "results/benchmarks/imaging/segment_photo/{photo}.tsv"
    params:
        pixel_size_mm=lambda w: config["photos"][w.photo]["pixel_size_mm"],
        thresholds=lambda w: photo_thresholds(w.photo),
        median=config["imaging"]["median_radius_px"],
        speck=config["imaging"]["min_speck_area_px"],
        simplify=config["imaging"]["simplify_tolerance_px"],
        outdir="results/imaging/{photo}",
    threads: 1
    resources:
        mem_mb=4000,
    message:
        "Segmenting and vectorising the photograph {wildcards.photo}"
    shell:
        "egbm segment {input.photo} --pixel-size-mm {params.pixel_size_mm} --thresholds {params.thresholds}"
        " --median-radius-px {params.median} --min-speck-px {params.speck} --simplify-px {params.simplify}"
        " --out {params.outdir} > {log} 2>&1"


# Per-mineral grain-size distributions pooled over the photographs (input of the Voronoi GBMs).
rule pool_grain_sizes:
    benchmark:
        "results/benchmarks/imaging/pool_grain_sizes.tsv"
    conda:
        "../envs/egbm.yaml"
    input:
        expand("results/imaging/{photo}/grains.csv", photo=PHOTOS),
    output:
        "results/imaging/grain_sizes.json",
    log:
        "logs/imaging/pool_grain_sizes.log",
    message:
        "Pooling grain-size statistics over the photographs"
    shell:
        "egbm grain-sizes {input} --out {output} > {log} 2>&1"
