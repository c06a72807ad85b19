#!/usr/bin/env bash
# The step after a job array of grid-array.sbatch: its shards joined into
# the files one run writes (and a sweep's _jumps.csv).
#
#   sbatch --dependency=afterok:<array job id> examples/slurm/merge.sbatch
#
# Environment: OUT_DIR and TASKS as for the array; MERGED the merged CSV
# (default $OUT_DIR/merged.csv); GEARLUBE the binary.
#
#SBATCH --job-name=gearlube-merge
#SBATCH --cpus-per-task=1
#SBATCH --output=gearlube-merge-%j.log
set -euo pipefail
: "${OUT_DIR:?set OUT_DIR to the array's output directory}"
: "${TASKS:?set TASKS to the array's number of shards}"
shards=()
for i in $(seq 1 "$TASKS"); do shards+=("$OUT_DIR/shard-$i.csv"); done
# merge refuses a missing, duplicated or foreign shard (exit 2)
exec "${GEARLUBE:-gearlube-gpu}" merge "${shards[@]}" -o "${MERGED:-$OUT_DIR/merged.csv}" --force
