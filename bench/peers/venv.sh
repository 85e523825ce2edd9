#!/usr/bin/env bash
# Create (or reuse) the benchmark venv, .venv-bench in the repository root: the peers the
# benchmarks compare against (PyTorch CPU), kept out of the test venv so the test command
# never downloads them. PyPI's Linux torch wheel pulls its CUDA runtime libraries too (about
# 3 GB); only the CPU is used. Prints the interpreter path.
set -euo pipefail
exec "$(dirname "$0")/../../scripts/python-env.sh" .venv-bench "torch==2.15.0 numpy==2.4.6"
