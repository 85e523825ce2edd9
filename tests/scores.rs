//! The training targets mean what they say on the demo recipe, with its object cap (500 passes)
//! and its trial subset (20 per object): no unknown reads as a failure, and an independent
//! DuckDB recomputation from `candidates`, `collisions` and `simulations` gives every stored
//! GCS, ADS (both variants) and IGS exactly.

mod common;
use arrow_array::Array;
use arrow_array::cast::AsArray;
use arrow_array::types::UInt8Type;
use common::*;
use std::collections::HashMap;

/// scene/instance:centre:direction:angle:depth, unique across scenes.
fn scene_key(b: &arrow_array::RecordBatch, i: usize) -> String {
    let scene = b
        .column_by_name("scene_id")
        .unwrap()
        .as_string::<i32>()
        .clone();
    format!("{}/{}", scene.value(i), key_of(b, i))
}

#[test]
fn demo_targets_have_no_unfounded_zero_and_duckdb_recomputes_them_exactly() {
    let dir = tempfile::tempdir().unwrap();
    let demo = concat!(env!("CARGO_MANIFEST_DIR"), "/datasets/recipes/demo.toml");
    // The demo as it is, on 3 of its 8 scenes to keep the test short.
    let o = gf(
        dir.path(),
        &[
            "run",
            demo,
            "--store",
            "s",
            "--quiet",
            "--set",
            "scenes.count=3",
        ],
    );
    assert_eq!(code(&o), 0, "{}", text(&o));
    let store = dir.path().join("s");
    readme_replay_example_holds(dir.path());
    let st = json(&gf(
        dir.path(),
        &[
            "status",
            demo,
            "--store",
            "s",
            "--set",
            "scenes.count=3",
            "--json",
        ],
    ));
    let metric = |stage: &str, m: &str| {
        stage_status(&st, stage)["metrics"][m]
            .as_f64()
            .unwrap_or(0.0)
    };
    // Both sources of unknowns are present: candidates the cap left unchecked, and passing
    // candidates beyond the trial subset.
    assert!(metric("collision", "candidates.object_cap") > 0.0, "{st}");
    let passed = metric("collision", "candidates.pass");
    let simulated = read_batches(&store, "simulate", "simulations")
        .iter()
        .map(|b| b.num_rows())
        .sum::<usize>() as f64;
    assert!(
        simulated < passed,
        "{simulated} simulated of {passed} passed"
    );

    // No IGS is 0 without a trial or a collision failure behind it, and every candidate
    // that was neither is null.
    let mut verdict: HashMap<String, Option<bool>> = HashMap::new();
    for b in read_batches(&store, "collision", "collisions") {
        let pass = b.column_by_name("pass").unwrap().as_boolean().clone();
        for i in 0..b.num_rows() {
            verdict.insert(scene_key(&b, i), (!pass.is_null(i)).then(|| pass.value(i)));
        }
    }
    // A trial's score; null for an unstable one.
    let mut trial: HashMap<String, Option<u8>> = HashMap::new();
    for b in read_batches(&store, "simulate", "simulations") {
        let s = b
            .column_by_name("tug_score")
            .unwrap()
            .as_primitive::<UInt8Type>()
            .clone();
        for i in 0..b.num_rows() {
            trial.insert(scene_key(&b, i), (!s.is_null(i)).then(|| s.value(i)));
        }
    }
    let (mut zeros, mut nulls, mut unchecked) = (0, 0, 0);
    for b in read_batches(&store, "scores", "grasp_scores") {
        let igs = b
            .column_by_name("igs")
            .unwrap()
            .as_primitive::<UInt8Type>()
            .clone();
        for i in 0..b.num_rows() {
            let k = scene_key(&b, i);
            let v = verdict[&k];
            let want = match v {
                Some(false) => Some(0),
                Some(true) => trial.get(&k).copied().flatten(),
                None => None,
            };
            let got = (!igs.is_null(i)).then(|| igs.value(i));
            assert_eq!(got, want, "candidate {k}: collision {v:?}");
            zeros += (got == Some(0)) as usize;
            nulls += got.is_none() as usize;
            unchecked += v.is_none() as usize;
        }
    }
    assert!(
        zeros > 0 && nulls > unchecked && unchecked > 0,
        "{zeros} {nulls} {unchecked}"
    );

    let Some(py) = python() else { return };
    let script = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/python/check_scores.py");
    let o = std::process::Command::new(py)
        .args([script, store.to_str().unwrap()])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", text(&o));
    eprintln!("{}", text(&o));
}

/// The README's replay example names a trial of the demo store (scenes are seeded per scene
/// id, so the 3-scene run holds the demo's scene 0002) with the outcome the README says.
fn readme_replay_example_holds(dir: &std::path::Path) {
    let readme =
        std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/README.md")).unwrap();
    let at = readme
        .find("(`graspforge replay ")
        .expect("the README has a replay example");
    let rest = &readme[at + "(`graspforge replay ".len()..];
    let example: Vec<&str> = rest[..rest.find('`').unwrap()].split_whitespace().collect();
    let (scene, key) = (example[0], example[1]);
    // "… on the demo: <outcome>;"
    let after = &rest[rest
        .find("on the demo: ")
        .expect("the example says its outcome")
        + 13..];
    let said = after[..after.find(';').unwrap()].trim().to_string();
    let o = gf(
        dir,
        &[
            "replay", scene, key, "--store", "s", "--out", "replay", "--every", "40",
        ],
    );
    assert_eq!(code(&o), 0, "README replay example: {}", text(&o));
    assert!(
        text(&o).contains(&format!("tug: {said}")),
        "README says {said}: {}",
        text(&o)
    );
}
