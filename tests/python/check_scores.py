"""Recompute a store's training targets from its labels with DuckDB, independently of the Rust
code, and compare them with the stored `scores` tables value by value.

    python check_scores.py STORE

The definitions are those of docs/reference.md ("Scores"): IGS is 0 after a collision failure,
the simulation score after a trial, and null otherwise; a group's sum is
S + U·p_sim + X·p_pass·p_sim over its centre's rates; the paper ADS is dense over the scene's
centres (an absent class counts 0); the released ADS is per (centre, direction). Every
comparison is exact (IS NOT DISTINCT FROM on doubles): the same IEEE operations in the same
order give the same bits. (The one sum whose order DuckDB does not fix, of failed candidates'
collision quality, is exact in any order because a quality is checks passed / 4.)
"""
import collections
import glob
import json
import os
import sys

import duckdb

KEY = ["scene_id", "instance_id", "centre_id", "direction_index", "angle_index", "depth_index"]


def tables(store):
    """(stage, table) → the files of each shard's latest commit: a store that holds several
    versions of a dataset (a rerun with other parameters) is read at its newest."""
    latest = {}
    for entry in sorted(glob.glob(os.path.join(store, "_log", "*.json"))):
        e = json.load(open(entry))
        latest[(e["stage"], e["shard_id"])] = e
    files = collections.defaultdict(list)
    for e in latest.values():
        for f in e["files"]:
            files[(e["stage"], f["table"])].append(os.path.join(store, f["path"]))
    return files


def main(store):
    files = tables(store)
    recipe = json.load(open(os.path.join(store, "_meta", "recipe.json")))
    p = recipe["stages"]["scores"]
    label, w, threshold = p["label"], float(p["success_weight"]), float(p["binary_threshold"])
    con = duckdb.connect()

    def view(name, stage, table):
        paths = files[(stage, table)]
        assert paths, f"no committed {stage}/{table}"
        con.execute(f"CREATE VIEW {name} AS SELECT * FROM read_parquet({paths!r})")

    view("centres", "centres", "centres")
    view("cand", "candidates", "candidates")
    view("coll", "collision", "collisions")
    view("sims", "simulate", "simulations")
    view("centre_scores", "scores", "centre_scores")
    view("approach_scores", "scores", "approach_scores")
    view("direction_scores", "scores", "direction_scores")
    view("grasp_scores", "scores", "grasp_scores")
    keys = ", ".join(KEY)
    con.execute(f"""
        CREATE TABLE g AS
        SELECT c.scene_id, c.instance_id, c.centre_id, c.direction_index, c.angle_index,
               c.depth_index, c.approach_class AS class, k.pass, k.quality,
               CASE WHEN k.pass THEN s.{label}_score END AS sim
        FROM cand c
        JOIN coll k USING ({keys})
        LEFT JOIN sims s USING ({keys})
    """)
    n = con.execute("SELECT count(*) FROM g").fetchone()[0]
    assert n == con.execute("SELECT count(*) FROM cand").fetchone()[0], "a candidate without a collision row"

    # IGS, and no zero without a trial or a collision failure behind it.
    bad = con.execute(f"""
        SELECT count(*) FROM g JOIN grasp_scores gs USING ({keys})
        WHERE gs.igs IS DISTINCT FROM
              (CASE WHEN g.pass = false THEN 0 WHEN g.pass AND g.sim IS NOT NULL THEN g.sim END)
           OR gs.collision_quality IS DISTINCT FROM g.quality
    """).fetchone()[0]
    assert bad == 0, f"{bad} IGS values differ from the labels"
    zero_unfounded = con.execute(f"""
        SELECT count(*) FROM grasp_scores gs JOIN g USING ({keys})
        WHERE gs.igs = 0 AND NOT (g.pass = false OR (g.pass AND g.sim = 0))
    """).fetchone()[0]
    assert zero_unfounded == 0, f"{zero_unfounded} IGS are 0 with no trial or collision failure"

    tally = """
        count(*) AS candidates,
        count(pass) AS checked,
        count(*) FILTER (WHERE pass) AS passed,
        count(*) FILTER (WHERE pass AND sim IS NOT NULL) AS simulated,
        count(*) FILTER (WHERE pass AND sim = 1) AS successes,
        sum(CASE WHEN pass = false THEN quality::DOUBLE ELSE 0 END) AS failed_quality
    """
    # Every centre of the scene, those the line of sight left without candidates included.
    centre_tally = tally.replace("count(*) AS candidates", "count(g.class) AS candidates")
    con.execute(f"""
        CREATE TABLE centre_t AS SELECT c.scene_id, c.instance_id, c.centre_id, {centre_tally}
        FROM centres c LEFT JOIN g USING (scene_id, instance_id, centre_id) GROUP BY ALL
    """)
    con.execute("""
        CREATE TABLE rates AS SELECT scene_id, instance_id, centre_id,
            CASE WHEN simulated > 0 THEN successes::DOUBLE / simulated::DOUBLE END AS p_sim,
            CASE WHEN checked > 0 THEN passed::DOUBLE / checked::DOUBLE END AS p_pass,
            CASE WHEN checked - passed > 0 THEN failed_quality / (checked - passed)::DOUBLE END AS q_fail
        FROM centre_t
    """)
    # S + U·p_sim + X·p_pass·p_sim, null where a needed rate is not known.
    est = """
        CASE WHEN (t.passed - t.simulated > 0 AND r.p_sim IS NULL)
               OR (t.candidates - t.checked > 0
                   AND (r.p_pass IS NULL OR (r.p_pass > 0 AND r.p_sim IS NULL)))
             THEN NULL
             ELSE t.successes::DOUBLE
                  + (CASE WHEN t.passed - t.simulated > 0
                          THEN (t.passed - t.simulated)::DOUBLE * r.p_sim ELSE 0 END)
                  + (CASE WHEN t.candidates - t.checked > 0 AND r.p_pass > 0
                          THEN (t.candidates - t.checked)::DOUBLE * r.p_pass * r.p_sim ELSE 0 END)
        END
    """
    passed_term = f"(r.p_sim * {w!r}::DOUBLE + (1.0 - r.p_sim))"
    released = f"""
        CASE WHEN (t.passed - t.simulated > 0 AND r.p_sim IS NULL)
               OR (t.candidates - t.checked > 0
                   AND (r.p_pass IS NULL
                        OR (r.p_pass > 0 AND r.p_sim IS NULL)
                        OR (r.p_pass < 1 AND r.q_fail IS NULL)))
             THEN NULL
             ELSE t.successes::DOUBLE * {w!r}::DOUBLE + (t.simulated - t.successes)::DOUBLE
                  + t.failed_quality
                  + (CASE WHEN t.passed - t.simulated > 0
                          THEN (t.passed - t.simulated)::DOUBLE * {passed_term} ELSE 0 END)
                  + (CASE WHEN t.candidates - t.checked > 0
                          THEN (t.candidates - t.checked)::DOUBLE
                               * ((CASE WHEN r.p_pass > 0 THEN r.p_pass * {passed_term} ELSE 0 END)
                                  + (CASE WHEN r.p_pass < 1 THEN (1.0 - r.p_pass) * r.q_fail ELSE 0 END))
                          ELSE 0 END)
        END
    """
    norm = "CASE WHEN hi > lo THEN (x - lo) / (hi - lo) END"
    centre = "scene_id, instance_id, centre_id"
    tcols = "candidates, checked, passed, simulated, successes"

    # GCS per centre, normalised over the scene's known values.
    con.execute(f"""
        CREATE TABLE gcs AS
        WITH e AS (SELECT t.*, {est} AS x FROM centre_t t JOIN rates r USING ({centre})),
        s AS (SELECT scene_id, min(x) AS lo, max(x) AS hi, count(x) AS known FROM e GROUP BY scene_id)
        SELECT e.{centre.replace(', ', ', e.')}, {tcols}, x AS gcs,
               {norm} AS gcs_normalised, (known > 0 AND hi = lo) AS gcs_range_zero
        FROM e JOIN s USING (scene_id)
    """)
    # Paper ADS per (centre, class), dense over the scene's centres.
    con.execute(f"""
        CREATE TABLE ads AS
        WITH t AS (SELECT {centre}, class, {tally} FROM g GROUP BY ALL),
        e AS (SELECT t.*, {est} AS x FROM t JOIN rates r USING ({centre})),
        k AS (SELECT scene_id, count(*) AS centres FROM centre_t GROUP BY scene_id),
        v AS (SELECT scene_id, class, count(*) AS present, min(x) AS lo0, max(x) AS hi0
              FROM e GROUP BY scene_id, class),
        b AS (SELECT v.*, CASE WHEN lo0 IS NULL THEN 0.0
                               WHEN present < centres THEN least(lo0, 0.0) ELSE lo0 END AS lo,
                          CASE WHEN hi0 IS NULL THEN 0.0
                               WHEN present < centres THEN greatest(hi0, 0.0) ELSE hi0 END AS hi
              FROM v JOIN k USING (scene_id))
        SELECT e.{centre.replace(', ', ', e.')}, e.class AS approach_class, {tcols},
               x AS ads,
               CASE WHEN lo = 0 AND hi = 0 AND x IS NOT NULL THEN 0.0 ELSE {norm} END AS ads_normalised
        FROM e JOIN b USING (scene_id, class)
    """)
    # Released ADS per (centre, direction), normalised over the centre's directions.
    con.execute(f"""
        CREATE TABLE rel AS
        WITH t AS (SELECT {centre}, direction_index, any_value(class) AS approach_class,
                          count(DISTINCT class) AS classes, {tally} FROM g GROUP BY ALL),
        e AS (SELECT t.*, {released} AS x FROM t JOIN rates r USING ({centre})),
        c AS (SELECT {centre}, min(x) AS lo, max(x) AS hi FROM e GROUP BY ALL)
        SELECT e.{centre.replace(', ', ', e.')}, direction_index, approach_class, classes, {tcols},
               x AS ads_released, {norm} AS ads_released_normalised,
               ({norm}) > {threshold!r}::DOUBLE AS ads_binary
        FROM e JOIN c USING ({centre})
    """)
    assert con.execute("SELECT max(classes) FROM rel").fetchone()[0] == 1

    def same(ours, stored, key, cols):
        cond = " OR ".join(f"a.{c} IS DISTINCT FROM b.{c}" for c in cols)
        on = " AND ".join(f"a.{k} = b.{k}" for k in key)
        na, nb = (con.execute(f"SELECT count(*) FROM {t}").fetchone()[0] for t in (ours, stored))
        assert na == nb, f"{stored}: {nb} rows stored, {na} recomputed"
        rows = con.execute(f"SELECT a.*, b.* FROM {ours} a JOIN {stored} b ON {on} WHERE {cond} LIMIT 5").fetchall()
        joined = con.execute(f"SELECT count(*) FROM {ours} a JOIN {stored} b ON {on}").fetchone()[0]
        assert joined == na, f"{stored}: only {joined} of {na} rows join on {key}"
        assert not rows, f"{stored} differs from the recomputation, e.g. {rows}"
        return na

    counts = ["candidates", "checked", "passed", "simulated", "successes"]
    c = same("gcs", "centre_scores", centre.split(", "),
             counts + ["gcs", "gcs_normalised", "gcs_range_zero"])
    a = same("ads", "approach_scores", centre.split(", ") + ["approach_class"],
             counts + ["ads", "ads_normalised"])
    d = same("rel", "direction_scores", centre.split(", ") + ["direction_index"],
             counts + ["approach_class", "ads_released", "ads_released_normalised", "ads_binary"])
    nulls = con.execute("SELECT count(*) FILTER (gcs IS NULL), count(*) FILTER (gcs IS NOT NULL AND (passed > simulated OR candidates > checked)) FROM centre_scores").fetchone()
    print(f"DuckDB recomputed {c} centre, {a} approach and {d} direction scores and {n} IGS exactly; "
          f"{nulls[0]} centres have an unknown GCS, {nulls[1]} an estimated one")


if __name__ == "__main__":
    main(*sys.argv[1:])
