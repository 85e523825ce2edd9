#!/usr/bin/env bash
# Create (or reuse) a Python virtual environment in the repository root and print its
# interpreter. Without arguments: the project's venv, .venv, with the independent checkers
# the tests use (pyarrow, DuckDB and Hugging Face datasets read every table graspforge writes,
# python-fcl checks gripper collisions, trimesh writes the outside PLY clouds `infer` reads).
# With arguments: another venv and its requirements
# (bench/peers/venv.sh makes the benchmark venv so).
#
#   scripts/python-env.sh [NAME "REQUIREMENT..."]
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
venv="$root/${1:-.venv}"
reqs="${2:-pyarrow==26.0.1 duckdb==2.0.1 python-fcl==0.7.0.11 numpy==2.4.6 datasets==5.2.0 trimesh==5.2.5}"
stamp="$venv/.graspforge-reqs"
if [ ! -x "$venv/bin/python" ] || [ "$(cat "$stamp" 2>/dev/null)" != "$reqs" ]; then
  python3 -m venv "$venv" >&2
  "$venv/bin/python" -m pip install --quiet --disable-pip-version-check $reqs >&2
  echo "$reqs" > "$stamp"
fi
echo "$venv/bin/python"
