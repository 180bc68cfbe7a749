# egbm: the extended grain-based model study as a Snakemake workflow.
# `snakemake -c2` reproduces the whole study (paper profile); `--configfile config/profiles/quick.yaml`
# gives the coarse profile used by the tests. All logic lives in the egbm package; rules call its CLI.

from snakemake.utils import min_version

min_version("9.0")


configfile: "config/config.yaml"


# Validation, the specimen sheet, path helpers and target lists.
include: "workflow/rules/common.smk"
# Stages in data-flow order.
include: "workflow/rules/inputs.smk"
include: "workflow/rules/thinsection.smk"
include: "workflow/rules/grainmap.smk"
include: "workflow/rules/imaging.smk"
include: "workflow/rules/specimen.smk"
include: "workflow/rules/simulate.smk"
include: "workflow/rules/analysis.smk"
include: "workflow/rules/figures.smk"
# Separate targets, not part of the default run.
include: "workflow/rules/calibration.smk"
include: "workflow/rules/fidelity.smk"


report: "workflow/report/workflow.rst"


onstart:
    print(f"egbm: {len(SPECIMENS)} specimens, profile particles r_min = {config['particles']['r_min_mm']} mm")


onsuccess:
    # Provenance beside every result directory: resolved config, seeds, package version, commit.
    from egbm.io import write_provenance

    _dirs = [Path("results")] + [p for pattern in ("thinsection", "imaging/*", "specimen/*", "models/*",
                                                     "runs/*/*", "tables", "figures")
                                 for p in Path("results").glob(pattern) if p.is_dir()]
    for _d in _dirs:
        if (_d / "provenance.json").exists() and _d != Path("results"):
            continue  # the stage wrote its own (with its inputs)
        write_provenance(_d, dict(config), seed=config["seeds"]["packing"], seeds=config["seeds"])
    print(f"egbm: provenance written to {len(_dirs)} result directories")


onerror:
    print("egbm: a job failed; its log is under logs/ (see the message above).")


rule all:
    default_target: True
    input:
        get_final_outputs(),
