#!/usr/bin/env bash
# Submit a graspforge recipe to Slurm: N worker tasks as one array job, then the finish job
# (verify, status, tag) with --dependency=afterok on the array. Prints both job ids.
#
#   deploy/slurm/submit.sh N RECIPE STORE [TAG] [extra sbatch options...]
#
# e.g. deploy/slurm/submit.sh 64 datasets/recipes/simgrasp.toml s3://lab-grasps/simgrasp v1 \
#        --partition=cpu --account=robotics
set -euo pipefail
here=$(cd "$(dirname "$0")" && pwd)
if [ $# -lt 3 ]; then
  echo "usage: $0 N RECIPE STORE [TAG] [sbatch options...]" >&2
  exit 2
fi
n=$1 recipe=$2 store=$3
shift 3
tag=""
if [ $# -gt 0 ] && [ "${1#-}" = "$1" ]; then tag=$1; shift; fi
case "$n" in ''|*[!0-9]*|0) echo "N must be a positive integer, not '$n'" >&2; exit 2 ;; esac
export GRASPFORGE_RECIPE=$recipe GRASPFORGE_STORE=$store
array=$(GRASPFORGE_STEP=worker sbatch --parsable --array=0-$((n - 1)) "$@" "$here/simgrasp.sbatch")
array=${array%%;*}
finish=$(GRASPFORGE_STEP=finish GRASPFORGE_TAG=${tag:-slurm-$array} sbatch --parsable \
  --dependency=afterok:"$array" --job-name=graspforge-finish --cpus-per-task=1 "$@" \
  "$here/simgrasp.sbatch")
echo "array $array"
echo "finish ${finish%%;*}"
