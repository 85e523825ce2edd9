#!/usr/bin/env bash
# The side-by-side benchmark: graspforge and the peer a user would pick instead, on the same
# inputs, in one run on this machine. Ray casting against open3d's RaycastingScene (Embree),
# exact FPS against fpsample, four-box gripper checks against python-fcl, and the `tug` grasp
# trial against PyBullet. stages/examples/peer_bench.rs writes the inputs
# (graspforge_stages::fixtures, which the criterion benches use too) and times ours;
# bench/peers/*.py time the peers on those files (in .venv-peers, made by
# bench/peers/venv.sh geometry); bench/peers/table.py prints one table with the ratios.
#
#   scripts/bench.sh [--quick] [--out DIR] [--only rays,fps,collision,trials]
#   (--quick: one repetition each, for a smoke run; --only: those figures alone)
set -euo pipefail
cd "$(dirname "$0")/.."
reps=5 quick="" out="" only=rays,fps,collision,trials
while [ $# -gt 0 ]; do
  case "$1" in
    --quick) reps=1 quick=--quick ;;
    --out) out=$2; shift ;;
    --only) only=$2; shift ;;
    *) echo "scripts/bench.sh: unknown argument $1" >&2; exit 2 ;;
  esac
  shift
done
py=$(bench/peers/venv.sh geometry)
if [ -z "$out" ]; then
  out=$(mktemp -d)
  trap 'rm -rf "$out"' EXIT
fi
mkdir -p "$out"
rm -f "$out"/peer-*.json   # a reused --out must not join an earlier run's peers to this one
cargo run --quiet --release -p graspforge-stages --example peer_bench -- "$out" $quick --only "$only"
for peer in rays_open3d fps_fpsample collision_fcl trials_pybullet; do
  case ",$only," in *",${peer%%_*},"*) ;; *) continue ;; esac
  echo "peer: $peer" >&2
  "$py" "bench/peers/$peer.py" "$out" --reps "$reps" > "$out/peer-$peer.json"
done
echo "# $(date -u +%Y-%m-%d), $(nproc) cores: $(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2 | xargs)"
"$py" bench/peers/table.py "$out"
