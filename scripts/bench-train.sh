#!/usr/bin/env bash
# One Sim-GraspNet training step in burn against the same architecture in PyTorch CPU, on the
# same input and weights (train/examples/step_dump.rs, bench/peers/torch_step.py), at 2
# threads each. Prints both times and burn/torch; the PyTorch side first checks that its loss
# on the shared input equals burn's.
#
#   scripts/bench-train.sh [--preset cpu] [--batch 4] [--steps 10]
set -euo pipefail
cd "$(dirname "$0")/.."
py=$(bench/peers/venv.sh)
out=$(mktemp -d)
trap 'rm -rf "$out"' EXIT
RAYON_NUM_THREADS=2 cargo run --quiet --release -p graspforge-train --example step_dump -- "$out" "$@"
"$py" bench/peers/torch_step.py "$out" --threads 2
