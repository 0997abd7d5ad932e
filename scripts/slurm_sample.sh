#!/bin/bash
# Example Slurm job array: one visibility dataset of N rows written as K shards.
#
#   sbatch --array=0-15 scripts/slurm_sample.sh            # K = 16 tasks
#
# Task I writes rows [floor(I*N/K), floor((I+1)*N/K)) of the SAME dataset (same
# seed): concatenating the shards' x and y in task order gives, byte for byte,
# the arrays `rayvis sample -n N` would write in one piece. See docs/datasets.md.
#SBATCH --job-name=rayvis-sample
#SBATCH --cpus-per-task=8
#SBATCH --mem=2G
#SBATCH --time=01:00:00
#SBATCH --output=logs/sample_%A_%a.out
set -euo pipefail

SCENE=${SCENE:-scenes/bunny.toml}
N=${N:-1000000000}          # rows of the whole dataset
SEED=${SEED:-2019}
OUT_DIR=${OUT_DIR:-datasets/bunny_seed${SEED}}
K=${SLURM_ARRAY_TASK_COUNT:?run as a job array (sbatch --array=0-<K-1>)}
I=${SLURM_ARRAY_TASK_ID:?run as a job array}

mkdir -p "$OUT_DIR" logs
# Zero-padded names sort in shard order. A shard's file appears only when
# complete: while it is written it has no name (an O_TMPFILE inode, linked into
# place at the end), so scancel or preemption (SIGTERM: rayvis removes its
# partial data and exits 143) and even SIGKILL or a node crash leave nothing
# under any name. On file systems without O_TMPFILE (some network file systems)
# the partial is a hidden .rayvis-partial-<pid>-* file, which SIGTERM removes and
# which, after a SIGKILL, the next rayvis writing into this directory on the same
# node removes. A re-queued task can simply run again: --force replaces a
# finished shard; a shard that another copy of the task finishes first while
# this one runs is kept, and this one fails with a message saying so.
rayvis sample "$SCENE" -n "$N" --seed "$SEED" --shard "$I/$K" \
    --threads "${SLURM_CPUS_PER_TASK:-0}" --no-reference --force --json \
    -o "$(printf '%s/shard_%05d_of_%05d.npz' "$OUT_DIR" "$I" "$K")"
