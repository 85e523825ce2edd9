#!/usr/bin/env bash
# Cluster scaling on this machine: the demo recipe run by 1, 2 and 4 workers (`--worker I/N`,
# one thread each) against moto's S3 server on loopback, trials/s of each and the ratio to
# one worker; the log's commit rate with 4 writers and its load (startup) time, on moto and
# on the local store (pipeline/examples/log_bench.rs). Prints JSON lines, then a table.
#
#   bench/cluster/scaling.sh [ENTRIES]        (log entries for the commit/load figures; 10000)
#
# Needs the release binary (cargo build --release) and makes .venv-s3 (moto) if missing.
set -euo pipefail
root=$(cd "$(dirname "$0")/../.." && pwd)
cd "$root"
entries=${1:-10000}
moto=$(dirname "$(scripts/python-env.sh .venv-s3 "moto[server]==5.2.1")")/moto_server
bin=$root/target/release/graspforge
cargo build --quiet --release --bin graspforge
cargo build --quiet --release -p graspforge-pipeline --example log_bench
port=$(python3 -c 'import socket; s=socket.socket(); s.bind(("127.0.0.1",0)); print(s.getsockname()[1])')
"$moto" -H 127.0.0.1 -p "$port" >/dev/null 2>&1 &
server=$!
work=$(mktemp -d)
trap 'kill $server 2>/dev/null; rm -rf "$work"' EXIT
for _ in $(seq 100); do curl -s "http://127.0.0.1:$port" >/dev/null && break; sleep 0.1; done
curl -s -X PUT "http://127.0.0.1:$port/bench" >/dev/null
export AWS_ACCESS_KEY_ID=testing AWS_SECRET_ACCESS_KEY=testing AWS_REGION=us-east-1 \
  AWS_ENDPOINT="http://127.0.0.1:$port" AWS_ALLOW_HTTP=true
demo=datasets/recipes/demo.toml
for n in 1 2 4; do
  t0=$(date +%s.%N)
  pids=()
  for i in $(seq 0 $((n - 1))); do
    "$bin" run "$demo" --store "s3://bench/w$n" --worker "$i/$n" --threads 1 --quiet --json \
      > "$work/w$n-$i.json" &
    pids+=($!)
  done
  for p in "${pids[@]}"; do wait "$p"; done
  t1=$(date +%s.%N)
  trials=$("$bin" status "$demo" --store "s3://bench/w$n" --json | python3 -c '
import json, sys
st = json.load(sys.stdin)
print(int(next(s for s in st["stages"] if s["stage"] == "simulate")["metrics"]["trials"]))')
  sim=$(python3 -c '
import json, sys
print(max(next(s for s in json.load(open(f))["stages"] if s["stage"] == "simulate")["wall_seconds"] for f in sys.argv[1:]))' "$work"/w$n-*.json)
  echo "{\"workers\": $n, \"wall_s\": $(python3 -c "print($t1 - $t0)"), \"simulate_wall_s\": $sim, \"trials\": $trials}"
done | tee "$work/runs.jsonl"
for w in 1 4; do
  target/release/examples/log_bench "s3://bench/log-w$w" "$entries" "$w"
done | tee "$work/log-s3.jsonl"
target/release/examples/log_bench "$work/local-log" "$entries" 4 | tee "$work/log-local.jsonl"
python3 - "$work" <<'PY'
import json, sys, os
w = sys.argv[1]
runs = [json.loads(l) for l in open(os.path.join(w, "runs.jsonl"))]
base = runs[0]["trials"] / runs[0]["simulate_wall_s"]
print("\n| workers (1 thread each) | run wall | simulate wall | trials/s | vs 1 worker |")
print("|---|---|---|---|---|")
for r in runs:
    tps = r["trials"] / r["simulate_wall_s"]
    print(f"| {r['workers']} | {r['wall_s']:.1f} s | {r['simulate_wall_s']:.1f} s | {tps:.1f} | {tps / base:.2f}× |")
print("\n| log | writers | entries | commits/s | load (startup) |")
print("|---|---|---|---|---|")
for f in ["log-s3.jsonl", "log-local.jsonl"]:
    for l in open(os.path.join(w, f)):
        r = json.loads(l)
        print(f"| {r['store']} | {r['writers']} | {r['entries']} | {r['commits_per_s']:.0f} | {r['load_seconds']:.2f} s |")
PY
