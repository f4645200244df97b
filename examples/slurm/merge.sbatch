#!/usr/bin/env bash
# Merges the shards of examples/slurm/synth_array.sbatch into the results of the whole run in
# $OUT (README.md "Beyond one machine"): the same files as one unsharded `prfit synth` with the
# same flags. Submit it to start after the whole array succeeded:
#   sbatch --dependency=afterok:<array job id> examples/slurm/merge.sbatch
# Environment: PRFIT (default `prfit` on PATH), OUT (default `results`), as for the array.
#SBATCH --job-name=prfit-merge
#SBATCH --nodes=1
#SBATCH --ntasks=1
#SBATCH --cpus-per-task=1
#SBATCH --time=00:30:00
#SBATCH --output=prfit-merge-%j.log
set -euo pipefail

PRFIT=${PRFIT:-prfit}
OUT=${OUT:-results}

# Every shard folder; merge refuses missing, overlapping or unfinished shards and shards of
# other settings.
exec "$PRFIT" synth merge --out "$OUT" "$OUT"/shards/*
