//! Helpers for integration tests: they run the real `graspforge` binary in temporary folders.
#![allow(dead_code)]

use std::collections::BTreeMap;
use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};

use graspforge_datasets::mesh::write_stl;

/// A recipe small enough for a test that runs every stage through `train`, `evaluate` and
/// `eval_summary` (tests/evaluate.rs, and on S3 tests/cluster.rs).
pub const EVAL_RECIPE: &str = "seed = 5\n[stages.objects]\nbuiltin_count = 10\n\
     [stages.splits]\ntrain = 0.5\nval = 0.2\nnovel_objects = 0.3\nnovel_test = 0.5\n\
     [stages.scenes]\ncount = 8\nmin_objects = 2\nmax_objects = 3\ntable_half = 0.25\n\
     [stages.clouds]\nsv_views = 1\nresolution_scale = 0.2\n[stages.centres]\nper_object = 8\n\
     [stages.candidates]\n[stages.collision]\nobject_cap = 0\n\
     [stages.simulate]\nmax_trials_per_object = 4\n[stages.scores]\n\
     [stages.train]\npreset = \"tiny\"\nepochs = 1\nbatch_size = 2\nclouds = \"both\"\n\
     [stages.evaluate]\nmin_score = 0.0\nbaseline_samples = 8\nclutter_scenes = 2\n\
     clutter_objects = 2\nclutter_max_rounds = 3\n[stages.eval_summary]\n";

pub fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_graspforge"))
}

/// Run graspforge in `dir` with `args`.
pub fn gf(dir: &Path, args: &[&str]) -> Output {
    bin()
        .current_dir(dir)
        .args(args)
        .output()
        .expect("graspforge runs")
}

pub fn text(o: &Output) -> String {
    format!(
        "{}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    )
}

pub fn code(o: &Output) -> i32 {
    o.status.code().unwrap_or(-1)
}

pub fn json(o: &Output) -> serde_json::Value {
    serde_json::from_slice(&o.stdout).unwrap_or_else(|e| panic!("not JSON ({e}): {}", text(o)))
}

pub fn write(dir: &Path, name: &str, body: &str) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, body).unwrap();
    p
}

/// A recipe on the built-in set.
pub fn builtin_recipe(dir: &Path, count: usize) -> PathBuf {
    write(
        dir,
        "recipe.toml",
        &format!("seed = 11\n[stages.objects]\nsource = \"builtin\"\nbuiltin_count = {count}\n"),
    )
}

/// A recipe on a folder set.
pub fn folder_recipe(dir: &Path, folder: &Path) -> PathBuf {
    write(
        dir,
        "folder.toml",
        &format!(
            "seed = 11\n[stages.objects]\nsource = {:?}\n",
            folder.display().to_string()
        ),
    )
}

/// Every file under `<store>/stages`, path → bytes.
pub fn stage_files(store: &Path) -> BTreeMap<String, Vec<u8>> {
    files_below(store, store.join("stages"))
}

/// Every file under `dir`, path relative to `dir` → bytes.
pub fn files_under(dir: &Path) -> BTreeMap<String, Vec<u8>> {
    files_below(dir, dir.to_path_buf())
}

/// Every file under `start`, keyed by its path relative to `root`.
fn files_below(root: &Path, start: PathBuf) -> BTreeMap<String, Vec<u8>> {
    let mut out = BTreeMap::new();
    let mut dirs = vec![start];
    while let Some(d) = dirs.pop() {
        let Ok(rd) = std::fs::read_dir(&d) else {
            continue;
        };
        for e in rd.flatten() {
            let p = e.path();
            if p.is_dir() {
                dirs.push(p);
            } else {
                out.insert(
                    p.strip_prefix(root).unwrap().display().to_string(),
                    std::fs::read(&p).unwrap(),
                );
            }
        }
    }
    out
}

/// The commit log's (stage, shard id, key, files) tuples, sorted; provenance left out.
pub fn commits(store: &Path) -> Vec<(String, String, String, Vec<String>)> {
    let mut out = Vec::new();
    let Ok(rd) = std::fs::read_dir(store.join("_log")) else {
        return out;
    };
    for e in rd.flatten() {
        let v: serde_json::Value =
            serde_json::from_slice(&std::fs::read(e.path()).unwrap()).unwrap();
        let files = v["files"]
            .as_array()
            .unwrap()
            .iter()
            .map(|f| f["path"].as_str().unwrap().to_string())
            .collect();
        out.push((
            v["stage"].as_str().unwrap().to_string(),
            v["shard_id"].as_str().unwrap().to_string(),
            v["key"].as_str().unwrap().to_string(),
            files,
        ));
    }
    out.sort();
    out
}

/// Binary STL of an axis-aligned box of half extents h, centred at c.
pub fn box_stl(h: [f64; 3], c: [f64; 3]) -> Vec<u8> {
    let m = graspforge_datasets::builtin::cuboid(h[0], h[1], h[2]);
    let v: Vec<[f64; 3]> = m
        .vertices
        .iter()
        .map(|p| [p[0] + c[0], p[1] + c[1], p[2] + c[2]])
        .collect();
    let t: Vec<[u32; 3]> = m.triangles.iter().map(|t| t.map(|i| i as u32)).collect();
    write_stl(&v, &t)
}

/// Start a run that pauses at `point:n`; wait until it says so. Returns the child.
pub fn run_until_paused(dir: &Path, args: &[&str], point: &str) -> std::process::Child {
    run_until_paused_resumable(dir, args, point, None)
}

/// As `run_until_paused`; with `resume`, the process goes on once that file exists.
pub fn run_until_paused_resumable(
    dir: &Path,
    args: &[&str],
    point: &str,
    resume: Option<&Path>,
) -> std::process::Child {
    let mut cmd = bin();
    if let Some(f) = resume {
        cmd.env("GRASPFORGE_RESUME_FILE", f);
    }
    let mut child = cmd
        .current_dir(dir)
        .args(args)
        .env("GRASPFORGE_PAUSE_AT", point)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let stderr = child.stderr.take().unwrap();
    let mut lines = BufReader::new(stderr).lines();
    loop {
        match lines.next() {
            Some(Ok(l)) if l.contains("paused at") => break,
            Some(_) => continue,
            None => panic!("run ended without reaching {point}"),
        }
    }
    // Keep draining stderr so the child never blocks on a full pipe.
    std::thread::spawn(move || for _ in lines {});
    child
}

/// The Python interpreter of the project's venv, or None (then the caller skips, unless the
/// test script demands it with GRASPFORGE_REQUIRE_PYTHON=1).
pub fn python() -> Option<PathBuf> {
    let p = std::env::var_os("GRASPFORGE_PYTHON")
        .map(PathBuf::from)
        .unwrap_or_else(|| Path::new(env!("CARGO_MANIFEST_DIR")).join(".venv/bin/python"));
    if p.exists() {
        return Some(p);
    }
    assert!(
        std::env::var("GRASPFORGE_REQUIRE_PYTHON").is_err(),
        "GRASPFORGE_REQUIRE_PYTHON is set but {} does not exist (scripts/python-env.sh makes it)",
        p.display()
    );
    eprintln!("skipped: no Python venv (run scripts/test.sh, which creates it)");
    None
}

/// A headless Chromium (GRASPFORGE_CHROMIUM, or `chromium` on PATH), or None (skip unless
/// GRASPFORGE_REQUIRE_CHROMIUM=1; scripts/chromium.sh installs one).
pub fn chromium() -> Option<PathBuf> {
    let p = std::env::var_os("GRASPFORGE_CHROMIUM")
        .map(PathBuf::from)
        .or_else(|| {
            ["/usr/bin/chromium", "/usr/bin/chromium-browser"]
                .iter()
                .map(PathBuf::from)
                .find(|p| p.exists())
        });
    if let Some(p) = p.filter(|p| p.exists()) {
        return Some(p);
    }
    assert!(
        std::env::var("GRASPFORGE_REQUIRE_CHROMIUM").is_err(),
        "GRASPFORGE_REQUIRE_CHROMIUM is set but no Chromium was found (scripts/chromium.sh installs it)"
    );
    eprintln!("skipped: no Chromium (run scripts/test.sh, which installs it)");
    None
}

/// The YCB folder, or None (skip unless GRASPFORGE_REQUIRE_YCB=1).
pub fn ycb() -> Option<PathBuf> {
    let p = std::env::var_os("GRASPFORGE_YCB")
        .map(PathBuf::from)
        .unwrap_or_else(|| Path::new(env!("CARGO_MANIFEST_DIR")).join("data/ycb"));
    if p.is_dir() {
        return Some(p);
    }
    assert!(
        std::env::var("GRASPFORGE_REQUIRE_YCB").is_err(),
        "GRASPFORGE_REQUIRE_YCB is set but {} is missing",
        p.display()
    );
    eprintln!("skipped: no YCB folder (scripts/fetch-ycb.sh fetches it)");
    None
}

/// Every batch of `table` that `stage` wrote under `store` (all shards, in path order).
pub fn read_batches(store: &Path, stage: &str, table: &str) -> Vec<arrow_array::RecordBatch> {
    let mut out = Vec::new();
    for (path, _) in stage_files(store) {
        let p = Path::new(&path);
        let name = p.file_name().unwrap().to_string_lossy().to_string();
        if !path.contains(&format!("stages/{stage}/")) || !name.starts_with(&format!("{table}-")) {
            continue;
        }
        let f = std::fs::File::open(store.join(&path)).unwrap();
        let r = parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder::try_new(f)
            .unwrap()
            .build()
            .unwrap();
        out.extend(r.map(|b| b.unwrap()));
    }
    out
}

/// Row `i`'s candidate key `instance:centre:direction:angle:depth` (any table keyed like
/// candidates).
pub fn key_of(b: &arrow_array::RecordBatch, i: usize) -> String {
    use arrow_array::cast::AsArray;
    let u32 = |n: &str| {
        b.column_by_name(n)
            .unwrap()
            .as_primitive::<arrow_array::types::UInt32Type>()
            .value(i)
    };
    let u8 = |n: &str| {
        b.column_by_name(n)
            .unwrap()
            .as_primitive::<arrow_array::types::UInt8Type>()
            .value(i)
    };
    format!(
        "{}:{}:{}:{}:{}",
        u32("instance_id"),
        u32("centre_id"),
        u8("direction_index"),
        u8("angle_index"),
        u8("depth_index")
    )
}

/// `graspforge run RECIPE --store STORE --quiet --json EXTRA…` in `dir`.
pub fn run_json(dir: &Path, recipe: &str, store: &str, extra: &[&str]) -> Output {
    let mut args = vec!["run", recipe, "--store", store, "--quiet", "--json"];
    args.extend_from_slice(extra);
    gf(dir, &args)
}

/// Write `body` as `chain.toml` in `dir` and run it into store `s`; it must succeed.
pub fn run_chain(dir: &Path, body: &str) {
    let r = write(dir, "chain.toml", body);
    let o = gf(
        dir,
        &["run", r.to_str().unwrap(), "--store", "s", "--quiet"],
    );
    assert_eq!(code(&o), 0, "{}", text(&o));
}

/// Every entry of a local store's log (commits and tombstones), as JSON.
pub fn log_entries(store: &Path) -> Vec<serde_json::Value> {
    std::fs::read_dir(store.join("_log"))
        .unwrap()
        .flatten()
        .map(|e| {
            serde_json::from_slice::<serde_json::Value>(&std::fs::read(e.path()).unwrap()).unwrap()
        })
        .collect()
}

/// `status --store STORE --set SET --json`, parsed.
pub fn status_with(dir: &Path, store: &str, set: &str) -> serde_json::Value {
    json(&gf(
        dir,
        &["status", "--store", store, "--set", set, "--json"],
    ))
}

/// One stage's entry of a `status --json` report.
pub fn stage_status<'a>(status: &'a serde_json::Value, stage: &str) -> &'a serde_json::Value {
    status["stages"]
        .as_array()
        .unwrap()
        .iter()
        .find(|s| s["stage"] == stage)
        .unwrap_or_else(|| panic!("no stage {stage} in {status}"))
}
