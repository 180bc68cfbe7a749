# Snakemake workflow profile for running egbm on a Slurm cluster:
#
#   pip install --require-hashes -r environment-slurm.lock     # adds the Slurm executor plugin
#   snakemake --workflow-profile profiles/slurm                # (add --configfile ... as usual)
#
# Run it from a login node inside a tmux/screen session; Snakemake submits one sbatch job per
# rule instance and polls Slurm until all are done. Each rule's own `threads` and
# `resources: mem_mb, runtime` (sized from the model by egbm.cluster) override the defaults
# below. See docs/slurm.md.
executor: slurm

# At most this many jobs queued or running at once. Lower it if your site limits submissions.
jobs: 100

default-resources:
  # --- adapt these two lines to your cluster (see `sinfo -s` and `sacctmgr show assoc user=$USER`)
  # slurm_partition: "compute"
  # slurm_account: "my_project"
  # Left commented out, the cluster's default partition is used and the account is guessed
  # from your recent jobs (or none is passed).
  # --- fallbacks for rules that declare nothing (the light ones); heavy rules declare their own
  mem_mb: 2000
  runtime: 60          # minutes of wall time (sbatch -t)

# Shared file systems can show a job's output on the login node some seconds late.
latency-wait: 60
# A job killed for time or memory is retried once (rules may scale resources with `attempt`).
retries: 1
rerun-incomplete: true
keep-going: true
printshellcmds: true

# Executor settings (snakemake-executor-plugin-slurm). Job logs: .snakemake/slurm_logs/.
# Sites without accounting (no sacct) need: slurm-status-command: squeue
slurm-init-seconds-before-status-checks: 20
