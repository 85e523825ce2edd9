#!/usr/bin/env bash
# The project's test command (README.md; .ci/run calls exactly this). On a fresh machine it
# creates the Python checker venv (pyarrow, DuckDB) and fetches the YCB meshes, then runs
# every test with both required, so none of them can silently skip.
set -euo pipefail
cd "$(dirname "$0")/.."
GRASPFORGE_PYTHON=$(scripts/python-env.sh)
scripts/fetch-ycb.sh data/ycb
export GRASPFORGE_PYTHON GRASPFORGE_YCB="$PWD/data/ycb" GRASPFORGE_REQUIRE_PYTHON=1 GRASPFORGE_REQUIRE_YCB=1
cargo fmt --all -- --check
cargo test --workspace --locked
# Benchmarks are not run in tests, but they must keep compiling.
cargo check --workspace --benches --locked
