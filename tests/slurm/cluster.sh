#!/usr/bin/env bash
# The job-array files of examples/slurm/ on a real (one-node) Slurm cluster:
# a 3-task array and its merge, then two preemptions (requeue = SIGTERM, and
# SIGKILL followed by requeue), each merged output compared byte for byte
# with one run of the same config. Run by tests/slurm.rs (so by the README's
# test command) with GEARLUBE set to the binary under test; needs root.
set -euo pipefail
root="$(cd "$(dirname "$0")/../.." && pwd)"
bin="${GEARLUBE:?set GEARLUBE to the gearlube-gpu binary}"
work="$(mktemp -d "${TMPDIR:-/tmp}/gearlube-slurm-test.XXXXXX")"
# a cluster of its own (directory and ports), so a developer's running
# `slurm-local.sh up` is neither reused nor stopped by the test
export SLURM_LOCAL_DIR="$work/cluster"
export SLURM_LOCAL_PORT="${SLURM_TEST_PORT:-6917}"
export GEARLUBE="$bin"
t0=$(date +%s)

finish() {
  local rc=$?
  if [ $rc -ne 0 ]; then
    echo "--- FAILED; job logs and cluster state follow ---" >&2
    for f in "$work"/*/gearlube-*.log; do
      [ -e "$f" ] && { echo "== $f" >&2; tail -n 20 "$f" >&2; }
    done
    SLURM_CONF="$SLURM_LOCAL_DIR/slurm.conf" squeue >&2 2>/dev/null || true
    for d in slurmctld slurmd; do
      echo "== $d.log" >&2
      tail -n 40 "$SLURM_LOCAL_DIR/$d.log" >&2 2>/dev/null || true
    done
  fi
  "$root/scripts/slurm-local.sh" down || true
  # no daemon of this cluster may outlive the test (their command lines
  # name its directory)
  if pgrep -f -- "$SLURM_LOCAL_DIR" >/dev/null; then
    echo "error: processes of $SLURM_LOCAL_DIR still run:" >&2
    pgrep -af -- "$SLURM_LOCAL_DIR" >&2
    rc=1
  fi
  rm -rf "$work"
  exit $rc
}
trap finish EXIT

say() { echo "[slurm $(($(date +%s) - t0)) s] $*"; }

eval "$("$root/scripts/slurm-local.sh" up)"
say "cluster up: $(sinfo -h -N -o '%N %t %c CPUs')"
pids() { cat "$SLURM_LOCAL_DIR"/{munged,slurmctld,slurmd}.pid; }
first="$(pids)"
# a second `up` reuses the running cluster
eval "$("$root/scripts/slurm-local.sh" up 2>/dev/null)"
[ "$(pids)" = "$first" ] || { echo "a second up started other daemons" >&2; exit 1; }

# the state of a job (or array task): squeue's while it is queued (it shows
# COMPLETING, which scontrol folds into the base state), else scontrol's
state() {
  local s
  s="$(squeue -h -j "$1" -o %T 2>/dev/null | head -n1)"
  [ -n "$s" ] || s="$(scontrol -o show job "$1" | sed -n 's/.*JobState=\([A-Z_]*\).*/\1/p' | head -n1)"
  echo "$s"
}

# waits (bounded) until every job named reaches a final state; fails
# unless all of them COMPLETED
wait_done() {
  local deadline=$(($(date +%s) + $1)) j s
  shift
  for j in "$@"; do
    while :; do
      s="$(state "$j")"
      case "$s" in
      COMPLETED) break ;;
      FAILED | CANCELLED | TIMEOUT | NODE_FAIL | OUT_OF_MEMORY | BOOT_FAIL | DEADLINE)
        echo "job $j ended $s" >&2
        return 1
        ;;
      esac
      if [ "$(date +%s)" -gt "$deadline" ]; then
        echo "job $j still $s after the timeout" >&2
        return 1
      fi
      sleep 0.5
    done
  done
}

# --- 1. a 3-task array, one task on the software GPU adapter, and merge ---
mkdir -p "$work/a"
# f64 metrics under the paper's scheme, so that the GPU task (lavapipe's
# f64, bit-identical to the CPU twin there: tests/gpu_kernel.rs) and the CPU
# tasks give one run's bytes; the diagnostics' sums, and mesh-locked
# stepping's Hermite samples, differ in the last bit between the two, so
# none here
cat >"$work/a.toml" <<'EOF'
model = "MWF"
[simulation]
precision = "f64"
stepping = "sample-locked"
contact_events = "stepped"
discard = 20000
average = 5000
[grid]
speed_rpm = [1500.0, 2700.0, 4000.0, 6000.0]
viscosity = [0.1, 0.25, 1.0]
[diagnostics]
poincare_points = 0
harmonics = []
EOF
"$bin" grid "$work/a.toml" -o "$work/a-single.csv" --backend cpu 2>/dev/null
arr=$(CONFIG="$work/a.toml" OUT_DIR="$work/a" TASKS=3 BACKEND=cpu BACKEND_2=gpu \
  sbatch --parsable --chdir="$work/a" --array=1-3 "$root/examples/slurm/grid-array.sbatch")
mrg=$(OUT_DIR="$work/a" TASKS=3 \
  sbatch --parsable --chdir="$work/a" --dependency="afterok:$arr" "$root/examples/slurm/merge.sbatch")
say "array $arr (3 tasks), merge $mrg after it"
wait_done 120 "${arr}_1" "${arr}_2" "${arr}_3" "$mrg"
grep -q '"backend": "gpu"' "$work/a/shard-2.manifest.json" ||
  { echo "task 2 did not run on the GPU adapter" >&2; exit 1; }
cmp "$work/a-single.csv" "$work/a/merged.csv"
say "merged array output byte-identical to one run (task 2 on the GPU adapter)"

# --- 2. preemption: requeue (SIGTERM) and SIGKILL + requeue ---------------
mkdir -p "$work/p"
# ~8 s a task on one core, 20 lanes each (the paper's scheme, as measured):
# long enough to be caught running, a lane (~0.4 s) the unit a stopped run
# keeps
cat >"$work/p.toml" <<'EOF'
model = "MWF"
[simulation]
precision = "f64"
stepping = "sample-locked"
contact_events = "stepped"
discard = 4000000
average = 100000
[grid]
speed_rpm = { from = 1200.0, to = 6000.0, count = 20 }
viscosity = [0.1, 0.25]
EOF
"$bin" grid "$work/p.toml" -o "$work/p-single.csv" --backend cpu 2>/dev/null
say "single run of the preemption config done"
pre=$(CONFIG="$work/p.toml" OUT_DIR="$work/p" TASKS=2 BACKEND=cpu \
  sbatch --parsable --chdir="$work/p" --array=1-2 "$root/examples/slurm/grid-array.sbatch")

# until each task has run and kept at least two lanes in its checkpoint
caught() {
  local ck="$work/p/shard-$1.checkpoint" deadline=$(($(date +%s) + 60))
  until [ "$(state "${pre}_$1")" = RUNNING ] && [ -e "$ck" ] && [ "$(wc -l <"$ck")" -ge 3 ]; do
    [ "$(date +%s)" -lt "$deadline" ] || { echo "task $1 never caught running" >&2; return 1; }
    sleep 0.2
  done
}
caught 1
caught 2
# task 1: preempted the way Slurm does it, SIGTERM then (after KillWait)
# SIGKILL; the run stops after its current lane and exits 143
scontrol requeue "${pre}_1"
# task 2: the process killed outright, nothing flushed at exit; the task
# fails, then is requeued by hand
pid=$(pgrep -f -- "$work/p/shard-2.csv" | head -n1)
kill -KILL "$pid"
until [ "$(state "${pre}_2")" = FAILED ]; do sleep 0.2; done
scontrol requeue "${pre}_2"
say "task 1 requeued while running, task 2 killed (pid $pid) and requeued"
# on the tasks, not the array: Slurm remembers that task 2 once failed and
# never satisfies afterok:<array> (the README says so)
mrg=$(OUT_DIR="$work/p" TASKS=2 \
  sbatch --parsable --chdir="$work/p" --dependency="afterok:${pre}_1:${pre}_2" "$root/examples/slurm/merge.sbatch")
wait_done 150 "${pre}_1" "${pre}_2" "$mrg"
for i in 1 2; do
  log="$work/p/gearlube-${pre}_$i.log"
  grep -q "restart 1, backend cpu, --resume" "$log" ||
    { echo "task $i did not come back with --resume:" >&2; cat "$log" >&2; exit 1; }
  grep -q '"resumed": true' "$work/p/shard-$i.manifest.json" ||
    { echo "task $i: its manifest says it did not resume" >&2; exit 1; }
done
grep -q "interrupted by SIGTERM" "$work/p/gearlube-${pre}_1.log" ||
  { echo "task 1 did not stop on SIGTERM:" >&2; cat "$work/p/gearlube-${pre}_1.log" >&2; exit 1; }
# both resumed tasks together integrated less than one whole run: the
# lanes kept before the stop were reused, not redone
steps() { sed -n 's/.*"instance_steps": \([0-9]*\).*/\1/p' "$1"; }
whole=$(steps "$work/p-single.manifest.json")
redone=$(($(steps "$work/p/shard-1.manifest.json") + $(steps "$work/p/shard-2.manifest.json")))
[ "$redone" -lt "$whole" ] || { echo "resumed tasks redid $redone of $whole steps" >&2; exit 1; }
cmp "$work/p-single.csv" "$work/p/merged.csv"
say "both preempted tasks resumed ($redone of $whole instance-steps after the restarts); merged output byte-identical"

# `down` stops exactly those daemons, and a second `down` is harmless
"$root/scripts/slurm-local.sh" down 2>/dev/null
for pid in $first; do
  if kill -0 "$pid" 2>/dev/null; then
    echo "daemon $pid still runs after down" >&2
    exit 1
  fi
done
"$root/scripts/slurm-local.sh" down 2>/dev/null
say "up twice reused one cluster; down stopped its three daemons; a second down was harmless"
