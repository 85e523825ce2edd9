//! `splits` before `scenes`: held-out objects never appear in a train or val scene, novel test
//! scenes hold only novel objects, and growing the object set moves no object between seen and
//! novel.

mod common;
use std::collections::{BTreeMap, BTreeSet};

use arrow_array::cast::AsArray;
use common::*;

fn recipe(count: usize) -> String {
    format!(
        "seed = 21\n[stages.objects]\nbuiltin_count = {count}\n\
         [stages.splits]\ntrain = 0.5\nval = 0.2\nnovel_objects = 0.3\nnovel_test = 0.5\n\
         [stages.scenes]\ncount = 16\nmin_objects = 2\nmax_objects = 4\n"
    )
}

/// (object → novel, scene → (split, tag), scene → objects)
type Split = (
    BTreeMap<String, bool>,
    BTreeMap<String, (String, String)>,
    BTreeMap<String, BTreeSet<String>>,
);

fn run(dir: &std::path::Path, count: usize, store: &str) -> Split {
    let r = write(dir, &format!("r{count}.toml"), &recipe(count));
    let o = gf(
        dir,
        &["run", r.to_str().unwrap(), "--store", store, "--quiet"],
    );
    assert_eq!(code(&o), 0, "{}", text(&o));
    let s = dir.join(store);
    let mut novel = BTreeMap::new();
    for b in read_batches(&s, "splits", "object_splits") {
        let (id, n) = (
            b.column(0).as_string::<i32>().clone(),
            b.column(1).as_boolean().clone(),
        );
        for i in 0..b.num_rows() {
            novel.insert(id.value(i).to_string(), n.value(i));
        }
    }
    let mut split = BTreeMap::new();
    for b in read_batches(&s, "scenes", "scenes") {
        let c = |k: &str| b.column_by_name(k).unwrap().as_string::<i32>().clone();
        let (id, sp, tag) = (c("scene_id"), c("split"), c("tag"));
        for i in 0..b.num_rows() {
            split.insert(
                id.value(i).to_string(),
                (sp.value(i).to_string(), tag.value(i).to_string()),
            );
        }
    }
    let mut objects: BTreeMap<String, BTreeSet<String>> = BTreeMap::new();
    for b in read_batches(&s, "scenes", "scene_objects") {
        let (scene, obj) = (
            b.column_by_name("scene_id")
                .unwrap()
                .as_string::<i32>()
                .clone(),
            b.column_by_name("object_id")
                .unwrap()
                .as_string::<i32>()
                .clone(),
        );
        for i in 0..b.num_rows() {
            objects
                .entry(scene.value(i).to_string())
                .or_default()
                .insert(obj.value(i).to_string());
        }
    }
    (novel, split, objects)
}

#[test]
fn novel_objects_never_leak_into_train_or_val_and_the_holdout_is_stable() {
    let dir = tempfile::tempdir().unwrap();
    let (novel, split, objects) = run(dir.path(), 20, "a");
    assert_eq!(novel.len(), 20);
    let held: BTreeSet<&String> = novel.iter().filter(|(_, n)| **n).map(|(o, _)| o).collect();
    assert!(!held.is_empty() && held.len() < 20, "{held:?}");
    assert_eq!(split.len(), 16, "every scene has a split");
    let kinds: BTreeSet<(&str, &str)> = split
        .values()
        .map(|(s, t)| (s.as_str(), t.as_str()))
        .collect();
    for want in [("train", "similar"), ("val", "similar"), ("test", "novel")] {
        assert!(kinds.contains(&want), "no {want:?} scene in {kinds:?}");
    }
    for (scene, (s, tag)) in &split {
        let objs = &objects[scene];
        let in_held = objs.iter().filter(|o| held.contains(o)).count();
        if tag == "novel" {
            assert_eq!(s, "test");
            assert_eq!(
                in_held,
                objs.len(),
                "scene {scene} ({s}/{tag}) has seen objects"
            );
        } else {
            assert_eq!(in_held, 0, "scene {scene} ({s}/{tag}) has a novel object");
        }
    }
    // More objects: every object of the first set keeps its side.
    let (more, _, _) = run(dir.path(), 26, "b");
    for (o, n) in &novel {
        assert_eq!(more.get(o), Some(n), "{o} changed sides");
    }
}

/// Similar test objects "differ in scale": each instance of a similar-test scene has a seeded
/// scale in `scenes.similar_scale`, every other instance scale 1.
#[test]
fn similar_test_instances_are_scaled_and_others_are_not() {
    let dir = tempfile::tempdir().unwrap();
    let r = write(
        dir.path(),
        "r.toml",
        &recipe(20).replace("novel_test = 0.5", "novel_test = 0.2"),
    );
    let o = gf(
        dir.path(),
        &["run", r.to_str().unwrap(), "--store", "s", "--quiet"],
    );
    assert_eq!(code(&o), 0, "{}", text(&o));
    let store = dir.path().join("s");
    let mut split = BTreeMap::new();
    for b in read_batches(&store, "scenes", "scenes") {
        let c = |k: &str| b.column_by_name(k).unwrap().as_string::<i32>().clone();
        for i in 0..b.num_rows() {
            split.insert(
                c("scene_id").value(i).to_string(),
                format!("{}/{}", c("split").value(i), c("tag").value(i)),
            );
        }
    }
    let (mut scaled, mut similar) = (0, 0);
    for b in read_batches(&store, "scenes", "scene_objects") {
        let scene = b
            .column_by_name("scene_id")
            .unwrap()
            .as_string::<i32>()
            .clone();
        let scale = b
            .column_by_name("scale")
            .unwrap()
            .as_primitive::<arrow_array::types::Float64Type>()
            .clone();
        for i in 0..b.num_rows() {
            let (sc, s) = (scene.value(i), scale.value(i));
            if split[sc] == "test/similar" {
                similar += 1;
                assert!((0.8..=1.25).contains(&s), "scene {sc}: scale {s}");
                scaled += (s != 1.0) as usize;
            } else {
                assert_eq!(s, 1.0, "scene {sc} ({}) is not similar-test", split[sc]);
            }
        }
    }
    assert!(similar > 0, "no similar-test scene in {split:?}");
    assert_eq!(scaled, similar, "every similar-test instance is scaled");
}
