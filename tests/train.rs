//! Stage `train` through the real binary: it trains on the train scenes, validates on the val
//! scenes, never reads a test scene, commits weights, metrics and config, is cached like any
//! stage, and gives the same weights again from the same recipe.

mod common;
use common::*;

use arrow_array::cast::AsArray;

const RECIPE: &str = "seed = 5\n[stages.objects]\nbuiltin_count = 10\n\
     [stages.splits]\ntrain = 0.5\nval = 0.25\nnovel_objects = 0.0\n\
     [stages.scenes]\ncount = 6\nmin_objects = 2\nmax_objects = 3\ntable_half = 0.25\n\
     [stages.clouds]\nsv_views = 1\nresolution_scale = 0.2\n[stages.centres]\nper_object = 8\n\
     [stages.candidates]\n[stages.collision]\nobject_cap = 0\n\
     [stages.simulate]\nmax_trials_per_object = 4\n[stages.scores]\n\
     [stages.train]\npreset = \"tiny\"\nepochs = 2\nbatch_size = 2\nclouds = \"both\"\n";

#[test]
fn train_uses_train_and_val_scenes_only_commits_its_tables_and_is_cached() {
    let dir = tempfile::tempdir().unwrap();
    run_chain(dir.path(), RECIPE);
    let s = dir.path().join("s");
    // Which scenes are in which split.
    let mut split_of = std::collections::BTreeMap::new();
    for b in read_batches(&s, "scenes", "scenes") {
        let ids = b
            .column_by_name("scene_id")
            .unwrap()
            .as_string::<i32>()
            .clone();
        let sp = b
            .column_by_name("split")
            .unwrap()
            .as_string::<i32>()
            .clone();
        for i in 0..b.num_rows() {
            split_of.insert(ids.value(i).to_string(), sp.value(i).to_string());
        }
    }
    assert!(split_of.values().any(|v| v == "test"), "{split_of:?}");
    assert!(split_of.values().any(|v| v == "val"), "{split_of:?}");
    // The train commit reads no test scene.
    let entry = train_entry(&s);
    let read: Vec<String> = entry["upstream"]
        .as_array()
        .unwrap()
        .iter()
        .map(|u| u["shard_id"].as_str().unwrap().to_string())
        .collect();
    assert!(!read.is_empty());
    for id in &read {
        assert_ne!(split_of[id], "test", "train read test scene {id}");
    }
    // Metrics: per epoch a train and a val row, finite losses.
    let m = read_batches(&s, "train", "training_metrics");
    let rows: usize = m.iter().map(|b| b.num_rows()).sum();
    assert_eq!(rows, 4, "2 epochs × (train, val)");
    for b in &m {
        let total = b
            .column_by_name("total")
            .unwrap()
            .as_primitive::<arrow_array::types::Float64Type>();
        assert!(
            total
                .iter()
                .all(|x| x.unwrap().is_finite() && x.unwrap() > 0.0)
        );
    }
    // Weights: every tensor with its shape; the config says what was trained.
    let w = read_batches(&s, "train", "model_weights");
    assert!(w.iter().map(|b| b.num_rows()).sum::<usize>() > 10);
    let c = read_batches(&s, "train", "model_config");
    let cfg: serde_json::Value = serde_json::from_str(
        c[0].column_by_name("config")
            .unwrap()
            .as_string::<i32>()
            .value(0),
    )
    .unwrap();
    assert_eq!(cfg["net"]["points"], 256);
    assert_eq!(cfg["loss"]["approach"], 95.0);
    // train-report reads the same rows back: per epoch train and val, and a PNG.
    let o = gf(
        dir.path(),
        &["train-report", "--store", "s", "--json", "--out", "plots"],
    );
    assert_eq!(code(&o), 0, "{}", text(&o));
    let rep = json(&o);
    let epochs = rep["epochs"].as_array().unwrap();
    assert_eq!(epochs.len(), 2, "{rep}");
    for e in epochs {
        assert!(e["train"]["total"].as_f64().unwrap() > 0.0, "{e}");
        assert!(e["val"]["total"].as_f64().unwrap() > 0.0, "{e}");
        // The epoch's timings come from the commit's provenance, not the table.
        assert!(e["seconds"].as_f64().unwrap() > 0.0, "{e}");
        assert!(
            e["train_examples_per_second"].as_f64().unwrap() > 0.0,
            "{e}"
        );
    }
    let timings = &train_entry(&s)["provenance"]["timings"];
    for key in ["epoch.0000.train_seconds", "epoch.0001.val_seconds"] {
        assert!(timings[key].as_f64().unwrap() > 0.0, "{key}: {timings}");
    }
    let png = std::fs::read(dir.path().join("plots/training-loss.png")).unwrap();
    assert_eq!(&png[..8], b"\x89PNG\r\n\x1a\n");
    let o = gf(dir.path(), &["train-report", "--store", "s"]);
    assert!(text(&o).contains("val loss"), "{}", text(&o));
    // A PyTorch user's view: the export at the network's point count gives the tensors the
    // burn loader feeds the net, and the weights load as a state dict.
    if let Some(py) = python() {
        let script = concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/examples/python/check_training_inputs.py"
        );
        // Export at `points` per cloud into `out`, then run the checker on it.
        let check = |out: &str, points: &str| {
            let o = gf(
                dir.path(),
                &[
                    "export",
                    "--training",
                    out,
                    "--points",
                    points,
                    "--store",
                    "s",
                ],
            );
            assert_eq!(code(&o), 0, "{}", text(&o));
            std::process::Command::new(&py)
                .current_dir(dir.path())
                .args([script, out, "s"])
                .output()
                .unwrap()
        };
        let o = check("ex", "256");
        assert_eq!(code(&o), 0, "{}", text(&o));
        assert!(text(&o).contains("match what burn feeds"), "{}", text(&o));
        // And it does catch a mismatch: an export at another point count.
        let o = check("ex2", "200");
        assert_eq!(code(&o), 1, "{}", text(&o));
        assert!(text(&o).contains("MISMATCH"), "{}", text(&o));
    }
    // Cached like any stage; a training parameter makes only `train` stale.
    let r = dir.path().join("chain.toml");
    let o = run_json(dir.path(), r.to_str().unwrap(), "s", &[]);
    assert_eq!(code(&o), 0, "{}", text(&o));
    let rep = json(&o);
    assert!(
        rep["stages"]
            .as_array()
            .unwrap()
            .iter()
            .all(|s| s["built"] == 0),
        "{rep}"
    );
    let st = status_with(dir.path(), "s", "train.lr=0.002");
    for stage in st["stages"].as_array().unwrap() {
        let stale = stage["stale"].as_u64().unwrap();
        assert_eq!(stale, (stage["stage"] == "train") as u64, "{stage}");
    }
    // A changed label (a scores parameter) retrains: scores and train go stale, nothing else.
    let st = status_with(dir.path(), "s", "scores.binary_threshold=0.8");
    for stage in st["stages"].as_array().unwrap() {
        let stale = stage["stale"].as_u64().unwrap() > 0;
        let name = stage["stage"].as_str().unwrap();
        assert_eq!(stale, name == "scores" || name == "train", "{stage}");
    }
    // The same recipe in another store, on one thread, writes the same train files (weights,
    // metrics and config), byte for byte: no wall time sits in a table.
    let o = gf(
        dir.path(),
        &[
            "run",
            r.to_str().unwrap(),
            "--store",
            "s2",
            "--quiet",
            "--threads",
            "1",
        ],
    );
    assert_eq!(code(&o), 0, "{}", text(&o));
    let train_files = |store: &str| {
        let files: Vec<_> = stage_files(&dir.path().join(store))
            .into_iter()
            .filter(|(p, _)| p.starts_with("stages/train/"))
            .collect();
        assert_eq!(files.len(), 4, "{files:?}");
        files
    };
    assert_eq!(train_files("s"), train_files("s2"));
}

/// A training run SIGKILLed after its second epoch checkpoint resumes from it: the rerun
/// trains only the third epoch (the commit says where it resumed), ends with the same train
/// files (weights and metrics), byte for byte, as a run that was never killed, has each epoch's metrics once, and
/// leaves no working file behind.
#[test]
fn a_killed_training_run_resumes_from_its_last_epoch_checkpoint() {
    let dir = tempfile::tempdir().unwrap();
    let body = RECIPE.replace("epochs = 2", "epochs = 3");
    let r = write(dir.path(), "three.toml", &body);
    let r = r.to_str().unwrap();
    let o = run_json(dir.path(), r, "clean", &[]);
    assert_eq!(code(&o), 0, "{}", text(&o));
    let mut child = run_until_paused(
        dir.path(),
        &["run", r, "--store", "killed", "--quiet"],
        "scratch-saved:2",
    );
    child.kill().unwrap(); // SIGKILL
    child.wait().unwrap();
    let s = dir.path().join("killed");
    assert!(
        commits(&s).iter().all(|c| c.0 != "train"),
        "killed before train committed"
    );
    let scratch: Vec<_> = walk(&s.join("_scratch"));
    assert_eq!(scratch.len(), 1, "one epoch checkpoint: {scratch:?}");
    let o = run_json(dir.path(), r, "killed", &[]);
    assert_eq!(code(&o), 0, "{}", text(&o));
    let entry = train_entry(&s);
    assert_eq!(entry["metrics"]["resumed_at_epoch"], 2.0, "{entry}");
    assert_eq!(
        train_entry(&dir.path().join("clean"))["metrics"]["resumed_at_epoch"],
        0.0
    );
    // Weights, metrics and config: the resumed run writes the same bytes as the clean one.
    let train_files = |store: &str| -> Vec<_> {
        stage_files(&dir.path().join(store))
            .into_iter()
            .filter(|(p, _)| p.starts_with("stages/train/"))
            .collect()
    };
    assert!(
        train_files("killed") == train_files("clean"),
        "resumed train files differ"
    );
    let m = read_batches(&s, "train", "training_metrics");
    let mut seen: Vec<(u32, String)> = Vec::new();
    for b in &m {
        let e = b
            .column_by_name("epoch")
            .unwrap()
            .as_primitive::<arrow_array::types::UInt32Type>();
        let sp = b.column_by_name("split").unwrap().as_string::<i32>();
        for i in 0..b.num_rows() {
            seen.push((e.value(i), sp.value(i).to_string()));
        }
    }
    let want: Vec<(u32, String)> = (0..3)
        .flat_map(|e| [(e, "train".to_string()), (e, "val".to_string())])
        .collect();
    assert_eq!(seen, want);
    assert!(
        walk(&s.join("_scratch")).is_empty(),
        "scratch left after commit"
    );
    let o = gf(dir.path(), &["verify", "--store", "killed"]);
    assert_eq!(code(&o), 0, "{}", text(&o));

    // A checkpoint cut short is set aside, not fatal: training starts over and ends with the
    // same files.
    let mut child = run_until_paused(
        dir.path(),
        &["run", r, "--store", "cut", "--quiet"],
        "scratch-saved:1",
    );
    child.kill().unwrap();
    child.wait().unwrap();
    let ck = walk(&dir.path().join("cut/_scratch"));
    assert_eq!(ck.len(), 1);
    let bytes = std::fs::read(&ck[0]).unwrap();
    std::fs::write(&ck[0], &bytes[..bytes.len() / 2]).unwrap();
    let o = run_json(dir.path(), r, "cut", &[]);
    assert_eq!(code(&o), 0, "{}", text(&o));
    let entry = train_entry(&dir.path().join("cut"));
    assert_eq!(entry["metrics"]["checkpoint_discarded"], 1.0, "{entry}");
    assert_eq!(entry["metrics"]["resumed_at_epoch"], 0.0, "{entry}");
    assert!(train_files("cut") == train_files("clean"));

    // A run killed and never resumed leaves a checkpoint that gc removes once it is older
    // than the grace period (and keeps while it is younger).
    let mut child = run_until_paused(
        dir.path(),
        &["run", r, "--store", "abandoned", "--quiet"],
        "scratch-saved:1",
    );
    child.kill().unwrap();
    child.wait().unwrap();
    let a = dir.path().join("abandoned");
    let o = gf(dir.path(), &["gc", "--store", "abandoned"]);
    assert_eq!(code(&o), 0, "{}", text(&o));
    assert_eq!(
        walk(&a.join("_scratch")).len(),
        1,
        "gc took a young checkpoint"
    );
    let o = gf(dir.path(), &["gc", "--store", "abandoned", "--grace", "0"]);
    assert_eq!(code(&o), 0, "{}", text(&o));
    assert!(walk(&a.join("_scratch")).is_empty(), "{}", text(&o));
}

/// Every file under `d` (none if it does not exist).
fn walk(d: &std::path::Path) -> Vec<std::path::PathBuf> {
    let mut out = Vec::new();
    let mut dirs = vec![d.to_path_buf()];
    while let Some(d) = dirs.pop() {
        for e in std::fs::read_dir(&d).into_iter().flatten().flatten() {
            if e.path().is_dir() {
                dirs.push(e.path());
            } else {
                out.push(e.path());
            }
        }
    }
    out
}

/// The commit entry of the `train` shard.
fn train_entry(store: &std::path::Path) -> serde_json::Value {
    log_entries(store)
        .into_iter()
        .find(|v| v["stage"] == "train")
        .expect("train committed")
}
