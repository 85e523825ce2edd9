#!/usr/bin/env bash
# Schema-check the Kubernetes template: render deploy/k8s/simgrasp-job.yaml (render.sh, with
# its defaults and with a 64-worker example) and validate it against the Kubernetes API
# schemas with kubernetes-validate (offline; it ships the schemas), strict: unknown fields
# fail. kubeconform is not on any registry this project can reach; kubernetes-validate is on
# PyPI and lives in its own venv, .venv-k8s.
#
#   scripts/k8s-validate.sh [KUBERNETES_VERSION]      (default 1.33.0)
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
version=${1:-1.33.0}
py=$("$root/scripts/python-env.sh" .venv-k8s "kubernetes-validate==1.37.0")
kv=$(dirname "$py")/kubernetes-validate
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
"$root/deploy/k8s/render.sh" > "$tmp/default.yaml"
"$root/deploy/k8s/render.sh" IMAGE=ghcr.io/example/graspforge:0.1.0 WORKERS=64 CPU=4 \
  MEMORY=8Gi STORE=s3://lab-grasps/simgrasp > "$tmp/w64.yaml"
"$kv" -k "$version" --strict "$tmp/default.yaml" "$tmp/w64.yaml"
# The schema cannot know that the completion index must reach the worker flag.
for f in "$tmp"/*.yaml; do
  grep -q -- '--worker "$JOB_COMPLETION_INDEX/$GRASPFORGE_WORKERS"' "$f" \
    || { echo "k8s-validate: $f does not pass the completion index as --worker" >&2; exit 1; }
  grep -q 'completionMode: Indexed' "$f" || { echo "k8s-validate: $f is not an Indexed Job" >&2; exit 1; }
done
echo "k8s-validate: the Job manifest is valid for Kubernetes $version"
