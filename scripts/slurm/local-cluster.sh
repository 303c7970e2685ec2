#!/usr/bin/env bash
# A single-node Slurm cluster on this machine, for testing the sharded sweep against a real
# scheduler: munged, slurmctld and slurmd, all run as root, with every file they write (config,
# state, spool, logs, pid files) under one folder.
#
#   scripts/slurm/local-cluster.sh start [DIR]   # writes DIR/slurm.conf, starts the daemons,
#                                                # waits until the node is idle
#   scripts/slurm/local-cluster.sh stop [DIR]    # stops them (safe to run more than once)
#
# DIR defaults to /tmp/cartpole-slurm. Clients need SLURM_CONF=DIR/slurm.conf, e.g.
#   SLURM_CONF=/tmp/cartpole-slurm/slurm.conf sbatch ...
# Needs Debian's packages slurm-wlm and munge (apt-get install slurm-wlm munge) and root.
# Tried with Slurm 22.05.8 (Debian 12). Ports 6917 and 6918, so that a real installation on the
# default ports is left alone.
set -euo pipefail

cmd=${1:-}
dir=${2:-${CARTPOLE_SLURM_DIR:-/tmp/cartpole-slurm}}

die() {
    echo "local-cluster: $*" >&2
    exit 1
}

stop() {
    for name in slurmd slurmctld munged; do
        local pidfile="$dir/$name.pid"
        [[ -f $pidfile ]] || continue
        local pid
        pid=$(cat "$pidfile")
        if kill -0 "$pid" 2>/dev/null; then
            kill "$pid" 2>/dev/null || true
            for _ in $(seq 50); do
                kill -0 "$pid" 2>/dev/null || break
                sleep 0.1
            done
            kill -9 "$pid" 2>/dev/null || true
        fi
        rm -f "$pidfile"
    done
}

start() {
    for bin in munged slurmctld slurmd sinfo; do
        command -v "$bin" >/dev/null ||
            die "$bin is not installed; install Debian's packages: apt-get install slurm-wlm munge"
    done
    [[ $(id -u) == 0 ]] || die "the daemons are started as root; run this as root"
    stop
    for port in 6917 6918; do
        if (exec 3<>"/dev/tcp/127.0.0.1/$port") 2>/dev/null; then
            die "port $port is in use (another Slurm, or a cluster started with another folder?); stop it first"
        fi
    done
    rm -rf "$dir/state" "$dir/spool"
    mkdir -p "$dir/state" "$dir/spool" "$dir/munge"
    local host cpus mem
    host=$(hostname -s)
    cpus=$(nproc)
    mem=$(($(awk '/MemTotal/ {print $2}' /proc/meminfo) / 1024 - 1024))
    cat >"$dir/slurm.conf" <<EOF
ClusterName=cartpole-local
SlurmctldHost=$host(127.0.0.1)
SlurmctldPort=6917
SlurmdPort=6918
SlurmUser=root
SlurmdUser=root
AuthType=auth/munge
AuthInfo=socket=$dir/munge/munge.socket
CredType=cred/munge
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
SelectType=select/cons_tres
SelectTypeParameters=CR_Core
SchedulerType=sched/backfill
MpiDefault=none
ReturnToService=2
StateSaveLocation=$dir/state
SlurmdSpoolDir=$dir/spool
SlurmctldPidFile=$dir/slurmctld.pid
SlurmdPidFile=$dir/slurmd.pid
SlurmctldLogFile=$dir/slurmctld.log
SlurmdLogFile=$dir/slurmd.log
AccountingStorageType=accounting_storage/none
JobAcctGatherType=jobacct_gather/none
JobCompType=jobcomp/none
SlurmctldTimeout=30
SlurmdTimeout=30
InactiveLimit=0
KillWait=5
MinJobAge=300
NodeName=$host NodeAddr=127.0.0.1 CPUs=$cpus RealMemory=$mem State=UNKNOWN
PartitionName=local Nodes=$host Default=YES MaxTime=INFINITE State=UP
EOF
    [[ -f /etc/munge/munge.key ]] ||
        die "/etc/munge/munge.key is missing; reinstall munge or create one with mungekey"
    munged --force --socket="$dir/munge/munge.socket" --pid-file="$dir/munged.pid" \
        --log-file="$dir/munged.log" --seed-file="$dir/munge/munge.seed" ||
        die "munged did not start; see $dir/munged.log"
    export SLURM_CONF="$dir/slurm.conf"
    slurmctld -f "$dir/slurm.conf" || die "slurmctld did not start; see $dir/slurmctld.log"
    slurmd -f "$dir/slurm.conf" || die "slurmd did not start; see $dir/slurmd.log"
    for _ in $(seq 120); do
        for name in slurmctld slurmd; do
            kill -0 "$(cat "$dir/$name.pid" 2>/dev/null || echo 0)" 2>/dev/null || {
                sleep 0.5
                kill -0 "$(cat "$dir/$name.pid" 2>/dev/null || echo 0)" 2>/dev/null || {
                    tail -n 20 "$dir/$name.log" >&2 || true
                    stop
                    die "$name exited; its log is above"
                }
            }
        done
        if sinfo -h -N -o '%T' 2>/dev/null | grep -qx 'idle'; then
            echo "local-cluster: up in $dir (export SLURM_CONF=$dir/slurm.conf)"
            return 0
        fi
        sleep 0.5
    done
    sinfo -N -l >&2 || true
    tail -n 20 "$dir/slurmctld.log" "$dir/slurmd.log" >&2 || true
    stop
    die "the node did not become idle within 60 s; the logs are above"
}

case $cmd in
start) start ;;
stop) stop ;;
*) die "usage: $0 start|stop [DIR]" ;;
esac
