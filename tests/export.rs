//! The whole chain with a split, then `export --training`: the trainer-ready view is
//! partitioned by split, and independent readers (DuckDB, Hugging Face `datasets`, the example
//! batch iterator) agree with graspforge's row counts.

mod common;
use common::*;

#[test]
fn export_writes_every_cloud_once_by_split_and_independent_readers_agree() {
    let dir = tempfile::tempdir().unwrap();
    run_chain(
        dir.path(),
        "seed = 5\n[stages.objects]\nbuiltin_count = 10\n\
         [stages.splits]\ntrain = 0.5\nval = 0.2\nnovel_objects = 0.3\nnovel_test = 0.5\n\
         [stages.scenes]\ncount = 5\nmin_objects = 2\nmax_objects = 3\n\
         [stages.clouds]\nsv_views = 1\nresolution_scale = 0.2\n[stages.centres]\nper_object = 8\n\
         [stages.candidates]\n[stages.collision]\nobject_cap = 0\n\
         [stages.simulate]\nmax_trials_per_object = 2\n[stages.scores]\n",
    );
    let o = gf(
        dir.path(),
        &[
            "export",
            "--training",
            "out",
            "--store",
            "s",
            "--points",
            "500",
            "--json",
        ],
    );
    assert_eq!(code(&o), 0, "{}", text(&o));
    std::fs::write(dir.path().join("report.json"), &o.stdout).unwrap();
    let rep = json(&o);
    let files = rep["files"].as_array().unwrap();
    assert_eq!(files.len(), 5, "one file per scene");
    // Every scene's clouds: the MV cloud and one SV view.
    assert!(files.iter().all(|f| f["rows"] == 2), "{rep}");
    let splits: std::collections::BTreeSet<&str> =
        files.iter().map(|f| f["split"].as_str().unwrap()).collect();
    assert!(splits.len() >= 2, "{splits:?}");
    for f in files {
        let p = std::path::Path::new(f["path"].as_str().unwrap());
        let dir_name = p
            .parent()
            .unwrap()
            .file_name()
            .unwrap()
            .to_string_lossy()
            .to_string();
        assert_eq!(dir_name, format!("split={}", f["split"].as_str().unwrap()));
    }
    let Some(py) = python() else { return };
    let script = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/python/check_export.py");
    let o = std::process::Command::new(py)
        .args([
            script,
            dir.path().join("s").to_str().unwrap(),
            dir.path().join("out").to_str().unwrap(),
            dir.path().join("report.json").to_str().unwrap(),
        ])
        .env("HF_DATASETS_CACHE", dir.path().join("hf-cache"))
        .env("HF_HUB_OFFLINE", "1")
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", text(&o));
    assert!(
        text(&o).contains("DuckDB and datasets agree"),
        "{}",
        text(&o)
    );
    // A second export into the same folder is refused unless --force, which replaces the
    // previous export's split folders so that no stale file stays mixed in.
    let stale = dir.path().join("out/split=old/scene-9999.parquet");
    std::fs::create_dir_all(stale.parent().unwrap()).unwrap();
    std::fs::write(&stale, b"stale").unwrap();
    let again = |extra: &[&str]| {
        let mut a = vec![
            "export",
            "--training",
            "out",
            "--store",
            "s",
            "--points",
            "500",
        ];
        a.extend_from_slice(extra);
        gf(dir.path(), &a)
    };
    let o = again(&[]);
    assert_eq!(code(&o), 2, "{}", text(&o));
    assert!(
        text(&o).contains("not empty") && text(&o).contains("--force"),
        "{}",
        text(&o)
    );
    let o = again(&["--force"]);
    assert_eq!(code(&o), 0, "{}", text(&o));
    assert!(!stale.exists(), "a stale file survived --force");
    // Something that is not an export's is never removed.
    std::fs::write(dir.path().join("out/notes.txt"), b"mine").unwrap();
    let o = again(&["--force"]);
    assert_eq!(code(&o), 2, "{}", text(&o));
    assert!(dir.path().join("out/notes.txt").exists());
}
