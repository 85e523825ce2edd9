"""Project a recipe's wall time on N workers under `run --worker I/N`'s fixed partition, from
measured per-scene costs (`graspforge timing-report --json` of a run of the same recipe) and
the log's commit rate (bench/cluster/scaling.sh measures it).

    python3 bench/cluster/project.py TIMING.json --scenes 500 --workers 64 --threads 2 \
        --commits-per-s 40

Scene i of every per-scene stage is worker i mod N's, so a scene's chain of stages never
waits on another worker; only the object-level stage before them does. A worker's wall time
is its scenes' summed cost over its threads (greedy: longest first onto the least-loaded
thread). Scene costs for the projected count are drawn with replacement from the measured
ones (seeded), 1,000 times: the mean, the 2.5-97.5% range, and the balance (the slowest
worker against the mean worker) are printed as JSON.
"""
import argparse, json, random, statistics

ap = argparse.ArgumentParser()
ap.add_argument("timing")
ap.add_argument("--scenes", type=int, default=500)
ap.add_argument("--workers", type=int, default=64)
ap.add_argument("--threads", type=int, default=2)
ap.add_argument("--commits-per-s", type=float, required=True)
ap.add_argument("--draws", type=int, default=1000)
a = ap.parse_args()

t = json.load(open(a.timing))
costs = [sum(v for v in s[1].values()) for s in t["scenes"]]
fixed = sum(s["seconds"] for s in t["stages"] if not s["per_scene"])
per_scene_stages = sum(1 for s in t["stages"] if s["per_scene"])
object_shards = sum(s["shards"] for s in t["stages"] if not s["per_scene"])
commits = object_shards + a.scenes * per_scene_stages

def worker_wall(cs):
    lanes = [0.0] * a.threads
    for c in sorted(cs, reverse=True):
        i = lanes.index(min(lanes))
        lanes[i] += c
    return max(lanes)

rng = random.Random(7)
walls, balance = [], []
for _ in range(a.draws):
    draw = [rng.choice(costs) for _ in range(a.scenes)]
    per = [worker_wall(draw[w::a.workers]) for w in range(a.workers)]
    head = fixed / (a.workers * a.threads)
    # Commits counted as if none overlapped any work: an upper bound on the log's cost.
    walls.append(head + max(per) + commits / a.commits_per_s)
    balance.append(max(per) / statistics.mean(per))
walls.sort()
ideal = (fixed / (a.workers * a.threads) + sum(costs) / len(costs) * a.scenes / (a.workers * a.threads)
         + commits / a.commits_per_s)
print(json.dumps({
    "scenes": a.scenes, "workers": a.workers, "threads": a.threads,
    "measured_scenes": len(costs), "scene_mean_s": statistics.mean(costs),
    "scene_sd_s": statistics.stdev(costs), "object_stage_s": fixed, "commits": commits,
    "commits_per_s": a.commits_per_s,
    "hours": statistics.mean(walls) / 3600,
    "hours_lo": walls[int(0.025 * len(walls))] / 3600,
    "hours_hi": walls[int(0.975 * len(walls)) - 1] / 3600,
    "perfect_balance_hours": ideal / 3600,
    "slowest_over_mean_worker": statistics.mean(balance),
}, indent=1))
