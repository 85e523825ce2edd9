"""Independent check of graspforge's gripper collision verdicts with python-fcl.

usage: check_collisions.py STORE GRIPPER_TOML SCENE N SEED

Replays N random candidates of one scene: every finger and base box of the gripper (from the
same TOML graspforge uses), posed as the candidate says, is tested with FCL against every kept
object's mesh (box vs BVH mesh) and against the table (any corner below z = 0). A box wholly
inside a closed mesh touches no triangle, so, as graspforge does, a box whose centre is inside
a mesh (ray parity, numpy) also collides. The first colliding box in file order must equal the
one graspforge names (or neither names one). Exits non-zero on the first disagreement.
"""
import glob
import json
import os
import sys
import tomllib

import fcl
import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq


def table(store, stage, name, scene):
    for entry_path in sorted(glob.glob(os.path.join(store, "_log", "*.json"))):
        e = json.load(open(entry_path))
        if e["stage"] == stage and e["shard_id"] == scene:
            for f in e["files"]:
                if f["table"] == name:
                    return pq.read_table(os.path.join(store, f["path"]))
    sys.exit(f"no committed {stage}/{scene} table {name}")


def all_rows(store, stage, name):
    tabs = []
    for entry_path in sorted(glob.glob(os.path.join(store, "_log", "*.json"))):
        e = json.load(open(entry_path))
        if e["stage"] == stage:
            tabs += [pq.read_table(os.path.join(store, f["path"])) for f in e["files"] if f["table"] == name]
    return pa.concat_tables(tabs)


def quat_matrix(q):
    x, y, z, w = q
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ])


def inside(point, tri):
    """Ray-parity point containment against world-space triangles (n, 3, 3)."""
    d = np.array([0.5773503, 0.5773491, 0.5773515])
    e1 = tri[:, 1] - tri[:, 0]
    e2 = tri[:, 2] - tri[:, 0]
    h = np.cross(d, e2)
    a = np.einsum("ij,ij->i", e1, h)
    ok = np.abs(a) > 1e-12
    f = np.where(ok, 1.0 / np.where(ok, a, 1.0), 0.0)
    s = point - tri[:, 0]
    u = f * np.einsum("ij,ij->i", s, h)
    q = np.cross(s, e1)
    v = f * (q @ d)
    t = f * np.einsum("ij,ij->i", e2, q)
    hits = ok & (u >= 0) & (v >= 0) & (u + v <= 1) & (t > 1e-9)
    return int(hits.sum()) % 2 == 1


def main(store, gripper_path, scene, n, seed):
    gripper = tomllib.load(open(gripper_path, "rb"))
    boxes = [b for b in gripper["boxes"] if b["role"] in ("finger", "base")]
    placed = table(store, "scenes", "scene_objects", scene).to_pylist()
    meshes = {r["object_id"]: r for r in all_rows(store, "objects", "object_meshes").to_pylist()}
    objects = []
    for r in placed:
        if r["removed"]:
            continue
        m = meshes[r["object_id"]]
        # Similar-test instances are scaled (scene_objects.scale; 1 elsewhere).
        v = np.array(m["vertices"], dtype=np.float64).reshape(-1, 3) * r.get("scale", 1.0)
        t = np.array(m["triangles"], dtype=np.int64).reshape(-1, 3)
        rot, pos = quat_matrix(r["orientation"]), np.array(r["position"])
        world = v @ rot.T + pos
        bvh = fcl.BVHModel()
        bvh.beginModel(len(world), len(t))
        bvh.addSubModel(world, t)
        bvh.endModel()
        objects.append((r["instance_id"], fcl.CollisionObject(bvh, fcl.Transform()), world[t]))
    cands = table(store, "candidates", "candidates", scene)
    verdicts = table(store, "collision", "collisions", scene)
    assert cands.num_rows == verdicts.num_rows, "collisions must have a row per candidate"
    rng = np.random.default_rng(seed)
    reasons = verdicts.column("reason").to_pylist()
    pick = [i for i in rng.permutation(cands.num_rows) if reasons[i] != "object_cap"][:n]
    assert len(pick) == n, f"only {len(pick)} checked candidates in scene {scene}"
    request = fcl.CollisionRequest()
    agree = 0
    for i in pick:
        c = cands.slice(i, 1).to_pylist()[0]
        rot = quat_matrix(c["orientation"])
        origin = np.array(c["position"], dtype=np.float64)
        first = None
        for b in boxes:
            centre = origin + rot @ np.array(b["centre"])
            half = np.array(b["size"]) / 2
            box = fcl.CollisionObject(fcl.Box(*b["size"]), fcl.Transform(rot, centre))
            corners = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]) * half
            world = corners @ rot.T + centre
            hit = bool(((world[:, 2] < 0) & (np.abs(world[:, 0]) <= 0.6) & (np.abs(world[:, 1]) <= 0.6)).any())
            for _, obj, tris in objects:
                if hit:
                    break
                hit = fcl.collide(box, obj, request, fcl.CollisionResult()) > 0 or inside(centre, tris)
            if hit:
                first = b["name"] + "_collision"
                break
        ours = reasons[i] if reasons[i].endswith("_collision") else None
        if ours != first:
            sys.exit(f"candidate {i} {c}: graspforge says {reasons[i]}, FCL says {first or 'no finger/base collision'}")
        agree += 1
    print(f"{agree} of {n} candidates agree with FCL")


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2], sys.argv[3], int(sys.argv[4]), int(sys.argv[5]))
