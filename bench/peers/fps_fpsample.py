"""Farthest point sampling in fpsample on peer_bench's 100k points: the exact
`fps_sampling` (1,024 picks from point 0, timed, and checked to pick the same points as
ours) and the approximate `bucket_fps_kdline_sampling` (timed, with its coverage radius:
the largest distance from any point to its nearest pick, against the exact method's).

    python bench/peers/fps_fpsample.py DIR [--reps 5]
"""
import json

import fpsample
import numpy as np

from common import args, median_secs


def coverage(points, picks):
    """The largest distance from a point to its nearest pick."""
    best = np.full(len(points), np.inf, dtype=np.float64)
    p = points.astype(np.float64)
    for i in picks:
        best = np.minimum(best, np.sum((p - p[i]) ** 2, axis=1))
    return float(np.sqrt(best.max()))


def main():
    a, meta, arr = args(5)
    pts = np.ascontiguousarray(arr("fps_points"))
    k = meta["fps_k"]
    exact = fpsample.fps_sampling(pts, k, start_idx=0)
    ours = arr("fps_ours")
    sec = median_secs(a.reps, lambda: fpsample.fps_sampling(pts, k, start_idx=0))
    kd = fpsample.bucket_fps_kdline_sampling(pts, k, h=7, start_idx=0)
    sec_kd = median_secs(a.reps, lambda: fpsample.bucket_fps_kdline_sampling(pts, k, h=7, start_idx=0))
    print(json.dumps({
        "peer": "fpsample " + getattr(fpsample, "__version__", "0.3.3"),
        "fps_exact": {"k": k, "ms": sec * 1e3,
                      "same_picks_as_ours": int(len(set(exact.tolist()) & set(ours.tolist()))),
                      "coverage": coverage(pts, exact), "coverage_ours": coverage(pts, ours)},
        "fps_kdline": {"k": k, "ms": sec_kd * 1e3, "coverage": coverage(pts, kd)},
    }))


if __name__ == "__main__":
    main()
