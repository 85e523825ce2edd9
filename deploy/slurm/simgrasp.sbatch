#!/usr/bin/env bash
# graspforge on Slurm: an array job whose every task is one worker of `graspforge run
# --worker I/N`, and, submitted after it with `--dependency=afterok`, one job that checks the
# store (`verify`), prints `status` and tags the dataset. submit.sh submits both:
#
#   deploy/slurm/submit.sh 16 datasets/recipes/simgrasp.toml s3://bucket/simgrasp [TAG]
#
# Every task reads the same recipe and store; the store's create-only log is the only thing
# they share, so no task coordinates another and a failed task is rerun by resubmitting it
# (`sbatch --array=7 ...`): what was committed stays committed. With an s3:// store the AWS_*
# variables (AWS_ACCESS_KEY_ID, AWS_SECRET_ACCESS_KEY, AWS_REGION, AWS_ENDPOINT for MinIO or
# Ceph, AWS_ALLOW_HTTP=true for a plain-http endpoint) must reach the tasks: sbatch exports
# the submitting shell's environment by default.
#
# Set by submit.sh (or by hand with --export):
#   GRASPFORGE_RECIPE   the recipe (a path every node can read)
#   GRASPFORGE_STORE    the store: s3://bucket/prefix, or a folder on a shared file system
#   GRASPFORGE_STEP     `worker` (the array) or `finish` (the afterok job)
#   GRASPFORGE_TAG      the tag the finish step writes (default: slurm-<array job id>)
#   GRASPFORGE_BIN      the binary (default: graspforge on PATH)
#   GRASPFORGE_THREADS  threads per worker (default: the task's allocated CPUs)
#   GRASPFORGE_WAIT     seconds a worker waits for another's upstream shards (default 86400)
#
#SBATCH --job-name=graspforge
#SBATCH --cpus-per-task=2
#SBATCH --mem=4G
#SBATCH --time=24:00:00
#SBATCH --output=graspforge-%A_%a.out
set -euo pipefail
bin=${GRASPFORGE_BIN:-graspforge}
recipe=${GRASPFORGE_RECIPE:?set GRASPFORGE_RECIPE to the recipe path}
store=${GRASPFORGE_STORE:?set GRASPFORGE_STORE to the store (s3://bucket/prefix or a shared folder)}
case "${GRASPFORGE_STEP:-worker}" in
  worker)
    index=${SLURM_ARRAY_TASK_ID:?the worker step runs as an array task}
    count=${SLURM_ARRAY_TASK_COUNT:?the worker step runs as an array task}
    threads=${GRASPFORGE_THREADS:-${SLURM_CPUS_PER_TASK:-0}}
    echo "graspforge worker $index/$count on $(hostname): $recipe -> $store"
    exec "$bin" run "$recipe" --store "$store" --worker "$index/$count" \
      --threads "$threads" --wait "${GRASPFORGE_WAIT:-86400}"
    ;;
  finish)
    tag=${GRASPFORGE_TAG:-slurm-${SLURM_JOB_DEPENDENCY_ID:-${SLURM_JOB_ID}}}
    "$bin" verify --store "$store"
    "$bin" status "$recipe" --store "$store"
    "$bin" tag "$tag" --store "$store" --recipe "$recipe" --force
    ;;
  *)
    echo "GRASPFORGE_STEP must be worker or finish, not ${GRASPFORGE_STEP}" >&2
    exit 2
    ;;
esac
