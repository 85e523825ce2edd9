//! A damaged store is reported by every command, made readable again by `repair` (create-only
//! tombstones), and rebuilt by the next run to the bytes of an undamaged one; `run
//! --verify-inputs` rebuilds corrupt shards without rewriting any committed file.

mod common;
use common::*;

use std::collections::BTreeMap;
use std::path::Path;

fn entry(store: &Path, n: u64) -> std::path::PathBuf {
    store.join(format!("_log/{n:020}.json"))
}

/// Per live commit (stage, shard id, key, table): the bytes of the file it lists. Two stores
/// with equal maps hold the same dataset, whatever their files are named.
fn live_contents(store: &Path) -> BTreeMap<(String, String, String, String), Vec<u8>> {
    let mut commits = Vec::new();
    let mut voided = std::collections::BTreeSet::new();
    for e in std::fs::read_dir(store.join("_log")).unwrap().flatten() {
        let n: u64 = e
            .file_name()
            .to_str()
            .unwrap()
            .trim_end_matches(".json")
            .parse()
            .unwrap();
        let Ok(v) = serde_json::from_slice::<serde_json::Value>(&std::fs::read(e.path()).unwrap())
        else {
            continue;
        };
        if let Some(t) = v.get("tombstone") {
            voided.insert(t["entry"].as_u64().unwrap());
        } else {
            commits.push((n, v));
        }
    }
    let mut out = BTreeMap::new();
    for (n, v) in commits {
        if voided.contains(&n) {
            continue;
        }
        for f in v["files"].as_array().unwrap() {
            let k = (
                v["stage"].as_str().unwrap().to_string(),
                v["shard_id"].as_str().unwrap().to_string(),
                v["key"].as_str().unwrap().to_string(),
                f["table"].as_str().unwrap().to_string(),
            );
            let bytes = std::fs::read(store.join(f["path"].as_str().unwrap())).unwrap();
            assert!(out.insert(k, bytes).is_none(), "a key has two live commits");
        }
    }
    out
}

/// Run `recipe` into two stores: `clean`, never damaged, and `s`, the one a test damages.
fn run_twice(dir: &Path, recipe: &str) {
    for s in ["clean", "s"] {
        let o = gf(dir, &["run", recipe, "--store", s, "--quiet"]);
        assert_eq!(code(&o), 0, "{}", text(&o));
    }
}

/// One corrupt (half-written) entry: every command names it and goes on, verify checks every
/// other entry, gc refuses; `repair` appends a tombstone (the damaged entry stays as it is),
/// and the next run rebuilds the lost shard so that the store is byte-identical to one that
/// was never damaged.
#[test]
fn a_corrupt_entry_is_repaired_and_the_dataset_rebuilt_to_byte_identity() {
    let dir = tempfile::tempdir().unwrap();
    let recipe = builtin_recipe(dir.path(), 6);
    let r = recipe.to_str().unwrap();
    run_twice(dir.path(), r);
    let s = dir.path().join("s");
    let clean = dir.path().join("clean");
    let files = stage_files(&s);
    let n = commits(&s).len() as u64;
    let victim = entry(&s, 3);
    let good = std::fs::read(&victim).unwrap();
    let lost: serde_json::Value = serde_json::from_slice(&good).unwrap();
    let lost_files = lost["files"].as_array().unwrap().len();
    let half = good[..good.len() / 2].to_vec();
    std::fs::write(&victim, &half).unwrap();

    // Readers name the entry and go on.
    let o = gf(dir.path(), &["status", "--store", "s"]);
    assert_eq!(code(&o), 0, "{}", text(&o));
    assert!(
        text(&o).contains("entry 3 is undecodable"),
        "status: {}",
        text(&o)
    );
    let o = gf(dir.path(), &["tag", "--list", "--store", "s"]);
    assert_eq!(code(&o), 0, "{}", text(&o));
    assert!(
        text(&o).contains(&format!("{:020}.json: undecodable", 3)),
        "tag --list: {}",
        text(&o)
    );
    let o = gf(dir.path(), &["verify", "--store", "s", "--json"]);
    assert_eq!(code(&o), 1, "{}", text(&o));
    let v = json(&o);
    let problems = v["problems"].as_array().unwrap();
    assert_eq!(problems.len(), 1, "{v}");
    assert!(
        problems[0]["path"]
            .as_str()
            .unwrap()
            .ends_with(&format!("{:020}.json", 3))
    );
    assert_eq!(v["log_entries"], n - 1, "{v}");
    assert_eq!(v["files_checked"], files.len() - lost_files, "{v}");
    let o = gf(dir.path(), &["gc", "--store", "s", "--grace", "0"]);
    assert_ne!(code(&o), 0, "gc must refuse: {}", text(&o));
    assert!(text(&o).contains("entry 3"), "{}", text(&o));
    assert_eq!(stage_files(&s), files, "gc deleted files");

    // A dry run writes nothing.
    let o = gf(
        dir.path(),
        &["repair", "--store", "s", "--dry-run", "--json"],
    );
    assert_eq!(code(&o), 0, "{}", text(&o));
    assert!(!entry(&s, n).exists(), "a dry run wrote an entry");
    // Repair: one tombstone, appended; it lists the files the entry covered.
    let o = gf(dir.path(), &["repair", "--store", "s", "--json"]);
    assert_eq!(code(&o), 0, "{}", text(&o));
    let rep = json(&o);
    let repaired = rep["repaired"].as_array().unwrap();
    assert_eq!(repaired.len(), 1, "{rep}");
    assert_eq!(repaired[0]["kind"], "undecodable");
    assert_eq!(repaired[0]["voids"], 3);
    assert_eq!(repaired[0]["written"], n);
    let mut covered: Vec<&str> = repaired[0]["files"]
        .as_array()
        .unwrap()
        .iter()
        .map(|f| f.as_str().unwrap())
        .collect();
    covered.sort();
    let mut expected: Vec<&str> = lost["files"]
        .as_array()
        .unwrap()
        .iter()
        .map(|f| f["path"].as_str().unwrap())
        .collect();
    expected.sort();
    assert_eq!(covered, expected, "{rep}");
    assert_eq!(
        std::fs::read(&victim).unwrap(),
        half,
        "repair rewrote an entry"
    );
    // The log is readable again: verify passes, gc keeps the covered files.
    let o = gf(dir.path(), &["verify", "--store", "s"]);
    assert_eq!(code(&o), 0, "{}", text(&o));
    let o = gf(
        dir.path(),
        &["gc", "--store", "s", "--grace", "0", "--json"],
    );
    assert_eq!(code(&o), 0, "{}", text(&o));
    assert_eq!(json(&o)["removed"].as_array().unwrap().len(), 0);
    let o = gf(dir.path(), &["status", "--store", "s", "--json"]);
    assert_eq!(json(&o)["stages"][0]["missing"], 1, "{}", text(&o));
    assert!(!text(&o).contains("warning"), "{}", text(&o));
    // The next run rebuilds exactly the lost shard, to the same bytes.
    let o = run_json(dir.path(), r, "s", &[]);
    assert_eq!(code(&o), 0, "{}", text(&o));
    assert_eq!(json(&o)["stages"][0]["built"], 1, "{}", text(&o));
    assert_eq!(stage_files(&s), stage_files(&clean));
    assert_eq!(live_contents(&s), live_contents(&clean));
    let o = gf(dir.path(), &["verify", "--store", "s"]);
    assert_eq!(code(&o), 0, "{}", text(&o));
}

/// A missing entry (a gap) gets its tombstone at its own number, so the numbering is whole
/// again; the shard it committed is rebuilt to the same bytes.
#[test]
fn a_missing_entry_is_tombstoned_at_its_number_and_rebuilt() {
    let dir = tempfile::tempdir().unwrap();
    let recipe = builtin_recipe(dir.path(), 4);
    let r = recipe.to_str().unwrap();
    run_twice(dir.path(), r);
    let s = dir.path().join("s");
    let n = commits(&s).len() as u64;
    std::fs::remove_file(entry(&s, 1)).unwrap();
    let o = gf(dir.path(), &["repair", "--store", "s", "--json"]);
    assert_eq!(code(&o), 0, "{}", text(&o));
    let rep = json(&o);
    assert_eq!(rep["repaired"][0]["kind"], "missing", "{rep}");
    assert_eq!(rep["repaired"][0]["written"], 1, "{rep}");
    assert_eq!(rep["repaired"][0]["files"].as_array().unwrap().len(), 4);
    let t: serde_json::Value =
        serde_json::from_slice(&std::fs::read(entry(&s, 1)).unwrap()).unwrap();
    assert_eq!(t["tombstone"]["kind"], "entry", "{t}");
    assert!(!entry(&s, n).exists());
    // A second repair finds nothing to do.
    let o = gf(dir.path(), &["repair", "--store", "s", "--json"]);
    assert_eq!(json(&o)["repaired"].as_array().unwrap().len(), 0);
    let o = gf(dir.path(), &["gc", "--store", "s", "--grace", "0"]);
    assert_eq!(code(&o), 0, "{}", text(&o));
    let o = run_json(dir.path(), r, "s", &[]);
    assert_eq!(json(&o)["stages"][0]["built"], 1, "{}", text(&o));
    assert_eq!(stage_files(&s), stage_files(&dir.path().join("clean")));
    assert_eq!(live_contents(&s), live_contents(&dir.path().join("clean")));
}

/// A flipped byte in a committed clouds file: a plain run trusts the commit (and says the
/// shard is cached); `run --verify-inputs` finds it, tombstones that one shard, and rebuilds it
/// under a new name, byte-identical to an undamaged run. The damaged file is never rewritten.
#[test]
fn a_flipped_byte_in_a_clouds_file_is_rebuilt_by_verify_inputs() {
    let dir = tempfile::tempdir().unwrap();
    let body = "seed = 5\n[stages.objects]\nbuiltin_count = 6\n[stages.scenes]\ncount = 2\n[stages.clouds]\nsv_views = 1\nresolution_scale = 0.1\n";
    let recipe = write(dir.path(), "chain.toml", body);
    let r = recipe.to_str().unwrap();
    run_twice(dir.path(), r);
    let s = dir.path().join("s");
    let clean = dir.path().join("clean");
    let victim = stage_files(&s)
        .keys()
        .find(|p| p.starts_with("stages/clouds/") && p.contains("/clouds-"))
        .unwrap()
        .clone();
    let mut b = std::fs::read(s.join(&victim)).unwrap();
    let mid = b.len() / 2;
    b[mid] ^= 0x08;
    std::fs::write(s.join(&victim), &b).unwrap();

    let o = run_json(dir.path(), r, s.to_str().unwrap(), &[]);
    assert_eq!(code(&o), 0, "{}", text(&o));
    assert_eq!(
        json(&o)["stages"][2]["cached"],
        2,
        "a plain run reuses commits"
    );

    let o = run_json(dir.path(), r, "s", &["--verify-inputs"]);
    assert_eq!(code(&o), 0, "{}", text(&o));
    let rep = json(&o);
    let bad = rep["rebuilt_damaged"].as_array().unwrap();
    assert_eq!(bad.len(), 1, "{rep}");
    assert!(
        bad[0]["problem"].as_str().unwrap().contains(&victim),
        "{rep}"
    );
    assert!(rep["verified_files"].as_u64().unwrap() > 10, "{rep}");
    let built: Vec<u64> = rep["stages"]
        .as_array()
        .unwrap()
        .iter()
        .map(|s| s["built"].as_u64().unwrap())
        .collect();
    assert_eq!(built, [0, 0, 1], "only the damaged shard is rebuilt: {rep}");
    assert_eq!(
        std::fs::read(s.join(&victim)).unwrap(),
        b,
        "the damaged file was rewritten"
    );
    assert_eq!(live_contents(&s), live_contents(&clean));
    let o = gf(dir.path(), &["verify", "--store", "s"]);
    assert_eq!(code(&o), 0, "{}", text(&o));
    // gc keeps the damaged file: a commit lists it.
    let o = gf(
        dir.path(),
        &["gc", "--store", "s", "--grace", "0", "--json"],
    );
    assert_eq!(
        json(&o)["removed"].as_array().unwrap().len(),
        0,
        "{}",
        text(&o)
    );
    // And a second verifying run has nothing to rebuild.
    let o = run_json(dir.path(), r, "s", &["--verify-inputs"]);
    assert_eq!(json(&o)["rebuilt_damaged"].as_array().unwrap().len(), 0);
}

/// A read-only store serves reads: status, verify, tag --list and a run with nothing to do
/// all succeed as a user who cannot write there, and nothing in the store changes.
#[test]
fn a_read_only_store_serves_read_only_commands() {
    let dir = tempfile::tempdir().unwrap();
    let recipe = builtin_recipe(dir.path(), 3);
    let r = recipe.to_str().unwrap();
    let o = gf(dir.path(), &["run", r, "--store", "s", "--quiet"]);
    assert_eq!(code(&o), 0, "{}", text(&o));
    let s = dir.path().join("s");
    let snapshot = |p: &Path| -> BTreeMap<String, (Vec<u8>, std::time::SystemTime)> {
        let mut out = BTreeMap::new();
        let mut dirs = vec![p.to_path_buf()];
        while let Some(d) = dirs.pop() {
            for e in std::fs::read_dir(&d).unwrap().flatten() {
                let path = e.path();
                let md = std::fs::metadata(&path).unwrap();
                if md.is_dir() {
                    dirs.push(path);
                } else {
                    out.insert(
                        path.display().to_string(),
                        (std::fs::read(&path).unwrap(), md.modified().unwrap()),
                    );
                }
            }
        }
        out
    };
    let before = snapshot(&s);
    let status = std::process::Command::new("chmod")
        .args(["-R", "a-w"])
        .arg(&s)
        .status()
        .unwrap();
    assert!(status.success());
    // Root ignores permissions: run the commands as an unprivileged user instead.
    // SAFETY: geteuid has no preconditions.
    let root = unsafe { libc::geteuid() } == 0;
    if root {
        std::process::Command::new("chmod")
            .args(["a+rx"])
            .arg(dir.path())
            .status()
            .unwrap();
    }
    let reader = |args: &[&str]| -> std::process::Output {
        let mut c = if root {
            let mut c = std::process::Command::new("setpriv");
            c.args(["--reuid=65534", "--regid=65534", "--clear-groups", "--"]);
            c.arg(env!("CARGO_BIN_EXE_graspforge"));
            c
        } else {
            bin()
        };
        c.args(args).current_dir(dir.path()).env("HOME", dir.path());
        c.output().expect("setpriv runs (util-linux)")
    };
    // The store really is unwritable for that user.
    let o = reader(&["tag", "v1", "--store", "s"]);
    assert_ne!(code(&o), 0, "the store is writable: {}", text(&o));
    for args in [
        vec!["status", "--store", "s"],
        vec!["verify", "--store", "s"],
        vec!["tag", "--list", "--store", "s"],
        vec!["run", r, "--store", "s", "--quiet"],
        vec!["status", r, "--store", "s", "--json"],
    ] {
        let o = reader(&args);
        assert_eq!(code(&o), 0, "{args:?}: {}", text(&o));
    }
    std::process::Command::new("chmod")
        .args(["-R", "u+w"])
        .arg(&s)
        .status()
        .unwrap();
    assert_eq!(
        snapshot(&s),
        before,
        "a read-only command changed the store"
    );
}
