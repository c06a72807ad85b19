#!/usr/bin/env bash
# A one-node Slurm cluster on this machine, for the tests of the job-array
# files in examples/slurm/ (and for trying them by hand):
#
#   eval "$(scripts/slurm-local.sh up)"    # prints: export SLURM_CONF=...
#   sbatch --array=1-3 examples/slurm/grid-array.sbatch
#   scripts/slurm-local.sh down
#
# Everything the daemons write (state, spool, logs, pid files, the munge
# key and socket) lives in one private directory, $SLURM_LOCAL_DIR
# (default /tmp/gearlube-slurm-<uid>), so the machine's own Slurm or munge,
# if any, is left alone. `up` reuses a cluster it already started; `down`
# stops exactly the daemons whose pid files `up` wrote, and is harmless when
# none runs. Needs root (slurmd runs jobs as their submitter, munged and
# slurmd as root here); installs Debian's slurm-wlm 22.05 and munge when
# missing. Ports: $SLURM_LOCAL_PORT (slurmctld, default 6817) and the next
# one (slurmd).
set -euo pipefail

dir="${SLURM_LOCAL_DIR:-${TMPDIR:-/tmp}/gearlube-slurm-$(id -u)}"
port="${SLURM_LOCAL_PORT:-6817}"
conf="$dir/slurm.conf"
daemons=(munged slurmctld slurmd)

die() {
  echo "slurm-local: $*" >&2
  exit 1
}

# the pid in a pid file, if that process runs and is the daemon named
alive() {
  local pidfile="$dir/$1.pid" pid
  [ -s "$pidfile" ] || return 1
  pid="$(cat "$pidfile")"
  [ -r "/proc/$pid/comm" ] && [ "$(cat "/proc/$pid/comm")" = "$1" ] || return 1
  echo "$pid"
}

log_tail() {
  echo "--- last lines of $dir/$1.log ---" >&2
  tail -n 20 "$dir/$1.log" >&2 2>/dev/null || echo "(no log)" >&2
}

install_missing() {
  local need=()
  command -v slurmctld >/dev/null || need+=(slurmctld)
  command -v slurmd >/dev/null || need+=(slurmd)
  command -v sbatch >/dev/null || need+=(slurm-client)
  command -v munged >/dev/null || need+=(munge)
  [ ${#need[@]} -eq 0 ] && return 0
  command -v apt-get >/dev/null || die "missing ${need[*]} and no apt-get to install them"
  echo "slurm-local: installing ${need[*]} (log: $dir/apt.log)" >&2
  apt-get update -qq >"$dir/apt.log" 2>&1 || { tail -n 20 "$dir/apt.log" >&2; die "apt-get update failed"; }
  # a package's service must not start on its own: this script starts them
  printf '#!/bin/sh\nexit 101\n' >/usr/sbin/policy-rc.d.gearlube
  chmod +x /usr/sbin/policy-rc.d.gearlube
  local had_policy=0
  [ -e /usr/sbin/policy-rc.d ] && had_policy=1
  [ $had_policy = 1 ] || cp /usr/sbin/policy-rc.d.gearlube /usr/sbin/policy-rc.d
  DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends "${need[@]}" >>"$dir/apt.log" 2>&1 || {
    [ $had_policy = 1 ] || rm -f /usr/sbin/policy-rc.d
    tail -n 20 "$dir/apt.log" >&2
    die "apt-get install ${need[*]} failed"
  }
  [ $had_policy = 1 ] || rm -f /usr/sbin/policy-rc.d
  rm -f /usr/sbin/policy-rc.d.gearlube
}

write_conf() {
  local host cpus
  host="$(hostname -s)"
  cpus="$(nproc)"
  mkdir -p "$dir/state" "$dir/spool"
  cat >"$conf" <<EOF
# written by scripts/slurm-local.sh: one node, everything under $dir
ClusterName=gearlube-local
SlurmctldHost=$host
SlurmctldPort=$port
SlurmdPort=$((port + 1))
SlurmUser=root
SlurmdUser=root
AuthType=auth/munge
CredType=cred/munge
# cred_expire: how long a killed job's credential stays revoked, and so how
# long Slurm holds a requeued job before it may start again (default 120 s;
# a local cluster has no slow nodes to wait for)
AuthInfo=socket=$dir/munge.socket,cred_expire=5
StateSaveLocation=$dir/state
SlurmdSpoolDir=$dir/spool
SlurmctldPidFile=$dir/slurmctld.pid
SlurmdPidFile=$dir/slurmd.pid
SlurmctldLogFile=$dir/slurmctld.log
SlurmdLogFile=$dir/slurmd.log
SlurmctldDebug=info
SlurmdDebug=info
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
SelectType=select/cons_tres
SelectTypeParameters=CR_Core
SchedulerType=sched/backfill
# a short scheduling cycle, so a test's jobs start at once
SchedulerParameters=sched_interval=1,bf_interval=1
MpiDefault=none
JobAcctGatherType=jobacct_gather/none
AccountingStorageType=accounting_storage/none
ReturnToService=2
# what a cluster does on preemption: SIGTERM, then SIGKILL after KillWait
KillWait=10
JobRequeue=1
MinJobAge=600
SlurmdParameters=config_overrides
NodeName=$host CPUs=$cpus State=UNKNOWN
PartitionName=local Nodes=$host Default=YES MaxTime=INFINITE State=UP
EOF
}

start() {
  local name="$1"
  shift
  "$@" || {
    log_tail "$name"
    die "$name did not start"
  }
  for _ in $(seq 1 50); do
    alive "$name" >/dev/null && return 0
    sleep 0.2
  done
  log_tail "$name"
  die "$name did not come up (no live pid in $dir/$name.pid)"
}

up() {
  [ "$(id -u)" = 0 ] || die "needs root (it runs munged, slurmctld and slurmd); run it with sudo"
  mkdir -p "$dir"
  chmod 700 "$dir"
  install_missing
  if alive munged >/dev/null && alive slurmctld >/dev/null && alive slurmd >/dev/null; then
    echo "slurm-local: reusing the cluster in $dir" >&2
  else
    stop_all
    write_conf
    if [ ! -s "$dir/munge.key" ]; then
      head -c 1024 /dev/urandom >"$dir/munge.key"
    fi
    chmod 400 "$dir/munge.key"
    start munged munged --force --key-file="$dir/munge.key" --socket="$dir/munge.socket" \
      --pid-file="$dir/munged.pid" --log-file="$dir/munged.log" --seed-file="$dir/munge.seed"
    # -c: a fresh controller state, no jobs of an earlier cluster
    start slurmctld env SLURM_CONF="$conf" slurmctld -c -f "$conf"
    start slurmd env SLURM_CONF="$conf" slurmd -f "$conf"
  fi
  local state=""
  for _ in $(seq 1 150); do
    state="$(SLURM_CONF="$conf" sinfo -h -N -o %t 2>/dev/null | head -n1 || true)"
    [ "$state" = idle ] && break
    sleep 0.2
  done
  if [ "$state" != idle ]; then
    log_tail slurmctld
    log_tail slurmd
    die "the node did not become idle in 30 s (state: ${state:-none})"
  fi
  echo "export SLURM_CONF=$conf"
}

stop_all() {
  local name pid
  # slurmd first: it ends running jobs' steps before the controller goes
  for name in slurmd slurmctld munged; do
    pid="$(alive "$name")" || {
      rm -f "$dir/$name.pid"
      continue
    }
    kill -TERM "$pid" 2>/dev/null || true
    for _ in $(seq 1 50); do
      kill -0 "$pid" 2>/dev/null || break
      sleep 0.2
    done
    kill -KILL "$pid" 2>/dev/null || true
    rm -f "$dir/$name.pid"
  done
}

down() {
  [ -d "$dir" ] || return 0
  # jobs first, so no slurmstepd outlives its slurmd
  if alive slurmctld >/dev/null; then
    SLURM_CONF="$conf" scancel --quiet --full --user="$(id -un)" 2>/dev/null || true
    for _ in $(seq 1 100); do
      [ -z "$(SLURM_CONF="$conf" squeue -h -o %A 2>/dev/null)" ] && break
      sleep 0.2
    done
  fi
  stop_all
  echo "slurm-local: stopped the cluster in $dir" >&2
}

case "${1:-}" in
up) up ;;
down) down ;;
status)
  for d in "${daemons[@]}"; do
    if pid="$(alive "$d")"; then echo "$d $pid"; else echo "$d not running"; fi
  done
  ;;
*)
  echo "usage: $0 up|down|status   (eval \"\$($0 up)\" sets SLURM_CONF)" >&2
  exit 2
  ;;
esac
