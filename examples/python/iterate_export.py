"""Iterate a `graspforge export --training OUT/` view in batches, as a PyTorch or JAX input
pipeline would: pyarrow reads the Parquet row groups, numpy shapes each cloud; no torch needed.

    python examples/python/iterate_export.py OUT/ [--split train] [--batch 4]

Each batch is a dict of numpy arrays: points (B, N, 3), normals (B, N, 3), gcs (B, N) padded
to the batch's largest cloud with `mask` (B, N) and `gcs_known` (B, N: where the GCS target is
known; mask the loss elsewhere), plus per-cloud lists of the scene's centre,
approach and grasp targets. In PyTorch, wrap `batches()` in an IterableDataset; in JAX, feed
the arrays to `jax.device_put`.
"""
import argparse
import glob
import os

import numpy as np
import pyarrow.parquet as pq


def clouds(out, split=None):
    """Yield one dict per cloud, reading one row group at a time (bounded memory)."""
    pattern = os.path.join(out, f"split={split}" if split else "split=*", "scene-*.parquet")
    for path in sorted(glob.glob(pattern)):
        f = pq.ParquetFile(path)
        for g in range(f.num_row_groups):
            for row in f.read_row_group(g).to_pylist():
                n = row["num_points"]
                yield {
                    "scene_id": row["scene_id"],
                    "cloud_id": row["cloud_id"],
                    "kind": row["kind"],
                    "split": row["split"],
                    "points": np.asarray(row["points"], dtype=np.float32).reshape(n, 3),
                    "normals": np.asarray(row["normals"], dtype=np.float32).reshape(n, 3),
                    "instance_ids": np.asarray(row["instance_ids"], dtype=np.uint32),
                    "gcs": np.asarray(row["gcs"], dtype=np.float32),
                    "gcs_known": np.asarray(row["gcs_known"], dtype=bool),
                    "centres": np.asarray(row["centre_positions"], dtype=np.float32).reshape(-1, 3),
                    "centre_gcs": np.asarray(row["centre_gcs"], dtype=np.float32),
                    "centre_gcs_known": np.asarray(row["centre_gcs_known"], dtype=bool),
                    "approach": np.stack(
                        [np.asarray(row["approach_centre"]), np.asarray(row["approach_class"])], axis=1
                    ) if row["approach_centre"] else np.zeros((0, 2), dtype=np.int64),
                    "approach_binary": np.asarray(row["approach_binary"], dtype=np.uint8),
                    "approach_known": np.asarray(row["approach_known"], dtype=bool),
                    "grasp": np.stack(
                        [np.asarray(row[k]) for k in ("grasp_centre", "grasp_class", "grasp_angle", "grasp_depth")],
                        axis=1,
                    ) if row["grasp_centre"] else np.zeros((0, 4), dtype=np.int64),
                    "grasp_igs": np.asarray(row["grasp_igs"], dtype=np.uint8),
                    "grasp_known": np.asarray(row["grasp_known"], dtype=bool),
                }


def batches(out, split=None, batch=4):
    """Fixed-size batches of clouds, padded to the largest cloud in the batch."""
    buf = []
    for c in clouds(out, split):
        buf.append(c)
        if len(buf) == batch:
            yield collate(buf)
            buf = []
    if buf:
        yield collate(buf)


def collate(items):
    n = max(len(c["gcs"]) for c in items)
    b = len(items)
    out = {
        "points": np.zeros((b, n, 3), np.float32),
        "normals": np.zeros((b, n, 3), np.float32),
        "gcs": np.zeros((b, n), np.float32),
        "mask": np.zeros((b, n), bool),
        # Where the dense GCS target is known (mask the loss elsewhere); padding is False.
        "gcs_known": np.zeros((b, n), bool),
    }
    for i, c in enumerate(items):
        k = len(c["gcs"])
        out["points"][i, :k] = c["points"]
        out["normals"][i, :k] = c["normals"]
        out["gcs"][i, :k] = c["gcs"]
        out["mask"][i, :k] = True
        out["gcs_known"][i, :k] = c["gcs_known"]
    for key in ("scene_id", "cloud_id", "kind", "split", "centres", "centre_gcs", "centre_gcs_known",
                "approach", "approach_binary", "approach_known", "grasp", "grasp_igs", "grasp_known"):
        out[key] = [c[key] for c in items]
    return out


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("out")
    ap.add_argument("--split")
    ap.add_argument("--batch", type=int, default=4)
    a = ap.parse_args()
    seen = 0
    for bt in batches(a.out, a.split, a.batch):
        seen += len(bt["scene_id"])
        assert np.all(np.abs(np.linalg.norm(bt["normals"][bt["mask"]], axis=1) - 1) < 1e-3)
        assert np.all((bt["gcs"] >= 0) & (bt["gcs"] <= 1))
        print(
            f"batch of {len(bt['scene_id'])}: points {bt['points'].shape}, "
            f"{sum(len(g) for g in bt['grasp_igs'])} grasp targets "
            f"({sum(int(g.sum()) for g in bt['grasp_igs'])} positive)"
        )
    print(f"{seen} clouds")


if __name__ == "__main__":
    main()
