#!/bin/bash
# A floatdrop phase diagram as a Slurm job array: 16 shards of 2 cores each,
# then one merge job that writes table.csv and the figures.
#
#   sbatch examples/sweeps/slurm.sh examples/sweeps/paper_a.toml /scratch/$USER/diagA
#
# The output directory must be on a file system all nodes share. Rerunning
# the array after a time-out or a preemption skips the finished points.
#SBATCH --job-name=floatdrop-sweep
#SBATCH --array=1-16
#SBATCH --cpus-per-task=2
#SBATCH --time=01:00:00
#SBATCH --output=floatdrop-%A_%a.log
set -euo pipefail
SWEEP=${1:?usage: sbatch slurm.sh SWEEP.toml OUTDIR}
OUT=${2:?usage: sbatch slurm.sh SWEEP.toml OUTDIR}
floatdrop sweep "$SWEEP" --out "$OUT" --jobs "$SLURM_CPUS_PER_TASK" \
    --shard "$SLURM_ARRAY_TASK_ID/$SLURM_ARRAY_TASK_COUNT"
# The last task to finish submits nothing; merge once with a dependency:
#   sbatch --dependency=afterok:<array job id> --wrap "floatdrop sweep --merge --out $OUT"
if [ "$SLURM_ARRAY_TASK_ID" = "1" ]; then
    sbatch --dependency="afterok:$SLURM_ARRAY_JOB_ID" --job-name=floatdrop-merge \
        --wrap "floatdrop sweep --merge --out '$OUT'"
fi
