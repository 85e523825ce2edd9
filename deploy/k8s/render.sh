#!/usr/bin/env bash
# Print deploy/k8s/simgrasp-job.yaml with its ${...} parameters filled in. Arguments are
# NAME=VALUE pairs; every parameter has a default:
#
#   NAME=graspforge-simgrasp  IMAGE=graspforge:0.1.0  WORKERS=4
#   RECIPE=/opt/graspforge/recipes/simgrasp.toml  STORE=s3://graspforge/simgrasp
#   S3_SECRET=graspforge-s3  CPU=2  MEMORY=4Gi
#
#   deploy/k8s/render.sh IMAGE=ghcr.io/lab/graspforge:0.1.0 WORKERS=64 | kubectl apply -f -
set -euo pipefail
declare -A p=(
  [NAME]=graspforge-simgrasp [IMAGE]=graspforge:0.1.0 [WORKERS]=4
  [RECIPE]=/opt/graspforge/recipes/simgrasp.toml [STORE]=s3://graspforge/simgrasp
  [S3_SECRET]=graspforge-s3 [CPU]=2 [MEMORY]=4Gi
)
for a in "$@"; do
  k=${a%%=*}
  if [ "$k" = "$a" ] || [ -z "${p[$k]+x}" ]; then
    echo "render.sh: unknown parameter '$a' (known: ${!p[*]})" >&2
    exit 2
  fi
  p[$k]=${a#*=}
done
case "${p[WORKERS]}" in ''|*[!0-9]*|0) echo "render.sh: WORKERS must be a positive integer" >&2; exit 2 ;; esac
# The manifest without its header comment (which names the parameters).
out=$(grep -v '^#' "$(dirname "$0")/simgrasp-job.yaml")
for k in "${!p[@]}"; do
  out=${out//"\${$k}"/${p[$k]}}
done
if grep -q '\${' <<<"$out"; then
  echo "render.sh: unfilled parameter: $(grep -o '\${[A-Z_0-9]*}' <<<"$out" | sort -u | xargs)" >&2
  exit 1
fi
printf '%s\n' "$out"
