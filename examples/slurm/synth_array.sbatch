#!/usr/bin/env bash
# One shard of `prfit synth` per task of a Slurm job array (README.md "Beyond one machine",
# docs/interfaces.md §5). The array's size is the shard count N; task K runs
#   prfit synth --shard K/N --out $OUT/shards/K [the flags given to this script]
# and a checkpoint left by a cancelled or requeued task is resumed by running the task again.
# Submit with examples/slurm/submit.sh, or by hand:
#   sbatch --array=1-8 examples/slurm/synth_array.sbatch --full --seed 1
#   sbatch --dependency=afterok:<array job id> examples/slurm/merge.sbatch
# Environment: PRFIT (the prfit binary, default `prfit` on PATH), OUT (results folder, default
# `results`), and SLURM_ARRAY_TASK_ID / SLURM_ARRAY_TASK_COUNT, set by Slurm.
#SBATCH --job-name=prfit-synth
#SBATCH --nodes=1
#SBATCH --ntasks=1
#SBATCH --cpus-per-task=16
#SBATCH --time=04:00:00
#SBATCH --output=prfit-synth-%A_%a.log
set -euo pipefail

PRFIT=${PRFIT:-prfit}
OUT=${OUT:-results}
: "${SLURM_ARRAY_TASK_ID:?not a task of a job array: submit with sbatch --array=1-N}"
: "${SLURM_ARRAY_TASK_COUNT:?not a task of a job array: submit with sbatch --array=1-N}"

# The evaluation runs in this process on the task's CPUs (no server needed on the node).
exec "$PRFIT" synth --shard "$SLURM_ARRAY_TASK_ID/$SLURM_ARRAY_TASK_COUNT" \
    --out "$OUT/shards/$SLURM_ARRAY_TASK_ID" --in-process "$@"
