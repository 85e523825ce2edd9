"""Are two stores' tables the same rows, by value? For a refactor that must change no label.

    .venv/bin/python scripts/compare-rows.py STORE_A STORE_B [STAGE/TABLE ...]

Default tables: centres/centres, clouds/clouds, collision/collisions, simulate/simulations and
scores/grasp_scores, plus every other table both stores hold with `--all`. Each is read at
each shard's latest commit (a store holding several dataset versions is read at its newest)
and compared as a multiset of rows with DuckDB (EXCEPT ALL both ways), over the columns both
sides have: a column only one side has is named, not compared. Float columns compare exactly,
bit for bit as DuckDB reads them. Exit status 1 if any compared table differs.
"""
import os
import sys

import duckdb

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "tests", "python"))
from check_scores import tables  # noqa: E402  (each shard's latest commit)

DEFAULT = [
    ("centres", "centres"),
    ("clouds", "clouds"),
    ("collision", "collisions"),
    ("simulate", "simulations"),
    ("scores", "grasp_scores"),
]


def compare(con, fa, fb, stage, table):
    pa, pb = fa.get((stage, table), []), fb.get((stage, table), [])
    if not pa or not pb:
        side = "A" if not pa else "B"
        return False, f"{stage}/{table}: missing in store {side}"
    read = lambda p: f"read_parquet({sorted(p)!r}, union_by_name = true)"
    cols = lambda p: [r[0] for r in con.execute(f"DESCRIBE SELECT * FROM {read(p)}").fetchall()]
    ca, cb = cols(pa), cols(pb)
    common = [c for c in ca if c in cb]
    only = [f"A only: {c}" for c in ca if c not in cb] + [f"B only: {c}" for c in cb if c not in ca]
    sel = ", ".join(f'"{c}"' for c in common)
    na = con.execute(f"SELECT count(*) FROM {read(pa)}").fetchone()[0]
    nb = con.execute(f"SELECT count(*) FROM {read(pb)}").fetchone()[0]
    a_not_b = con.execute(f"SELECT count(*) FROM (SELECT {sel} FROM {read(pa)} EXCEPT ALL SELECT {sel} FROM {read(pb)})").fetchone()[0]
    b_not_a = con.execute(f"SELECT count(*) FROM (SELECT {sel} FROM {read(pb)} EXCEPT ALL SELECT {sel} FROM {read(pa)})").fetchone()[0]
    same = a_not_b == 0 and b_not_a == 0 and na == nb
    line = (f"{stage}/{table}: {na} rows in A, {nb} in B, over {len(common)} columns: "
            + ("identical" if same else f"{a_not_b} rows only in A, {b_not_a} only in B"))
    if only:
        line += " (" + ", ".join(only) + ")"
    return same, line


def main(argv):
    flags = [a for a in argv if a.startswith("--")]
    args = [a for a in argv if not a.startswith("--")]
    if len(args) < 2:
        sys.exit(__doc__)
    a, b, wanted = args[0], args[1], args[2:]
    fa, fb = tables(a), tables(b)
    if wanted:
        pairs = [tuple(w.split("/", 1)) for w in wanted]
    elif "--all" in flags:
        pairs = sorted(set(fa) & set(fb))
        for t in sorted(set(fa) ^ set(fb)):
            print(f"{t[0]}/{t[1]}: only in store {'A' if t in fa else 'B'}")
    else:
        pairs = DEFAULT
    con = duckdb.connect()
    ok = True
    for stage, table in pairs:
        same, line = compare(con, fa, fb, stage, table)
        ok &= same
        print(line)
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
