#!/usr/bin/env bash
# The real-Slurm test: start a single-node Slurm on localhost, run a workflow once locally and
# once through `snakemake --executor slurm --workflow-profile profiles/slurm`, check that every
# job of the second run went through Slurm and that both runs wrote identical results, then stop
# the cluster. Bounded in time; cleans up (cluster, scratch copies) on every exit path.
#
#   tests/slurm/run_slurm_test.sh                  # the toy workflow in tests/slurm/toy
#   tests/slurm/run_slurm_test.sh workflow [TARGET ...]
#                                                  # the real workflow, quick profile; TARGET
#                                                  # defaults to the workflow's default target
# Environment:
#   EGBM_SLURM_RUN_TIMEOUT  seconds allowed for each of the two workflow runs (default 1800)
#   EGBM_SLURM_CONFIGFILE   config overlay for `workflow` (default config/profiles/quick.yaml)
#   EGBM_SLURM_COMPARE      paths compared between the runs (default "results" for the toy,
#                           "results resources" for the workflow; logs/ and benchmarks/ are
#                           timings and never compared)
#   EGBM_SLURM_REPORT       write a JSON summary (timings, job counts, verdict) to this file
#   EGBM_SLURM_KEEP=1       keep the scratch copies (their path is printed) for inspection
#   EGBM_SLURM_SNAKEMAKE    the snakemake to use (default: .venv/bin/snakemake of this repo)
# Exit status: 0 results equal, 1 a run failed or results differ, 2 bad usage / setup.
set -euo pipefail

repo="$(cd "$(dirname "${BASH_SOURCE[0]}")/../.." && pwd)"
mode="${1:-toy}"
shift || true
targets=("$@")
run_timeout="${EGBM_SLURM_RUN_TIMEOUT:-1800}"
snakemake="${EGBM_SLURM_SNAKEMAKE:-$repo/.venv/bin/snakemake}"
python="$(dirname "$snakemake")/python"
# Rules call the `egbm` command of the same environment; Slurm jobs inherit PATH (--export=ALL).
PATH="$(dirname "$snakemake"):$PATH"
export PATH
export NUMBA_CACHE_DIR="${NUMBA_CACHE_DIR:-$repo/.numba_cache}" MPLBACKEND="${MPLBACKEND:-Agg}"
t_start=$SECONDS

log() { printf '[slurm-test %(%H:%M:%S)T] %s\n' -1 "$*" >&2; }

case "$mode" in
    toy)
        source_dir="$repo/tests/slurm/toy"
        config_args=()
        compare_paths="${EGBM_SLURM_COMPARE:-results}"
        ;;
    workflow)
        source_dir="$repo"
        config_args=(--configfile "${EGBM_SLURM_CONFIGFILE:-config/profiles/quick.yaml}")
        # resources/ holds the stand-in inputs the workflow generates itself.
        compare_paths="${EGBM_SLURM_COMPARE:-results resources}"
        ;;
    *)
        echo "usage: $0 [toy | workflow [TARGET ...]]" >&2
        exit 2
        ;;
esac
[[ -x "$snakemake" ]] || { echo "no snakemake at $snakemake (run 'make venv')" >&2; exit 2; }

if [[ -z "${EGBM_SLURM_IN_NETNS:-}" ]]; then
    # Installs need the package registries, so they happen before leaving the network.
    # The executor plugin is an optional extra with its own hashed lock (a superset of
    # environment.lock with identical pins, so this changes nothing else in the venv).
    if ! "$python" -c "import snakemake_executor_plugin_slurm" 2>/dev/null; then
        log "installing the Slurm executor plugin from environment-slurm.lock"
        "$python" -m pip install --quiet --require-hashes -r "$repo/environment-slurm.lock"
    fi
    "$repo/scripts/slurm/start_cluster.sh" --install-only
    # The rest runs in a private network namespace whose only interface is loopback: the
    # daemons (which listen on every interface) are unreachable from outside, their ports
    # cannot clash with anything on the machine, and no traffic can leave it.
    if command -v unshare >/dev/null && command -v ip >/dev/null \
        && unshare --net true 2>/dev/null; then
        exec unshare --net -- env EGBM_SLURM_IN_NETNS=1 bash "$0" "$mode" "${targets[@]}"
    fi
    log "no private network namespace here; the daemons are used over 127.0.0.1 only"
elif [[ "$EGBM_SLURM_IN_NETNS" == 1 ]]; then
    ip link set lo up
    # Slurm looks its listen address up with AI_ADDRCONFIG, which ignores 127.0.0.1; a second
    # address in the loopback range satisfies it (still nothing but loopback in here).
    ip addr add 127.0.0.2/8 dev lo
    EGBM_SLURM_IN_NETNS=2
    log "in a private network namespace (loopback only)"
fi

scratch="$(mktemp -d /tmp/egbm-slurm-test.XXXXXX)"
export EGBM_SLURM_DIR="$scratch/cluster"
cluster_started=0
child=""
# Runs a command in DIR with its output in LOG, bounded by run_timeout. It runs in the
# background so that a signal to this script is handled at once (bash defers traps while a
# foreground command runs): finish() then stops it before stopping the cluster.
run_bounded() {
    local dir=$1 log_file=$2
    shift 2
    # setsid: its own process group, so that finish() can stop snakemake and all it started.
    (cd "$dir" && exec setsid timeout "$run_timeout" "$@") >"$log_file" 2>&1 &
    child=$!
    local rc=0
    wait "$child" || rc=$?
    child=""
    return $rc
}
# shellcheck disable=SC2317  # called by the EXIT trap
finish() {
    local rc=$?
    if [[ -n "$child" ]] && kill -0 "$child" 2>/dev/null; then
        # Ask snakemake to stop (it cancels its Slurm jobs), then force its process group.
        kill -TERM -- "-$child" 2>/dev/null || true
        for _ in $(seq 30); do kill -0 -- "-$child" 2>/dev/null || break; sleep 0.5; done
        kill -KILL -- "-$child" 2>/dev/null || true
    fi
    if [[ $cluster_started == 1 ]]; then
        "$repo/scripts/slurm/stop_cluster.sh" || true
    fi
    if [[ "${EGBM_SLURM_KEEP:-0}" == 1 ]]; then
        log "kept scratch copies in $scratch"
    else
        rm -rf -- "$scratch"
    fi
    log "finished with exit status $rc after $(( SECONDS - t_start )) s"
}
trap finish EXIT
trap 'exit 130' INT TERM

# Two copies of the workflow (tracked and untracked-but-not-ignored files only, so no results,
# .snakemake or logs come along): one per run, so neither run can see the other's outputs.
copy_workflow() {
    local dest=$1
    mkdir -p "$dest"
    if git -C "$source_dir" rev-parse --show-toplevel >/dev/null 2>&1; then
        # shellcheck disable=SC2016  # the inner sh expands "$f"
        (cd "$source_dir" && git ls-files -z --cached --others --exclude-standard -- . \
            | xargs -0 -r sh -c 'for f; do [ -e "$f" ] && printf "%s\0" "$f"; done' _ \
            | tar --null -T - -cf -) | tar -C "$dest" -xf -
    else
        cp -a "$source_dir/." "$dest/"
    fi
}
copy_workflow "$scratch/local"
copy_workflow "$scratch/slurm"

t0=$SECONDS
"$repo/scripts/slurm/start_cluster.sh"
cluster_started=1
# shellcheck disable=SC1091
source "$EGBM_SLURM_DIR/env.sh"
t_cluster=$(( SECONDS - t0 ))

# The local reference run: what `make run` does, on the same cores.
log "local run: snakemake -c2 ${config_args[*]} ${targets[*]}"
t0=$SECONDS
local_rc=0
# Targets go first: --configfile takes any number of values and would swallow them.
run_bounded "$scratch/local" "$scratch/local.log" \
    "$snakemake" "${targets[@]}" -c2 "${config_args[@]}" || local_rc=$?
t_local=$(( SECONDS - t0 ))
if [[ $local_rc != 0 ]]; then
    tail -n 40 "$scratch/local.log" >&2
    log "local run failed (exit $local_rc)"
    exit 1
fi

# The run through the executor, with the repository's profile unchanged. Only settings that
# belong to this test cluster are given here: it has no accounting database (so job status
# comes from squeue, which keeps finished jobs for MinJobAge), and it answers fast.
log "slurm run: snakemake --workflow-profile profiles/slurm ${config_args[*]} ${targets[*]}"
t0=$SECONDS
slurm_rc=0
run_bounded "$scratch/slurm" "$scratch/slurm.log" \
    "$snakemake" "${targets[@]}" --executor slurm --workflow-profile "$repo/profiles/slurm" \
    --slurm-status-command squeue --slurm-init-seconds-before-status-checks 3 \
    --slurm-keep-successful-logs --latency-wait 5 "${config_args[@]}" || slurm_rc=$?
t_slurm=$(( SECONDS - t0 ))
if [[ $slurm_rc != 0 ]]; then
    tail -n 60 "$scratch/slurm.log" >&2
    find "$scratch/slurm/.snakemake/slurm_logs" -name '*.log' 2>/dev/null | sort | tail -n 5 \
        | while read -r f; do { echo "=== $f"; tail -n 20 "$f"; } >&2; done
    log "slurm run failed (exit $slurm_rc)"
    exit 1
fi

# Jobs Slurm saw for this run (squeue keeps finished ones for MinJobAge seconds).
squeue --states=all --noheader --format='%i|%j|%T|%C|%m' >"$scratch/squeue.txt" || true

log "comparing ${compare_paths} of the two runs"
verdict_rc=0
read -r -a compare_list <<<"$compare_paths"
"$python" "$repo/tests/slurm/compare_runs.py" \
    --local "$scratch/local" --slurm "$scratch/slurm" \
    --local-log "$scratch/local.log" --slurm-log "$scratch/slurm.log" \
    --squeue "$scratch/squeue.txt" --mode "$mode" \
    --timings "cluster_start_s=$t_cluster" "local_run_s=$t_local" "slurm_run_s=$t_slurm" \
    --report "${EGBM_SLURM_REPORT:-$scratch/report.json}" \
    --paths "${compare_list[@]}" || verdict_rc=$?
log "timings: cluster start ${t_cluster} s, local run ${t_local} s, slurm run ${t_slurm} s"
exit $verdict_rc
