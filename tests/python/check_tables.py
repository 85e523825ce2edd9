"""Independent check of a graspforge store with pyarrow and DuckDB.

usage: check_tables.py STORE SCHEMAS_JSON

For every table in the commit log: each committed file must read with pyarrow with exactly
the documented schema (column names, types, nullability) and the committed row count;
DuckDB must read the union of a table's files with the same total; and a few cross-table
facts must hold (every mesh's vertex list is 3 x objects.vertices long, and so on).
Exits non-zero on the first failure.
"""
import glob
import json
import os
import sys

import duckdb
import pyarrow as pa
import pyarrow.parquet as pq

SCALARS = {
    "string": pa.string(), "bool": pa.bool_(), "uint8": pa.uint8(), "uint32": pa.uint32(),
    "uint64": pa.uint64(), "int32": pa.int32(), "int64": pa.int64(), "float32": pa.float32(),
    "float64": pa.float64(),
}


def arrow_type(t):
    if t.startswith("list<") and t.endswith(">"):
        return pa.list_(pa.field("item", arrow_type(t[5:-1]), nullable=False))
    if t.endswith("]"):
        inner, n = t[:-1].split("[")
        return pa.list_(pa.field("item", arrow_type(inner), nullable=False), int(n))
    return SCALARS[t]


def main(store, schemas_path):
    documented = {t["name"]: t for t in json.load(open(schemas_path))}
    files = {}
    for entry_path in sorted(glob.glob(os.path.join(store, "_log", "*.json"))):
        entry = json.load(open(entry_path))
        for f in entry["files"]:
            files.setdefault(f["table"], []).append(f)
    assert files, "the store has no committed files"
    for table, fs in sorted(files.items()):
        doc = documented[table]
        want = pa.schema([pa.field(c["name"], arrow_type(c["type"]), nullable=c["nullable"]) for c in doc["fields"]])
        total = 0
        for f in fs:
            path = os.path.join(store, f["path"])
            t = pq.read_table(path)
            got = pa.schema([pa.field(x.name, x.type, nullable=x.nullable) for x in t.schema])
            if not got.equals(want):
                sys.exit(f"{path}: schema differs from the documented one\n got  {got}\n want {want}")
            if t.num_rows != f["rows"]:
                sys.exit(f"{path}: {t.num_rows} rows, the commit says {f['rows']}")
            meta = pq.read_metadata(path).metadata
            if meta[b"graspforge.table"].decode() != table or int(meta[b"graspforge.schema_version"]) != doc["version"]:
                sys.exit(f"{path}: footer metadata names {meta[b'graspforge.table']} v{meta[b'graspforge.schema_version']}")
            total += t.num_rows
        paths = [os.path.join(store, f["path"]) for f in fs]
        n = duckdb.sql(f"select count(*) from read_parquet({paths!r})").fetchall()[0][0]
        if n != total:
            sys.exit(f"table {table}: DuckDB counts {n} rows, pyarrow {total}")
        print(f"table {table}: {len(fs)} files, {total} rows, schema v{doc['version']} ok")

    obj = [os.path.join(store, f["path"]) for f in files["objects"]]
    mesh = [os.path.join(store, f["path"]) for f in files["object_meshes"]]
    hull = [os.path.join(store, f["path"]) for f in files["object_hulls"]]
    bad = duckdb.sql(f"""
        select o.object_id from read_parquet({obj!r}) o join read_parquet({mesh!r}) m using (object_id)
        where len(m.vertices) != 3 * o.vertices or len(m.triangles) != 3 * o.triangles
           or list_max(m.triangles) >= o.vertices or len(o.inertia) != 9 or o.mass <= 0
    """).fetchall()
    if bad:
        sys.exit(f"objects and object_meshes disagree for {bad}")
    bad = duckdb.sql(f"""
        select o.object_id, o.hull_count, count(h.part) from read_parquet({obj!r}) o
        left join read_parquet({hull!r}) h using (object_id) group by all having count(h.part) != o.hull_count
    """).fetchall()
    if bad:
        sys.exit(f"hull counts disagree: {bad}")
    print("cross-table checks ok")


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2])
