# How the Snakemake workflow catalog (https://snakemake.github.io/snakemake-workflow-catalog)
# shows this workflow. Configuration: config/README.md.
usage:
  mandatory-flags:
    desc: >-
      Run from the repository root, so that the conda environment's `--editable ../..` finds the
      egbm package. Without `--sdm conda` the rules use the egbm command of the interpreter that
      runs Snakemake (`make venv` builds it from environment.lock).
    flags: --cores 2
  software-stack-deployment:
    conda: true
    apptainer: false
    apptainer+conda: false
  report: true
