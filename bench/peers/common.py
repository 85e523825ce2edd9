"""Shared by the peer benchmarks: read the inputs `peer_bench` wrote, time a call."""
import argparse
import json
import os
import time

import numpy as np


def inputs(d):
    """The manifest and a loader for its arrays (raw little-endian, `inputs.json`)."""
    meta = json.load(open(os.path.join(d, "inputs.json")))

    def arr(name):
        a = meta["arrays"][name]
        return np.fromfile(os.path.join(d, a["file"]), dtype=a["dtype"]).reshape(a["shape"])

    return meta, arr


# The least time one repetition runs its call for, s (peer_bench's MIN_REP_SECS).
MIN_REP_SECS = 0.25


def median_secs(reps, f):
    """The median over `reps` repetitions of the time of one call of `f()` in seconds, as
    peer_bench times ours: each repetition calls `f` until MIN_REP_SECS have passed."""
    t = []
    for _ in range(reps):
        s = time.perf_counter()
        calls = 0
        while calls == 0 or time.perf_counter() - s < MIN_REP_SECS:
            f()
            calls += 1
        t.append((time.perf_counter() - s) / calls)
    t.sort()
    return t[len(t) // 2]


def args(reps):
    """The peer's arguments (DIR, --reps), then the manifest and the array loader of DIR."""
    ap = argparse.ArgumentParser()
    ap.add_argument("dir")
    ap.add_argument("--reps", type=int, default=reps)
    a = ap.parse_args()
    return (a,) + inputs(a.dir)
