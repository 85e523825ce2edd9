#!/usr/bin/env bash
# The project's test command (README.md; .ci/run calls exactly this). On a fresh machine it
# creates the Python checker venv (pyarrow, DuckDB, datasets, python-fcl), fetches the YCB
# meshes, installs a headless Chromium (Debian's package) for the report test and moto's S3
# server (its own venv, .venv-s3) for the cluster test, then runs every test with all four
# required, so none of them can silently skip.
set -euo pipefail
cd "$(dirname "$0")/.."
GRASPFORGE_PYTHON=$(scripts/python-env.sh)
scripts/fetch-ycb.sh data/ycb
GRASPFORGE_CHROMIUM=$(scripts/chromium.sh)
GRASPFORGE_MOTO=$(dirname "$(scripts/python-env.sh .venv-s3 "moto[server]==5.2.1")")/moto_server
export GRASPFORGE_PYTHON GRASPFORGE_YCB="$PWD/data/ycb" GRASPFORGE_CHROMIUM GRASPFORGE_MOTO
export GRASPFORGE_REQUIRE_PYTHON=1 GRASPFORGE_REQUIRE_YCB=1 GRASPFORGE_REQUIRE_CHROMIUM=1
export GRASPFORGE_REQUIRE_S3=1
cargo fmt --all -- --check
cargo test --workspace --locked
# The cluster templates: the Kubernetes Job is schema-checked, and the Slurm template runs on
# a one-node Slurm this script installs (apt) and starts; where it cannot be installed (not
# root, no apt) it says SKIPPED and why, and the suite goes on.
scripts/k8s-validate.sh
rc=0
scripts/slurm-test.sh target/debug/graspforge || rc=$?
case $rc in
  0) ;;
  3) echo "test.sh: the Slurm test was SKIPPED (reason above)" >&2 ;;
  *) exit "$rc" ;;
esac
# Benchmarks are not run in tests, but they must keep compiling: built (not run) in the test
# profile, on top of the tests' dependencies, where a separate `cargo check` would type-check
# every dependency a second time.
cargo test --workspace --benches --no-run --locked
# The GPU training backend must keep compiling though no CI machine has a GPU: type-checked
# with the CUDA version named (cudarc then needs no toolkit; it loads CUDA at run time) and
# DOCS_RS set, which makes cubecl's LLVM bundler skip the download its build script would
# otherwise make (a real `--features cuda` build needs that download: docs/training.md).
DOCS_RS=1 CUDARC_CUDA_VERSION=12080 cargo check -p graspforge-train --features cuda --locked
