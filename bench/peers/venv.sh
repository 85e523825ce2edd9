#!/usr/bin/env bash
# Create (or reuse) a benchmark venv in the repository root and print its interpreter. The
# peers the benchmarks compare against live here, kept out of the test venv so the test
# command never downloads them.
#
#   bench/peers/venv.sh            .venv-bench: PyTorch CPU (scripts/bench-train.sh). PyPI's
#                                  Linux torch wheel pulls its CUDA runtime too (about 3 GB);
#                                  only the CPU is used.
#   bench/peers/venv.sh geometry   .venv-peers: open3d (Embree ray casting), fpsample,
#                                  python-fcl and PyBullet (scripts/bench.sh), about 400 MB.
set -euo pipefail
here=$(dirname "$0")
case "${1:-torch}" in
  torch) exec "$here/../../scripts/python-env.sh" .venv-bench "torch==2.15.0 numpy==2.4.6" ;;
  geometry) exec "$here/../../scripts/python-env.sh" .venv-peers \
    "open3d-cpu==0.19.0 fpsample==0.3.3 python-fcl==0.7.0.11 pybullet==3.2.7 numpy==2.4.6" ;;
  *) echo "bench/peers/venv.sh: unknown venv ${1} (torch or geometry)" >&2; exit 2 ;;
esac
