#!/bin/bash
# A palletdock study as a Slurm array: one shard per array task, merged afterwards.
#
#   sbatch --array=0-31 scripts/slurm-study.sbatch            # 32 shards
#   # when every task has finished:
#   build/bin/palletdock study merge results/study/shard_*.json \
#       --scenario scenarios/default.json --json results/study/study.json \
#       --csv results/study/trials.csv --plots results/study/plots
#
# Or chain the merge on the array's completion:
#   jid=$(sbatch --parsable --array=0-31 scripts/slurm-study.sbatch)
#   sbatch --dependency=afterok:$jid --wrap "build/bin/palletdock study merge results/study/shard_*.json \
#       --scenario scenarios/default.json --json results/study/study.json"
#
# Every shard must be given the same --scenario, --trials, --policies and --seed and the
# same shard count; the merge refuses shards that differ (it checks the scenario's
# fingerprint, the seed, the trial count, the policies and the mission limits).
#SBATCH --job-name=palletdock-study
#SBATCH --cpus-per-task=2
#SBATCH --mem=1G
#SBATCH --time=04:00:00
#SBATCH --output=results/study/slurm_%A_%a.log
set -euo pipefail

SCENARIO=${SCENARIO:-scenarios/default.json}
TRIALS=${TRIALS:-3000}
POLICIES=${POLICIES:-optimised,paper,straight,reaim}
SEED=${SEED:-1}
OUT=${OUT:-results/study}
: "${SLURM_ARRAY_TASK_ID:?run this with sbatch --array=0-(N-1)}"
: "${SLURM_ARRAY_TASK_COUNT:?run this with sbatch --array=0-(N-1)}"

mkdir -p "$OUT"
build/bin/palletdock study --scenario "$SCENARIO" --trials "$TRIALS" --policies "$POLICIES" --seed "$SEED" \
    --threads "${SLURM_CPUS_PER_TASK:-1}" --shard "${SLURM_ARRAY_TASK_ID}/${SLURM_ARRAY_TASK_COUNT}" \
    --json "$OUT/shard_${SLURM_ARRAY_TASK_ID}.json"
