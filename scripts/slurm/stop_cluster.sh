#!/usr/bin/env bash
# Stop the test cluster started by scripts/slurm/start_cluster.sh and remove its state directory.
# Only the daemons whose pid files lie in EGBM_SLURM_DIR are signalled (by pid, after checking
# that the pid still belongs to that program); safe to run when nothing is running.
set -uo pipefail

state_dir="${EGBM_SLURM_DIR:-/tmp/egbm-slurm}"
log() { printf '[stop_cluster %(%H:%M:%S)T] %s\n' -1 "$*" >&2; }

if [[ ! -d "$state_dir" ]]; then
    log "nothing to stop ($state_dir does not exist)"
    exit 0
fi

if [[ ! -f "$state_dir/.egbm-slurm" ]]; then
    echo "$state_dir was not made by start_cluster.sh (no .egbm-slurm marker); not touching it" >&2
    exit 2
fi

# Cancel jobs first so that slurmd does not leave job steps behind.
if [[ -f "$state_dir/etc/slurm.conf" ]] && command -v scancel >/dev/null; then
    SLURM_CONF="$state_dir/etc/slurm.conf" timeout 10 scancel --quiet --full --partition=debug \
        2>/dev/null || true
fi

stop_pid_file() {
    local name=$1 pid_file=$2 pid
    [[ -f "$pid_file" ]] || return 0
    pid="$(tr -dc 0-9 <"$pid_file")"
    [[ -n "$pid" ]] || return 0
    # Guard against a recycled pid: only signal the program we started.
    if [[ "$(cat "/proc/$pid/comm" 2>/dev/null)" != "$name" ]]; then
        return 0
    fi
    log "stopping $name (pid $pid)"
    kill -TERM "$pid" 2>/dev/null || return 0
    for _ in $(seq 100); do
        kill -0 "$pid" 2>/dev/null || return 0
        sleep 0.1
    done
    log "$name did not stop within 10 s; killing it"
    kill -KILL "$pid" 2>/dev/null || true
}

stop_pid_file slurmd "$state_dir/run/slurmd.pid"
stop_pid_file slurmctld "$state_dir/run/slurmctld.pid"
stop_pid_file munged "$state_dir/run/munged.pid"

# slurmstepd processes of jobs still running from this cluster (their spool dir is ours).
for proc in /proc/[0-9]*; do
    if [[ "$(cat "$proc/comm" 2>/dev/null)" == slurmstepd ]] \
        && tr '\0' ' ' <"$proc/cmdline" 2>/dev/null | grep -q -- "$state_dir"; then
        kill -KILL "${proc#/proc/}" 2>/dev/null || true
    fi
done

system_conf=/etc/slurm/slurm.conf
if [[ -L "$system_conf" && "$(readlink "$system_conf")" == "$state_dir/etc/slurm.conf" ]]; then
    rm -f "$system_conf"
fi
rm -rf -- "$state_dir"
log "stopped; removed $state_dir"
