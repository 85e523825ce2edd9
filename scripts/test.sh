#!/usr/bin/env bash
# The project's test command (README.md; .ci/run calls exactly this). On a fresh machine it
# creates the Python checker venv (pyarrow, DuckDB, datasets, python-fcl), fetches the YCB
# meshes and installs a headless Chromium (Debian's package) for the report test, then runs
# every test with all three required, so none of them can silently skip.
set -euo pipefail
cd "$(dirname "$0")/.."
GRASPFORGE_PYTHON=$(scripts/python-env.sh)
scripts/fetch-ycb.sh data/ycb
GRASPFORGE_CHROMIUM=$(scripts/chromium.sh)
export GRASPFORGE_PYTHON GRASPFORGE_YCB="$PWD/data/ycb" GRASPFORGE_CHROMIUM
export GRASPFORGE_REQUIRE_PYTHON=1 GRASPFORGE_REQUIRE_YCB=1 GRASPFORGE_REQUIRE_CHROMIUM=1
cargo fmt --all -- --check
cargo test --workspace --locked
# Benchmarks are not run in tests, but they must keep compiling: built (not run) in the test
# profile, on top of the tests' dependencies, where a separate `cargo check` would type-check
# every dependency a second time.
cargo test --workspace --benches --no-run --locked
