#!/usr/bin/env bash
# The Slurm must-show of the cluster issue, on this one machine: install Debian's slurm-wlm
# and munge where they are missing, start munged, slurmctld and slurmd by hand (no systemd),
# submit deploy/slurm/simgrasp.sbatch as a 2-task array plus its afterok finish job
# (deploy/slurm/submit.sh) on the demo recipe, wait, and check the result: both jobs
# COMPLETED, every shard committed exactly once, verify passes, the tag exists, and the
# dataset is byte-identical to a single local run.
#
#   scripts/slurm-test.sh BINARY        (scripts/test.sh passes target/debug/graspforge)
#
# Exit 0: passed. Exit 1: failed. Exit 3: skipped, with the reason on stderr (not root, no
# apt-get, or the packages cannot be installed); GRASPFORGE_REQUIRE_SLURM=1 turns a skip into
# a failure.
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
bin=$(realpath "${1:?usage: scripts/slurm-test.sh GRASPFORGE_BINARY}")
skip() {
  echo "slurm-test: SKIPPED: $*" >&2
  if [ -n "${GRASPFORGE_REQUIRE_SLURM:-}" ]; then exit 1; fi
  exit 3
}
if ! command -v sbatch >/dev/null || ! command -v slurmctld >/dev/null || ! command -v munged >/dev/null; then
  [ "$(id -u)" = 0 ] || skip "Slurm is not installed and this is not root"
  command -v apt-get >/dev/null || skip "Slurm is not installed and there is no apt-get"
  echo "slurm-test: installing slurm-wlm and munge (apt)" >&2
  (apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq \
    slurm-wlm munge >/dev/null) || skip "apt-get could not install slurm-wlm and munge"
fi

host=$(hostname -s)
cpus=$(nproc)
mem=$(( $(awk '/MemTotal/ {print $2}' /proc/meminfo) / 1024 - 1024 ))
conf=/etc/slurm/slurm.conf
mkdir -p /etc/slurm /var/spool/slurmctld /var/spool/slurmd /var/log/slurm /run/munge
cat > "$conf" <<CONF
# Written by graspforge scripts/slurm-test.sh: a one-node cluster for the test.
ClusterName=graspforge-test
SlurmctldHost=$host
AuthType=auth/munge
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
SchedulerType=sched/backfill
SelectType=select/cons_tres
SelectTypeParameters=CR_Core_Memory
ReturnToService=2
SlurmctldPidFile=/run/slurmctld.pid
SlurmdPidFile=/run/slurmd.pid
SlurmdSpoolDir=/var/spool/slurmd
StateSaveLocation=/var/spool/slurmctld
SlurmctldLogFile=/var/log/slurm/slurmctld.log
SlurmdLogFile=/var/log/slurm/slurmd.log
SlurmUser=root
MpiDefault=none
NodeName=$host CPUs=$cpus RealMemory=$mem State=UNKNOWN
PartitionName=test Nodes=$host Default=YES MaxTime=INFINITE State=UP
CONF
# munge: a key, then the daemon (as the munge user the package made).
if [ ! -s /etc/munge/munge.key ]; then
  mungekey --create >/dev/null 2>&1 || dd if=/dev/urandom of=/etc/munge/munge.key bs=1024 count=1 2>/dev/null
fi
chown -R munge:munge /etc/munge /run/munge /var/lib/munge /var/log/munge 2>/dev/null || true
chmod 0700 /etc/munge; chmod 0400 /etc/munge/munge.key
pgrep -x munged >/dev/null || runuser -u munge -- /usr/sbin/munged
pgrep -x slurmctld >/dev/null || slurmctld
pgrep -x slurmd >/dev/null || slurmd
for _ in $(seq 60); do
  if sinfo -h -o %T 2>/dev/null | grep -qE '^(idle|mixed|allocated)'; then break; fi
  sleep 1
done
sinfo -h -o %T | grep -qE '^(idle|mixed|allocated)' || { sinfo >&2 || true; echo "slurm-test: the node never became idle" >&2; exit 1; }

work=$(mktemp -d /tmp/graspforge-slurm.XXXXXX)
trap 'rm -rf "$work"' EXIT
cd "$work"
recipe=$root/datasets/recipes/demo.toml
# The demo on 3 of its 8 scenes, as the other cluster tests run it.
sed 's/^count = 8$/count = 3/' "$recipe" > demo3.toml
grep -q '^count = 3$' demo3.toml || { echo "slurm-test: could not trim the demo recipe" >&2; exit 1; }
"$bin" run demo3.toml --store "$work/local" --quiet >/dev/null
mkdir -p out
export GRASPFORGE_BIN=$bin GRASPFORGE_THREADS=1 GRASPFORGE_WAIT=600
ids=$("$root/deploy/slurm/submit.sh" 2 "$work/demo3.toml" "$work/shared" slurm-test \
  --cpus-per-task=1 --mem=2G --output="$work/out/%x-%A_%a.out")
array=$(awk '/^array/ {print $2}' <<<"$ids")
finish=$(awk '/^finish/ {print $2}' <<<"$ids")
echo "slurm-test: array job $array, finish job $finish" >&2
for _ in $(seq 1200); do
  if [ -z "$(squeue -h -j "$array,$finish" 2>/dev/null)" ]; then break; fi
  sleep 1
done
states=$(sacct -n -X -P -j "$array,$finish" -o JobID,State 2>/dev/null || true)
if [ -z "$states" ]; then
  # Without accounting storage sacct knows nothing; the job output files say it instead.
  states=$(scontrol show job "$finish" 2>/dev/null | grep -o 'JobState=[A-Z]*' || true)
fi
echo "$states" >&2
cat "$work"/out/*.out >&2 || true
fail() { echo "slurm-test: FAILED: $*" >&2; exit 1; }
ls "$work"/out/graspforge-finish-*.out >/dev/null 2>&1 || fail "the finish job never ran"
grep -q "ok" "$work"/out/graspforge-finish-*.out || fail "verify did not pass"
"$bin" verify --store "$work/shared" >/dev/null || fail "verify failed"
"$bin" tag --list --store "$work/shared" | grep -q slurm-test || fail "no tag slurm-test"
python3 - "$work/local" "$work/shared" <<'PY' || fail "the Slurm dataset differs from the local run"
import json, os, sys
def commits(store):
    out = []
    for f in os.listdir(os.path.join(store, "_log")):
        e = json.load(open(os.path.join(store, "_log", f)))
        if "files" in e:
            out.append((e["stage"], e["shard_id"], e["key"],
                        tuple((x["path"], x["blake3"]) for x in e["files"])))
    return sorted(out)
a, b = commits(sys.argv[1]), commits(sys.argv[2])
keys = [c[2] for c in b]
assert len(keys) == len(set(keys)), "a key committed twice"
assert a == b, f"{len(a)} local commits vs {len(b)} on Slurm"
print(f"slurm-test: {len(b)} shards committed exactly once, identical to the local run")
PY
echo "slurm-test: passed" >&2
