"""Join ours.json and the peers' JSON files (from scripts/bench.sh) into one Markdown table:
each figure, ours, the peer's, and the ratio (how many times faster we are).

    python bench/peers/table.py DIR
"""
import json
import os
import sys

d = sys.argv[1]
ours = json.load(open(os.path.join(d, "ours.json")))
peers = {}
for f in sorted(os.listdir(d)):
    if f.startswith("peer-") and f.endswith(".json"):
        peers.update({k: (v, json.load(open(os.path.join(d, f)))["peer"])
                      for k, v in json.load(open(os.path.join(d, f))).items() if k != "peer"})

# (section, key, label, unit, higher is better, format)
rows = [
    ("rays_torus", "mrays_per_s_1t", "rays, 10k-triangle torus, 640x480, 1 thread", "Mrays/s", True),
    ("rays_torus", "mrays_per_s_2t", "rays, 10k-triangle torus, 640x480, 2 threads", "Mrays/s", True),
    ("rays_clutter", "mrays_per_s_1t", "rays, 15-object clutter, top camera 1280x720, 1 thread", "Mrays/s", True),
    ("rays_clutter", "mrays_per_s_2t", "rays, 15-object clutter, top camera 1280x720, 2 threads", "Mrays/s", True),
    ("fps_exact", "ms", "exact FPS, 1,024 of 100k points, 1 thread", "ms", False),
    ("fps_kdline", "ms", "bucketed FPS (ours: exact picks) vs fpsample's approximate kdline, 1,024 of 100k", "ms", False),
    ("collision", "checks_per_s", "four-box gripper checks, 10k-triangle torus, 1 thread", "checks/s", True),
    ("trials", "single_ms", "tug trial, a 5 cm cube alone", "ms/trial", False),
    ("trials", "clutter_ms_per_trial", "tug trials, 15-object clutter, one per object", "ms/trial", False),
]
print("| figure | ours | peer | peer's | ours ÷ peer (× faster) |")
print("|---|---|---|---|---|")
for sec, key, label, unit, higher in rows:
    mine = "fps_bucketed" if sec == "fps_kdline" else sec
    if mine not in ours or sec not in peers:
        continue
    a, (b, name) = ours[mine][key], (peers[sec][0][key], peers[sec][1])
    ratio = a / b if higher else b / a
    def f(x):
        return f"{x:,.0f}" if x >= 1000 else f"{x:.3g}" if x < 10 else f"{x:.1f}"
    print(f"| {label} | {f(a)} {unit} | {name} | {f(b)} {unit} | {ratio:.2f}× |")
# Quality checks the peers make on the same inputs.
checks = []
if "rays_torus" in peers:
    for s in ("rays_torus", "rays_clutter"):
        o, p = ours[s], peers[s][0]
        checks.append(f"{s}: hits on meshes {o['hits_mesh']} (ours) vs {p['hits_mesh']}, on the table {o['hits_table']} vs {p['hits_table']}")
if "fps_exact" in peers:
    p = peers["fps_exact"][0]
    checks.append(f"exact FPS: {p['same_picks_as_ours']} of {p['k']} picks the same as fpsample's; coverage radius {p['coverage_ours']:.4f} (ours) vs {p['coverage']:.4f}")
if "fps_kdline" in peers:
    p = peers["fps_kdline"][0]
    checks.append(f"fpsample bucket_fps_kdline (approximate, h=7): {p['ms']:.1f} ms, coverage radius {p['coverage']:.4f}")
    if "fps_bucketed" in ours:
        o = ours["fps_bucketed"]
        checks.append(f"our bucketed FPS: {o['ms']:.1f} ms, picks identical to our exact FPS: {o['same_as_exact']}")
if "collision" in peers:
    p = peers["collision"][0]
    checks.append(f"collision: {p['agree_with_ours']} of {p['checks']} verdicts agree ({p['passes']} passes in fcl, {ours['collision']['passes']} in ours)")
if "trials" in peers:
    p, o = peers["trials"][0], ours["trials"]
    checks.append(f"trials: {o['clutter_steps_per_trial']:.0f} (ours) vs {p['clutter_steps_per_trial']:.0f} steps per clutter trial; outcomes {o['clutter_outcomes']} vs {p['clutter_outcomes']}")
print()
for c in checks:
    print(f"- {c}")
