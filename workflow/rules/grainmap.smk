# Thin-section grain maps (paper Appendix A3): composition (A2), equivalent diameters (A1),
# Figure A2 and the Table A2 check; their per-mineral laws drive the VGBMs.
# A real grain map lives at voronoi.grain_maps.<VGBM>.file; stand-ins (with `synthetic`) are generated.

GRAIN_MAPS = config["voronoi"].get("grain_maps", {})
GRAIN_SIZES_FROM = VoronoiSettings.from_config(config).grain_sizes_from
GRAINMAP_OUTPUTS = ((["results/figures/figureA2_grain_sizes.png", "results/tables/tableA2_grain_maps.csv"]
                     if GRAIN_MAPS else [])
                    + ([f"results/tables/vgbm_{GRAIN_SIZES_FROM}.csv"] if VORONOI_IDS else []))


def synthetic_grain_maps():
    return [k for k, v in GRAIN_MAPS.items() if v.get("synthetic")]


def grain_map_inputs(w):
    entry = GRAIN_MAPS[w.section]
    files = {"map": entry["file"]}
    if Path(entry["file"]).suffix.lower() in (".png", ".tif", ".tiff"):
        files["minerals"] = entry.get("minerals_csv", str(Path(entry["file"]).with_suffix("")) + ".minerals.csv")
    if entry.get("synthetic"):
        files["truth"] = f"resources/grainmaps/{w.section}.truth.json"
    return files


def percent_pairs(comp):
    return ",".join(f"{m}={comp[m]}" for m in ("quartz", "kfeldspar", "plagioclase", "biotite"))


def grain_map_flags(w):
    entry = GRAIN_MAPS[w.section]
    flags = []
    for key, flag in (("pixel_size_mm", "--pixel-size-mm"), ("unit_mm", "--unit-mm"),
                      ("mineral_field", "--mineral-field"), ("minerals_csv", "--minerals-csv")):
        if key in entry:
            flags.append(f"{flag} {entry[key]}")
    if entry.get("synthetic"):
        flags.append(f"--truth resources/grainmaps/{w.section}.truth.json")
    comp = config["voronoi"]["compositions"].get(w.section)
    if comp:
        flags.append(f"--reference {percent_pairs(comp)}")
    return " ".join(flags)


# A stand-in grain map with a Table A2 composition: label PNG + CSV, GeoJSON polygons, truth.
rule synth_grainmap:
    output:
        png="resources/grainmaps/{section}.png",
        csv="resources/grainmaps/{section}.minerals.csv",
        geojson="resources/grainmaps/{section}.geojson",
        truth="resources/grainmaps/{section}.truth.json",
    log:
        "logs/inputs/synth_grainmap/{section}.log",
    benchmark:
        "results/benchmarks/inputs/synth_grainmap/{section}.tsv"
    wildcard_constraints:
        section="|".join(synthetic_grain_maps()) or "NONE",
    params:
        seed=lambda w: GRAIN_MAPS[w.section]["synthetic"]["seed"],
        composition=lambda w: ",".join(str(config["voronoi"]["compositions"][w.section][m])
                                       for m in ("quartz", "kfeldspar", "plagioclase", "biotite")),
        pixel=lambda w: GRAIN_MAPS[w.section]["pixel_size_mm"],
    threads: 1
    priority: cluster.PRIORITY_UNLOCKS_RUN
    message:
        "Generating the stand-in grain map {wildcards.section}"
    conda:
        "../envs/egbm.yaml"
    shell:
        "egbm synth grainmap --seed {params.seed} --name {wildcards.section} --out-dir resources/grainmaps"
        " --composition {params.composition} --pixel-size-mm {params.pixel} > {log} 2>&1"


# Appendix A3 on one grain map: per-mineral counts, De lognormal with a bootstrap CI, composition.
rule grainmap_analysis:
    input:
        unpack(grain_map_inputs),
    output:
        sizes="results/grainmaps/{section}/grain_sizes.json",
        crystals="results/grainmaps/{section}/crystals.csv",
        table="results/grainmaps/{section}/table.csv",
    log:
        "logs/grainmap/analysis/{section}.log",
    benchmark:
        "results/benchmarks/grainmap/analysis/{section}.tsv"
    wildcard_constraints:
        section="|".join(GRAIN_MAPS) or "NONE",
    params:
        flags=grain_map_flags,
        cfg=RESOLVED_CONFIG,
        trigger=lambda w: config_slice("voronoi", "seeds"),
    threads: 1
    priority: cluster.PRIORITY_UNLOCKS_RUN
    message:
        "Grain-map analysis (Appendix A3) of {wildcards.section}"
    conda:
        "../envs/egbm.yaml"
    shell:
        "egbm grains analyse --map {input.map} {params.flags} --config {params.cfg}"
        " --name {wildcards.section}"
        " --out-dir results/grainmaps/{wildcards.section} > {log} 2>&1"


# Figure A2: per-mineral De histograms with the fitted lognormal, one row per grain map.
rule figure_a2:
    input:
        expand("results/grainmaps/{section}/grain_sizes.json", section=list(GRAIN_MAPS)),
    output:
        report("results/figures/figureA2_grain_sizes.png", caption="../report/figureA2.rst",
               category="Thin sections"),
    log:
        "logs/grainmap/figure_a2.log",
    benchmark:
        "results/benchmarks/grainmap/figure_a2.tsv"
    params:
        dirs=expand("results/grainmaps/{section}", section=list(GRAIN_MAPS)),
    message:
        "Figure A2 (grain-size distributions per mineral)"
    conda:
        "../envs/egbm.yaml"
    shell:
        "egbm grains figure --dirs {params.dirs} --out {output} > {log} 2>&1"


# The Table A2 check: measured composition per grain map against the paper's (0.5 points).
rule table_a2_check:
    input:
        expand("results/grainmaps/{section}/table.csv", section=list(GRAIN_MAPS)),
    output:
        report("results/tables/tableA2_grain_maps.csv", caption="../report/tableA2.rst", category="Tables"),
    log:
        "logs/grainmap/table_a2_check.log",
    benchmark:
        "results/benchmarks/grainmap/table_a2_check.tsv"
    params:
        dirs=expand("results/grainmaps/{section}", section=list(GRAIN_MAPS)),
    message:
        "Table A2 check (thin-section compositions)"
    conda:
        "../envs/egbm.yaml"
    shell:
        "egbm grains table --dirs {params.dirs} --out {output} > {log} 2>&1"


# Per VGBM: K_IC and intergranular share beside the EGBMs' mean, named by the grain-size source
# (run once more with voronoi.grain_sizes_from: photos for the photo-sized VGBMs).
rule table_vgbm:
    input:
        runs="results/tables/scb_runs.csv",
        builds=expand("results/models/{specimen}/build.json", specimen=VORONOI_IDS),
    output:
        report(f"results/tables/vgbm_{GRAIN_SIZES_FROM}.csv", caption="../report/vgbm_table.rst",
               category="Tables"),
    log:
        "logs/grainmap/table_vgbm.log",
    benchmark:
        "results/benchmarks/grainmap/table_vgbm.tsv"
    params:
        source=GRAIN_SIZES_FROM,
    message:
        "VGBM table (K_IC and intergranular share per VGBM)"
    conda:
        "../envs/egbm.yaml"
    shell:
        "egbm grains vgbm-table --runs-table {input.runs} --builds {input.builds}"
        " --grain-sizes-from {params.source} --out {output} > {log} 2>&1"
