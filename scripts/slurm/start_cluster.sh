#!/usr/bin/env bash
# Start a throw-away single-node Slurm cluster on localhost (loopback only), for testing the
# workflow through `snakemake --executor slurm`. Runs as root, needs no systemd.
#
#   scripts/slurm/start_cluster.sh          # installs slurm-wlm + munge if missing, starts daemons
#   source "${EGBM_SLURM_DIR:-/tmp/egbm-slurm}/env.sh"   # sets SLURM_CONF for sbatch/squeue/...
#   scripts/slurm/stop_cluster.sh           # stops the daemons and removes the state directory
#   scripts/slurm/start_cluster.sh --install-only   # only install the packages (needs the registry)
#
# The daemons listen on all interfaces of the network namespace they start in (Slurm has no
# bind-address setting) and talk over 127.0.0.1 only; tests/slurm/run_slurm_test.sh starts them
# in a private network namespace whose only interface is loopback.
#
# Everything the cluster writes (config, munge key and socket, spool, state, logs) lives under
# EGBM_SLURM_DIR; the only file outside it is the link /etc/slurm/slurm.conf -> that config
# (refused if the machine already has a Slurm config), removed again by stop_cluster.sh.
# Environment knobs: EGBM_SLURM_DIR (state dir), EGBM_SLURM_CTLD_PORT / EGBM_SLURM_SLURMD_PORT
# (default 6817 / 6818), EGBM_SLURM_START_TIMEOUT (seconds to wait for the node, default 90),
# EGBM_SLURM_MIN_JOB_AGE (seconds a finished job stays visible to squeue, default 900).
# On failure the daemons already started are stopped again and the logs are printed.
set -euo pipefail

here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
state_dir="${EGBM_SLURM_DIR:-/tmp/egbm-slurm}"
ctld_port="${EGBM_SLURM_CTLD_PORT:-6817}"
slurmd_port="${EGBM_SLURM_SLURMD_PORT:-6818}"
start_timeout="${EGBM_SLURM_START_TIMEOUT:-90}"
min_job_age="${EGBM_SLURM_MIN_JOB_AGE:-900}"
node_name=localhost
system_conf=/etc/slurm/slurm.conf

log() { printf '[start_cluster %(%H:%M:%S)T] %s\n' -1 "$*" >&2; }

if [[ "$(id -u)" != 0 ]]; then
    echo "start_cluster.sh must run as root (it installs packages and runs slurmd)" >&2
    exit 2
fi

# --- 1. packages --------------------------------------------------------------------------
install_packages() {
    log "installing Debian packages slurmctld slurmd slurm-client munge"
    # Keep package scripts from starting services of their own (no systemd here, and our
    # daemons use private config and sockets); the policy file is removed again afterwards.
    local made_policy=0
    if [[ ! -e /usr/sbin/policy-rc.d ]]; then
        printf '#!/bin/sh\nexit 101\n' >/usr/sbin/policy-rc.d
        chmod +x /usr/sbin/policy-rc.d
        made_policy=1
    fi
    local rc=0
    timeout 600 apt-get update -qq || rc=$?
    if [[ $rc == 0 ]]; then
        DEBIAN_FRONTEND=noninteractive timeout 900 apt-get install -y -qq --no-install-recommends \
            slurmctld slurmd slurm-client munge >/dev/null || rc=$?
    fi
    if [[ $made_policy == 1 ]]; then rm -f /usr/sbin/policy-rc.d; fi
    return $rc
}
if ! command -v slurmctld >/dev/null || ! command -v slurmd >/dev/null \
    || ! command -v sbatch >/dev/null || ! command -v munged >/dev/null; then
    install_packages
fi
if [[ "${1:-}" == --install-only ]]; then
    exit 0
fi

if [[ -e "$state_dir/env.sh" ]]; then
    echo "a cluster already seems to run from $state_dir; run scripts/slurm/stop_cluster.sh first" >&2
    exit 2
fi
for port in "$ctld_port" "$slurmd_port"; do
    if (exec 3<>"/dev/tcp/127.0.0.1/$port") 2>/dev/null; then
        echo "port $port on 127.0.0.1 is already in use; set EGBM_SLURM_CTLD_PORT/" \
            "EGBM_SLURM_SLURMD_PORT or stop the other Slurm" >&2
        exit 2
    fi
done

# From here on, a failure stops what was started and removes the state directory.
cleanup_on_failure() {
    local rc=$?
    if [[ $rc != 0 ]]; then
        log "start failed (exit $rc); logs follow"
        for f in "$state_dir"/log/*.log; do
            [[ -f "$f" ]] && { echo "=== $f"; tail -n 30 "$f"; } >&2
        done
        EGBM_SLURM_DIR="$state_dir" "$here/stop_cluster.sh" >&2 || true
    fi
}
trap cleanup_on_failure EXIT

# --- 2. configuration ---------------------------------------------------------------------
mkdir -p "$state_dir"/{etc,munge,state,spool,log,run}
# stop_cluster.sh removes only a directory carrying this marker.
echo "egbm test cluster state; removed by scripts/slurm/stop_cluster.sh" >"$state_dir/.egbm-slurm"
chmod 0755 "$state_dir"
chmod 0700 "$state_dir/munge"
conf="$state_dir/etc/slurm.conf"

# Node size as slurmd sees it, so the node is not drained for "low RealMemory/CPUs".
hw="$(slurmd -C 2>/dev/null | head -n 1 || true)"
field() { sed -n "s/.*[[:space:]]$1=\([0-9]*\).*/\1/p" <<<"$hw"; }
cpus="$(field CPUs)"; boards="$(field Boards)"; sockets="$(field SocketsPerBoard)"
cores="$(field CoresPerSocket)"; threads="$(field ThreadsPerCore)"; mem="$(field RealMemory)"
if [[ -z "$cpus" || -z "$mem" ]]; then
    cpus="$(nproc)"; mem="$(( $(awk '/MemTotal/ {print $2}' /proc/meminfo) / 1024 ))"
    layout=""
else
    layout="Boards=$boards SocketsPerBoard=$sockets CoresPerSocket=$cores ThreadsPerCore=$threads"
fi
log "node $node_name: CPUs=$cpus RealMemory=${mem}MB"

cat >"$conf" <<EOF
# Generated by scripts/slurm/start_cluster.sh: a single-node test cluster on loopback.
ClusterName=egbmtest
SlurmctldHost=$node_name(127.0.0.1)
SlurmctldPort=$ctld_port
SlurmdPort=$slurmd_port
SlurmUser=root
SlurmdUser=root
AuthType=auth/munge
CredType=cred/munge
AuthInfo=socket=$state_dir/munge/munge.socket
StateSaveLocation=$state_dir/state
SlurmdSpoolDir=$state_dir/spool/slurmd
SlurmctldPidFile=$state_dir/run/slurmctld.pid
SlurmdPidFile=$state_dir/run/slurmd.pid
SlurmctldLogFile=$state_dir/log/slurmctld.log
SlurmdLogFile=$state_dir/log/slurmd.log
SlurmctldDebug=info
SlurmdDebug=info
# No systemd and no cgroup delegation in a container: track processes through /proc and
# pin tasks to their allocated cores with sched_setaffinity.
ProctrackType=proctrack/linuxproc
TaskPlugin=task/affinity
MpiDefault=none
SwitchType=switch/none
LaunchParameters=use_interactive_step
# No slurmdbd: job status comes from slurmctld (squeue), which keeps finished jobs
# for MinJobAge seconds; the executor is told to use squeue (see profiles/slurm/).
AccountingStorageType=accounting_storage/none
JobAcctGatherType=jobacct_gather/linux
JobCompType=jobcomp/none
MinJobAge=$min_job_age
SchedulerType=sched/backfill
SelectType=select/cons_tres
SelectTypeParameters=CR_Core_Memory
ReturnToService=2
SlurmctldTimeout=30
SlurmdTimeout=30
InactiveLimit=0
KillWait=5
Waittime=0
NodeName=$node_name NodeAddr=127.0.0.1 CPUs=$cpus $layout RealMemory=$mem State=UNKNOWN
PartitionName=debug Nodes=$node_name Default=YES MaxTime=INFINITE State=UP
EOF
printf 'export SLURM_CONF=%q\n' "$conf" >"$state_dir/env.sh.tmp"
export SLURM_CONF="$conf"
# Slurm clients inside jobs find the config only at the compiled-in path: the executor's job
# step drops SLURM_* variables (SLURM_CONF too) before its nested srun. So link it there,
# unless the machine has a Slurm config of its own, which we never shadow.
if [[ -L "$system_conf" && "$(readlink "$system_conf")" == *egbm-slurm*/etc/slurm.conf && \
      ! -e "$(readlink "$system_conf")" ]]; then
    rm -f "$system_conf"   # a dangling link left by a test cluster that was killed
fi
if [[ -e "$system_conf" || -L "$system_conf" ]]; then
    echo "$system_conf already exists: this machine has a Slurm config; not starting a" \
        "test cluster over it" >&2
    exit 2
fi
mkdir -p "$(dirname "$system_conf")"
ln -s "$conf" "$system_conf"

# --- 3. daemons ---------------------------------------------------------------------------
# A private munge key and socket: nothing is shared with a system munged, if there is one.
dd if=/dev/urandom of="$state_dir/munge/munge.key" bs=1024 count=1 status=none
chmod 0400 "$state_dir/munge/munge.key"
log "starting munged"
munged --force --key-file="$state_dir/munge/munge.key" \
    --socket="$state_dir/munge/munge.socket" \
    --pid-file="$state_dir/run/munged.pid" \
    --log-file="$state_dir/log/munged.log" \
    --seed-file="$state_dir/munge/munge.seed"
for _ in $(seq 50); do
    [[ -S "$state_dir/munge/munge.socket" ]] && break
    sleep 0.1
done
munge -n --socket="$state_dir/munge/munge.socket" \
    | unmunge --socket="$state_dir/munge/munge.socket" >/dev/null

log "starting slurmctld and slurmd"
# -c: start from a clean state; the daemons fork into the background and write pid files.
slurmctld -c -f "$conf"
slurmd -f "$conf" -N "$node_name"

deadline=$(( SECONDS + start_timeout ))
state=""
while (( SECONDS < deadline )); do
    state="$(timeout 10 sinfo -h -n "$node_name" -o '%t' 2>/dev/null || true)"
    if [[ "$state" == idle ]]; then break; fi
    if [[ "$state" == down* || "$state" == drain* ]]; then
        timeout 10 scontrol update nodename="$node_name" state=resume 2>/dev/null || true
    fi
    sleep 1
done
if [[ "$state" != idle ]]; then
    log "node $node_name is '$state', not idle, after ${start_timeout}s"
    exit 1
fi
mv "$state_dir/env.sh.tmp" "$state_dir/env.sh"
trap - EXIT
log "cluster up: partition debug, node $node_name idle; source $state_dir/env.sh"
