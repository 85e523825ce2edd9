"""The training targets of a store in a few numbers, for comparing dataset versions:
centres with GCS 0, mean GCS (raw and normalised), and null targets per table.

    .venv/bin/python scripts/score-summary.py STORE [STORE ...]
"""
import os
import sys

import duckdb

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "tests", "python"))
from check_scores import tables  # noqa: E402  (each shard's latest commit)


def summary(store):
    files = tables(store)
    con = duckdb.connect()
    rp = lambda t: f"read_parquet({files[('scores', t)]!r}, union_by_name = true)"
    c = con.execute(f"""SELECT count(*), count(*) FILTER (gcs = 0), avg(gcs), avg(gcs_normalised),
                        count(*) FILTER (gcs IS NULL), count(*) FILTER (gcs_normalised IS NULL)
                        FROM {rp('centre_scores')}""").fetchone()
    g = con.execute(f"SELECT count(*), count(*) FILTER (igs IS NULL), count(*) FILTER (igs = 0) FROM {rp('grasp_scores')}").fetchone()
    a = con.execute(f"SELECT count(*), count(*) FILTER (ads_normalised IS NULL) FROM {rp('approach_scores')}").fetchone()
    if files[("scores", "direction_scores")]:
        d = con.execute(f"SELECT count(*), count(*) FILTER (ads_released_normalised IS NULL) FROM {rp('direction_scores')}").fetchone()
    else:
        d = con.execute(f"SELECT count(*), count(*) FILTER (ads_released_normalised IS NULL) FROM {rp('approach_scores')}").fetchone()
    print(f"{store}:")
    print(f"  centres {c[0]}: GCS 0 at {c[1]}, mean GCS {c[2]:.3f}, mean normalised GCS {c[3]:.3f}, "
          f"GCS null {c[4]}, normalised GCS null {c[5]}")
    print(f"  grasps {g[0]}: IGS null {g[1]}, IGS 0 {g[2]}")
    print(f"  paper ADS rows {a[0]}: normalised null {a[1]}; released ADS rows {d[0]}: normalised null {d[1]}")


for s in sys.argv[1:]:
    summary(s)
