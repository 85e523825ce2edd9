//! `verify` names corrupt and missing files; the log's integrity is checked too.

mod common;
use common::*;

#[test]
fn verify_names_corrupt_and_missing_files() {
    let dir = tempfile::tempdir().unwrap();
    let r = builtin_recipe(dir.path(), 4);
    assert_eq!(
        code(&gf(
            dir.path(),
            &["run", r.to_str().unwrap(), "--store", "s", "--quiet"]
        )),
        0
    );
    let o = gf(dir.path(), &["verify", "--store", "s"]);
    assert_eq!(code(&o), 0, "{}", text(&o));
    assert!(text(&o).contains("16 files"), "{}", text(&o));

    let s = dir.path().join("s");
    let files: Vec<String> = stage_files(&s).keys().cloned().collect();
    // Flip one byte in the middle of a mesh file: same size, different checksum.
    let victim = files
        .iter()
        .find(|f| f.contains("object_meshes-"))
        .unwrap()
        .clone();
    let mut b = std::fs::read(s.join(&victim)).unwrap();
    let mid = b.len() / 2;
    b[mid] ^= 0x40;
    std::fs::write(s.join(&victim), &b).unwrap();
    // Truncate another, delete a third.
    let truncated = files
        .iter()
        .find(|f| f.contains("objects-"))
        .unwrap()
        .clone();
    let b = std::fs::read(s.join(&truncated)).unwrap();
    std::fs::write(s.join(&truncated), &b[..b.len() - 7]).unwrap();
    let missing = files
        .iter()
        .find(|f| f.contains("object_hulls-"))
        .unwrap()
        .clone();
    std::fs::remove_file(s.join(&missing)).unwrap();

    let o = gf(dir.path(), &["verify", "--store", "s", "--json"]);
    assert_eq!(code(&o), 1, "{}", text(&o));
    let v = json(&o);
    let problems = v["problems"].as_array().unwrap();
    assert_eq!(problems.len(), 3, "{v}");
    let find = |p: &str| {
        problems
            .iter()
            .find(|x| x["path"] == p)
            .unwrap_or_else(|| panic!("{p} not named: {v}"))["problem"]
            .as_str()
            .unwrap()
            .to_string()
    };
    assert!(find(&victim).contains("checksum"));
    assert!(find(&truncated).contains("size"));
    assert!(find(&missing).contains("missing"));
    let o = gf(dir.path(), &["verify", "--store", "s"]);
    assert!(
        text(&o).contains(&format!("PROBLEM {victim}")),
        "{}",
        text(&o)
    );

    // A rerun never trusts a corrupt store silently: verify keeps failing until repaired.
    // Deleting a log entry leaves a gap, which verify reports.
    std::fs::remove_file(s.join("_log/00000000000000000001.json")).unwrap();
    let v = json(&gf(dir.path(), &["verify", "--store", "s", "--json"]));
    assert!(v["problems"].to_string().contains("gap"), "{v}");
}

/// A corrupt entry does not stop a run: the run names it (on stderr), rebuilds the shard it
/// can no longer read, and verify keeps reporting the entry until `repair`.
#[test]
fn a_corrupt_log_entry_is_named() {
    let dir = tempfile::tempdir().unwrap();
    let r = builtin_recipe(dir.path(), 2);
    assert_eq!(
        code(&gf(
            dir.path(),
            &["run", r.to_str().unwrap(), "--store", "s", "--quiet"]
        )),
        0
    );
    std::fs::write(
        dir.path().join("s/_log/00000000000000000000.json"),
        b"{ not json",
    )
    .unwrap();
    let o = gf(
        dir.path(),
        &[
            "run",
            r.to_str().unwrap(),
            "--store",
            "s",
            "--quiet",
            "--json",
        ],
    );
    assert_eq!(code(&o), 0, "{}", text(&o));
    assert!(
        text(&o).contains("_log/00000000000000000000.json: undecodable"),
        "{}",
        text(&o)
    );
    assert_eq!(json(&o)["stages"][0]["built"], 1, "{}", text(&o));
    let o = gf(dir.path(), &["verify", "--store", "s"]);
    assert_eq!(code(&o), 1, "{}", text(&o));
    assert!(text(&o).contains("undecodable"), "{}", text(&o));
}
