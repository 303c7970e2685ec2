#!/usr/bin/env bash
#SBATCH --job-name=cartpole-sweep
#SBATCH --cpus-per-task=2
#SBATCH --output=cartpole-sweep-%A_%a.out
#
# One shard of a cartpole-rl sweep per task of a Slurm job array:
#
#   sbatch --array=1-4 scripts/slurm/sweep-array.sh SWEEP_FILE RESULTS_DIR
#
# The shard count is the array's size and the shard is the task's place in it, so `--array=1-4`,
# `--array=0-3` and `--array=0-6:2` all make four shards. RESULTS_DIR must be on storage that
# every node sees; each finished run is written there atomically as its own record, and a
# task that is killed, pre-empted or re-queued trains only what is not recorded yet. The task's
# CPUs (`--cpus-per-task`, 2 here unless sbatch is given another) are the shard's threads.
# Override the binary with CARTPOLE=/path/to/cartpole (default: `cartpole` on PATH).
#
# Then: squeue --me (or sacct -j JOBID) to watch, and, when every task has ended,
#   cartpole sweep-report RESULTS_DIR
set -euo pipefail

if [[ $# -ne 2 ]]; then
    echo "usage: sbatch --array=1-N $0 SWEEP_FILE RESULTS_DIR" >&2
    exit 2
fi
if [[ -z ${SLURM_ARRAY_TASK_ID:-} ]]; then
    echo "$0: not a task of a job array; submit it with sbatch --array=1-N" >&2
    exit 2
fi

step=${SLURM_ARRAY_TASK_STEP:-1}
shard=$(((SLURM_ARRAY_TASK_ID - SLURM_ARRAY_TASK_MIN) / step + 1))
count=${SLURM_ARRAY_TASK_COUNT:-$(((SLURM_ARRAY_TASK_MAX - SLURM_ARRAY_TASK_MIN) / step + 1))}
threads=${SLURM_CPUS_PER_TASK:-1}

exec "${CARTPOLE:-cartpole}" sweep "$1" --shard "$shard/$count" --results "$2" --threads "$threads"
