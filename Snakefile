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
    # every egbm command recorded its output's provenance beside it (provenance.json: command,
    # inputs with SHA-256, seed, resolved config, version, commit; egbm.io.record_provenance);
    # the study's own, results/provenance.json, is written with results/config/resolved.yaml
    print("egbm: done; provenance.json beside every result")


onerror:
    print("egbm: a job failed; its log is under logs/ (see the message above).")


rule all:
    default_target: True
    input:
        get_final_outputs(),
