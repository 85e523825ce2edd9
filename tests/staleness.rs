//! Cache keys at work: what a change makes stale, and what `status` says about it.

mod common;
use common::*;

fn stage0(v: &serde_json::Value) -> &serde_json::Value {
    &v["stages"][0]
}

/// A parameter shared by every shard makes every shard stale, with the parameter named; a
/// larger set adds missing shards and leaves the rest committed.
#[test]
fn parameter_changes_make_exactly_the_affected_shards_stale() {
    let dir = tempfile::tempdir().unwrap();
    let recipe = builtin_recipe(dir.path(), 6);
    let r = recipe.to_str().unwrap();
    assert_eq!(
        code(&gf(dir.path(), &["run", r, "--store", "s", "--quiet"])),
        0
    );

    let st = json(&gf(dir.path(), &["status", "--store", "s", "--json"]));
    assert_eq!(stage0(&st)["committed"], 6);
    assert_eq!(stage0(&st)["stale"], 0);

    let st = json(&gf(
        dir.path(),
        &[
            "status",
            r,
            "--store",
            "s",
            "--set",
            "objects.density=100",
            "--json",
        ],
    ));
    assert_eq!(stage0(&st)["stale"], 6);
    assert_eq!(stage0(&st)["committed"], 0);
    for s in stage0(&st)["stale_shards"].as_array().unwrap() {
        let reasons = s["reasons"].to_string();
        assert!(
            reasons.contains("parameter changed: objects.density: 50.0 → 100.0"),
            "{reasons}"
        );
    }
    // The text form says the same.
    let o = gf(
        dir.path(),
        &["status", r, "--store", "s", "--set", "objects.density=100"],
    );
    assert!(
        text(&o).contains("stale objects/builtin/box-000: parameter changed: objects.density"),
        "{}",
        text(&o)
    );

    // More objects: the first six stay committed, two are missing, none stale.
    let st = json(&gf(
        dir.path(),
        &[
            "status",
            r,
            "--store",
            "s",
            "--set",
            "objects.builtin_count=8",
            "--json",
        ],
    ));
    assert_eq!(
        (
            stage0(&st)["committed"].as_u64(),
            stage0(&st)["missing"].as_u64()
        ),
        (Some(6), Some(2))
    );
    assert_eq!(stage0(&st)["stale"], 0);

    // A new seed changes every builtin shape: all stale, and the seed is named.
    let st = json(&gf(
        dir.path(),
        &["status", r, "--store", "s", "--set", "seed=12", "--json"],
    ));
    assert_eq!(stage0(&st)["stale"], 6);
    assert!(
        stage0(&st)["stale_shards"][0]["reasons"]
            .to_string()
            .contains("seed changed (11 → 12)")
    );

    // Running the change rebuilds them; status of the recorded recipe is clean again and the
    // old versions count as neither stale nor orphaned.
    let o = gf(
        dir.path(),
        &[
            "run",
            r,
            "--store",
            "s",
            "--set",
            "objects.density=100",
            "--quiet",
            "--json",
        ],
    );
    assert_eq!(stage0(&json(&o))["built"], 6);
    let st = json(&gf(dir.path(), &["status", "--store", "s", "--json"]));
    assert_eq!(
        (
            stage0(&st)["committed"].as_u64(),
            stage0(&st)["stale"].as_u64()
        ),
        (Some(6), Some(0))
    );
}

/// Adding one mesh to a folder set processes only that mesh; editing one object's metadata
/// makes only that object stale ("input changed").
#[test]
fn folder_sets_rebuild_only_what_changed() {
    let dir = tempfile::tempdir().unwrap();
    let meshes = dir.path().join("meshes");
    std::fs::create_dir(&meshes).unwrap();
    for (i, name) in ["a.stl", "b.stl", "c.stl"].iter().enumerate() {
        let h = 0.01 + 0.005 * i as f64;
        std::fs::write(meshes.join(name), box_stl([h, 0.02, 0.03], [0.1, 0.0, 0.0])).unwrap();
    }
    let recipe = folder_recipe(dir.path(), &meshes);
    let r = recipe.to_str().unwrap();
    let o = gf(dir.path(), &["run", r, "--store", "s", "--quiet", "--json"]);
    assert_eq!(stage0(&json(&o))["built"], 3, "{}", text(&o));

    std::fs::write(meshes.join("d.stl"), box_stl([0.02, 0.02, 0.02], [0.0; 3])).unwrap();
    let st = json(&gf(dir.path(), &["status", r, "--store", "s", "--json"]));
    assert_eq!(
        (
            stage0(&st)["committed"].as_u64(),
            stage0(&st)["missing"].as_u64()
        ),
        (Some(3), Some(1))
    );
    let o = gf(dir.path(), &["run", r, "--store", "s", "--quiet", "--json"]);
    let rep = json(&o);
    assert_eq!(
        (
            stage0(&rep)["cached"].as_u64(),
            stage0(&rep)["built"].as_u64()
        ),
        (Some(3), Some(1)),
        "{rep}"
    );

    std::fs::write(meshes.join("objects.toml"), "[objects.b]\ndensity = 10.0\n").unwrap();
    let st = json(&gf(dir.path(), &["status", r, "--store", "s", "--json"]));
    assert_eq!(stage0(&st)["stale"], 1);
    assert_eq!(stage0(&st)["committed"], 3);
    let stale = &stage0(&st)["stale_shards"][0];
    assert_eq!(stale["shard_id"], "b");
    assert!(
        stale["reasons"].to_string().contains("input changed"),
        "{stale}"
    );

    // Removing a mesh leaves its shard orphaned (kept for diffs), not stale.
    std::fs::remove_file(meshes.join("a.stl")).unwrap();
    let st = json(&gf(dir.path(), &["status", r, "--store", "s", "--json"]));
    assert_eq!(stage0(&st)["orphaned"], 1);
    assert_eq!(stage0(&st)["planned"], 3);
}

/// Tags record every committed shard key; a tag is create-only unless forced.
#[test]
fn tags_record_versions() {
    let dir = tempfile::tempdir().unwrap();
    let recipe = builtin_recipe(dir.path(), 3);
    let r = recipe.to_str().unwrap();
    assert_eq!(
        code(&gf(dir.path(), &["run", r, "--store", "s", "--quiet"])),
        0
    );
    let o = gf(dir.path(), &["tag", "v1", "--store", "s", "--json"]);
    assert_eq!(code(&o), 0, "{}", text(&o));
    let t = json(&o);
    assert_eq!(t["complete"], true);
    assert_eq!(t["stages"]["objects"].as_array().unwrap().len(), 3);
    let c = commits(&dir.path().join("s"));
    for s in t["stages"]["objects"].as_array().unwrap() {
        assert!(c.iter().any(|x| x.2 == s["key"].as_str().unwrap()));
    }
    // Tagging the same dataset again is idempotent: the tag stays as it was.
    let tag_file = || std::fs::read(dir.path().join("s/_tags/v1.json")).unwrap();
    let before = tag_file();
    let o = gf(dir.path(), &["tag", "v1", "--store", "s", "--json"]);
    assert_eq!(code(&o), 0, "{}", text(&o));
    assert_eq!(json(&o)["created_unix"], t["created_unix"]);
    assert_eq!(tag_file(), before);
    // Once the dataset has changed, the tag is not moved without --force.
    let recipe = builtin_recipe(dir.path(), 4);
    let r = recipe.to_str().unwrap();
    assert_eq!(
        code(&gf(dir.path(), &["run", r, "--store", "s", "--quiet"])),
        0
    );
    let o = gf(dir.path(), &["tag", "v1", "--store", "s"]);
    assert_eq!(code(&o), 2, "{}", text(&o));
    assert!(text(&o).contains("already exists"), "{}", text(&o));
    assert_eq!(tag_file(), before);
    assert_eq!(
        code(&gf(dir.path(), &["tag", "v1", "--store", "s", "--force"])),
        0
    );
    assert_eq!(
        code(&gf(dir.path(), &["tag", "bad/name", "--store", "s"])),
        2
    );
    let o = gf(dir.path(), &["tag", "--list", "--store", "s"]);
    assert!(text(&o).contains("v1\t4 shards\tcomplete"), "{}", text(&o));
}

/// A larger `scenes.count` adds scenes and keeps the ones already built: a scene is drawn from
/// its own seed, so the count is not in its key. (Before, raising the count rebuilt every
/// scene and everything downstream of it, with the same contents.)
#[test]
fn more_scenes_keep_the_scenes_already_built() {
    let dir = tempfile::tempdir().unwrap();
    let recipe = write(
        dir.path(),
        "scenes.toml",
        "seed = 11\n[stages.objects]\nsource = \"builtin\"\nbuiltin_count = 4\n\
         [stages.scenes]\ncount = 2\nmin_objects = 2\nmax_objects = 3\n",
    );
    let r = recipe.to_str().unwrap();
    let o = gf(
        dir.path(),
        &["run", r, "--store", "s", "--until", "scenes", "--quiet"],
    );
    assert_eq!(code(&o), 0, "{}", text(&o));
    let st = json(&gf(
        dir.path(),
        &[
            "status",
            r,
            "--store",
            "s",
            "--set",
            "scenes.count=3",
            "--json",
        ],
    ));
    let s = stage_status(&st, "scenes");
    assert_eq!(
        (
            s["committed"].as_u64(),
            s["missing"].as_u64(),
            s["stale"].as_u64()
        ),
        (Some(2), Some(1), Some(0)),
        "{s}"
    );
    // Running it builds the one new scene only.
    let o = gf(
        dir.path(),
        &[
            "run",
            r,
            "--store",
            "s",
            "--until",
            "scenes",
            "--set",
            "scenes.count=3",
            "--quiet",
            "--json",
        ],
    );
    assert_eq!(code(&o), 0, "{}", text(&o));
    assert_eq!(stage_status(&json(&o), "scenes")["built"], 1);
}
