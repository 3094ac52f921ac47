#!/usr/bin/env bash
# The experiment grid as a Slurm job array: each array task computes one shard of the units
# planned in DIR (a folder on a filesystem every node sees), and the first task to start submits
# the merge job, which runs when the whole array has ended and writes the tables and plots.
#
#   fpl experiment plan --task all --seeds 3 --out /shared/fpl-exp         # 1. plan (42 units)
#   sbatch --array=0-13 deploy/slurm/experiment.sbatch /shared/fpl-exp 14   # 2. 14 shards of 3 units
#
# Shard K (the array task id) takes the units whose index in the plan is K modulo N, N the
# second argument (the number of shards; give the same N to every submission). A shard that
# failed or was cancelled is submitted again on its own, e.g. `sbatch --array=5 ... DIR 14`:
# finished units and stages are kept, a stopped policy training continues from its snapshot, and
# no unit is computed by two shards at once.
# Environment: FPL, the fpl binary (default: `fpl` on PATH); FPL_SHARD_ARGS, extra arguments for
# run-unit (the settings, checked against the plan). Size --mem and --time from BENCHMARKS.md's
# per-unit cost table ("Experiment on a cluster").
#SBATCH --job-name=fpl-experiment
#SBATCH --cpus-per-task=2
#SBATCH --mem=2G
#SBATCH --time=24:00:00
#SBATCH --output=fpl-experiment-%A_%a.out
set -euo pipefail
DIR=${1:?usage: sbatch --array=0-(N-1) experiment.sbatch DIR N}
N=${2:?usage: sbatch --array=0-(N-1) experiment.sbatch DIR N (N: the number of shards)}
FPL=${FPL:-fpl}
: "${SLURM_ARRAY_TASK_ID:?not a job array task: submit with sbatch --array=0-(N-1)}"
# One numeric thread per allocated CPU (Slurm sets this; the default would be every core of the node).
export RAYON_NUM_THREADS=${SLURM_CPUS_PER_TASK:-2}

if [[ "${SLURM_ARRAY_TASK_ID}" == "${SLURM_ARRAY_TASK_MIN:-0}" && "${FPL_NO_MERGE_JOB:-0}" != 1 ]]; then
  # afterany: the merge runs even when a shard failed, and names the units still missing.
  sbatch --parsable --dependency="afterany:${SLURM_ARRAY_JOB_ID}" --job-name=fpl-experiment-merge \
    --cpus-per-task=1 --mem=2G --time=00:30:00 --output="fpl-experiment-%j-merge.out" \
    --export="ALL" --wrap "\"$FPL\" experiment merge --out \"$DIR\"" \
    || echo "experiment.sbatch: could not submit the merge job; run \`fpl experiment merge --out $DIR\` when the array is done" >&2
fi

# shellcheck disable=SC2086 # FPL_SHARD_ARGS is a list of arguments
exec "$FPL" experiment run-unit --out "$DIR" --shard "$SLURM_ARRAY_TASK_ID/$N" ${FPL_SHARD_ARGS:-}
