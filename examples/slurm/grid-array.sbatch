#!/usr/bin/env bash
# One task of a job array: shard I of N of a grid (or a sweep), resumed
# from its checkpoint when the task was preempted, requeued or timed out.
#
#   CONFIG=configs/map_viscosity_speed.toml OUT_DIR=results/map TASKS=16 \
#     sbatch --array=1-16 examples/slurm/grid-array.sbatch
#
# Environment (sbatch passes the submitter's):
#   CONFIG    the config file (required)
#   OUT_DIR   where shard-<I>.csv and its manifest and checkpoint go (required)
#   TASKS     N, the number of shards (default: the array's task count)
#   BACKEND   auto | gpu | cpu (default auto); BACKEND_<I> overrides it for
#             task I (a mixed partition)
#   COMMAND   grid | sweep (default grid)
#   GEARLUBE  the binary (default: gearlube-gpu on PATH)
#
#SBATCH --job-name=gearlube-shard
#SBATCH --requeue
#SBATCH --open-mode=append
#SBATCH --cpus-per-task=1
#SBATCH --output=gearlube-%A_%a.log
# On a cluster with GPUs, one per task (and a time limit: a task that
# reaches it is stopped with SIGTERM, keeps its checkpoint, and resumes
# when resubmitted or requeued):
##SBATCH --gres=gpu:1
##SBATCH --time=02:00:00
set -euo pipefail
: "${CONFIG:?set CONFIG to the config file}"
: "${OUT_DIR:?set OUT_DIR to the output directory}"
: "${SLURM_ARRAY_TASK_ID:?submit as an array: sbatch --array=1-N}"
i="$SLURM_ARRAY_TASK_ID"
n="${TASKS:-${SLURM_ARRAY_TASK_COUNT:?set TASKS}}"
backend_var="BACKEND_$i"
backend="${!backend_var:-${BACKEND:-auto}}"
mkdir -p "$OUT_DIR"
# the CPU path's threads: the task's CPUs, not the node's
if [ -n "${SLURM_CPUS_PER_TASK:-}" ]; then
  export RAYON_NUM_THREADS="${RAYON_NUM_THREADS:-$SLURM_CPUS_PER_TASK}"
fi
out="$OUT_DIR/shard-$i.csv"
# a checkpoint means an earlier try of this task stopped part-way: continue
# it; otherwise start afresh (over the output of a finished earlier try)
if [ -e "$OUT_DIR/shard-$i.checkpoint" ]; then again=--resume; else again=--force; fi
echo "task $i/$n on $(hostname -s), restart ${SLURM_RESTART_COUNT:-0}, backend $backend, $again"
# exec: Slurm's SIGTERM reaches the run itself, which stops after the
# current chunk with its checkpoint intact (exit 143)
exec "${GEARLUBE:-gearlube-gpu}" "${COMMAND:-grid}" "$CONFIG" -o "$out" \
  --shard "$i/$n" --backend "$backend" "$again"
