"""Ray casting in open3d's RaycastingScene (Embree) on peer_bench's meshes and rays: the
10k-triangle torus at 640x480 and the 15-object clutter scene from the released top camera
at 1280x720, each with the 1.2 m table as two triangles. Prints JSON (Mrays/s at 1 and 2
threads, and the hit counts, which should match ours).

    python bench/peers/rays_open3d.py DIR [--reps 5]
"""
import json

import numpy as np
import open3d as o3d

from common import args, median_secs


def scene_of(arr, name, table_half):
    s = o3d.t.geometry.RaycastingScene()
    v, t, inst = arr(f"{name}_vertices"), arr(f"{name}_triangles"), arr(f"{name}_instances")
    ids = {}
    for v0, nv, t0, nt, iid in inst:
        tri = t[t0:t0 + nt] - v0
        g = s.add_triangles(
            o3d.core.Tensor(np.ascontiguousarray(v[v0:v0 + nv])),
            o3d.core.Tensor(np.ascontiguousarray(tri.astype(np.uint32))),
        )
        ids[g] = int(iid)
    h = table_half
    tv = np.array([[-h, -h, 0], [h, -h, 0], [h, h, 0], [-h, h, 0]], dtype=np.float32)
    tt = np.array([[0, 1, 2], [0, 2, 3]], dtype=np.uint32)
    table = s.add_triangles(o3d.core.Tensor(tv), o3d.core.Tensor(tt))
    return s, table


def figures(s, table, rays, reps):
    r = o3d.core.Tensor(np.ascontiguousarray(rays))
    out = s.cast_rays(r, nthreads=1)
    gid = out["geometry_ids"].numpy()
    hit = np.isfinite(out["t_hit"].numpy())
    res = {
        "rays": int(len(rays)),
        "hits_mesh": int(np.sum(hit & (gid != table))),
        "hits_table": int(np.sum(hit & (gid == table))),
    }
    for threads in (1, 2):
        sec = median_secs(reps, lambda: s.cast_rays(r, nthreads=threads))
        res[f"mrays_per_s_{threads}t"] = len(rays) / sec / 1e6
    return res


def main():
    a, meta, arr = args(5)
    out = {"peer": f"open3d {o3d.__version__} RaycastingScene.cast_rays (Embree)"}
    for name in ("torus", "clutter"):
        s, table = scene_of(arr, name, meta["table_half"])
        out[f"rays_{name}"] = figures(s, table, arr(f"{name}_rays"), a.reps)
    print(json.dumps(out))


if __name__ == "__main__":
    main()
