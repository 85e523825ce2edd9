"""Gripper collision checks in python-fcl on peer_bench's torus and 1,000 gripper poses: for
each pose, every one of the Fetch's boxes against the torus's BVH (OBBRSS) and against the
table, as the label (collision quality = boxes passed / 4) needs. A pose passes when no finger
or base box touches the mesh or the table and the closing region overlaps the mesh (our
`check` also computes overlap fractions; fcl gives verdicts only).
Prints JSON: checks/s on 1 thread and how many verdicts agree with ours.

    python bench/peers/collision_fcl.py DIR [--reps 5]
"""
import json

import fcl
import numpy as np

from common import args, median_secs


def quat_to_mat(q):
    x, y, z, w = q
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ])


def main():
    a, meta, arr = args(5)
    v = arr("collision_vertices").astype(np.float64)
    t = arr("collision_triangles").astype(np.int32)
    m = fcl.BVHModel()
    m.beginModel(len(v), len(t))
    m.addSubModel(v, t)
    m.endModel()
    mesh = fcl.CollisionObject(m, fcl.Transform())
    h = meta["table_half"]
    table = fcl.CollisionObject(fcl.Box(2 * h, 2 * h, 0.02), fcl.Transform(np.array([0, 0, -0.01])))
    boxes = meta["gripper_boxes"]
    poses = arr("collision_poses").astype(np.float64)
    frames = [(quat_to_mat(p[3:]), p[:3]) for p in poses]
    shapes = [(b["role"], fcl.Box(*b["size"]), np.array(b["centre"])) for b in boxes]
    req = fcl.CollisionRequest()

    def verdicts():
        # Every box is checked, as the label needs: collision quality = boxes passed / 4.
        out = []
        for rot, tr in frames:
            passed = 0
            for role, shape, c in shapes:
                o = fcl.CollisionObject(shape, fcl.Transform(rot, tr + rot @ c))
                hit = fcl.collide(o, mesh, req, fcl.CollisionResult()) > 0
                if role == "closing":
                    passed += hit
                else:
                    passed += not hit and fcl.collide(o, table, req, fcl.CollisionResult()) == 0
            out.append(passed == len(shapes))
        return out

    ver = np.array(verdicts(), dtype=np.uint8)
    ours = arr("collision_ours")
    sec = median_secs(a.reps, verdicts)
    print(json.dumps({
        "peer": "python-fcl " + getattr(fcl, "__version__", "0.7.0.11"),
        "collision": {"checks": len(frames), "checks_per_s": len(frames) / sec,
                      "passes": int(ver.sum()), "agree_with_ours": int(np.sum(ver == ours))},
    }))


if __name__ == "__main__":
    main()
