#!/usr/bin/env bash
# Submits a sharded `prfit synth` to Slurm: an array of N shard tasks, then the merge job that
# starts once every shard task succeeded (README.md "Beyond one machine").
# Usage: examples/slurm/submit.sh N [prfit synth flags]
#   e.g. OUT=$PWD/full PRFIT=$HOME/.local/bin/prfit examples/slurm/submit.sh 8 --full --seed 1
# PRFIT and OUT reach the jobs through sbatch's default --export=ALL.
set -euo pipefail

if [[ $# -lt 1 || ! $1 =~ ^[1-9][0-9]*$ ]]; then
    echo "usage: $0 N [prfit synth flags]   (N = number of shards, at most the structure count)" >&2
    exit 2
fi
shards=$1
shift
here=$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)

array=$(sbatch --parsable --array=1-"$shards" "$here/synth_array.sbatch" "$@")
array=${array%%;*}  # `jobid;cluster` on multi-cluster installations
merge=$(sbatch --parsable --dependency=afterok:"$array" "$here/merge.sbatch")
echo "shards: job array $array (1-$shards); merge: job ${merge%%;*} into ${OUT:-results}"
