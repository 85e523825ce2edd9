//! Crash safety, concurrency and determinism of the engine, through the real binary.

mod common;
use common::*;

/// A run SIGKILLed at several points (before a shard runs, between writing its files and
/// committing, right after a commit) resumes to a store whose files are byte-identical to an
/// uninterrupted run's, and whose log commits the same shards.
#[test]
fn killed_runs_resume_to_identical_bytes() {
    let dir = tempfile::tempdir().unwrap();
    let recipe = builtin_recipe(dir.path(), 10);
    let r = recipe.to_str().unwrap();
    let o = gf(dir.path(), &["run", r, "--store", "clean", "--quiet"]);
    assert_eq!(code(&o), 0, "{}", text(&o));
    let clean = stage_files(&dir.path().join("clean"));
    let clean_commits = commits(&dir.path().join("clean"));
    assert_eq!(clean_commits.len(), 10);

    for (i, point) in [
        "before-run:4",
        "after-files:1",
        "after-files:6",
        "after-commit:3",
        "after-commit:10",
    ]
    .iter()
    .enumerate()
    {
        for threads in ["1", "2"] {
            let store = format!("killed-{i}-{threads}");
            let mut child = run_until_paused(
                dir.path(),
                &["run", r, "--store", &store, "--quiet", "--threads", threads],
                point,
            );
            child.kill().unwrap(); // SIGKILL
            child.wait().unwrap();
            let s = dir.path().join(&store);
            assert!(
                commits(&s).len() < 10 || *point == "after-commit:10",
                "{point}: the kill came too late to test anything"
            );
            let o = gf(
                dir.path(),
                &["run", r, "--store", &store, "--quiet", "--threads", threads],
            );
            assert_eq!(code(&o), 0, "{point}: {}", text(&o));
            let o = gf(dir.path(), &["gc", "--store", &store, "--grace", "0"]);
            assert_eq!(code(&o), 0, "{}", text(&o));
            assert_eq!(
                commits(&s),
                clean_commits,
                "{point} threads {threads}: different commits"
            );
            let resumed = stage_files(&s);
            assert_eq!(
                resumed.keys().collect::<Vec<_>>(),
                clean.keys().collect::<Vec<_>>(),
                "{point}: different files"
            );
            assert!(resumed == clean, "{point} threads {threads}: bytes differ");
            let o = gf(dir.path(), &["verify", "--store", &store]);
            assert_eq!(code(&o), 0, "{}", text(&o));
        }
    }
}

/// Files written but never committed (a kill between files and commit) are invisible to the
/// dataset and removed by gc; a rerun then skips every committed shard.
#[test]
fn uncommitted_files_are_collected_and_reruns_skip_committed_shards() {
    let dir = tempfile::tempdir().unwrap();
    let recipe = builtin_recipe(dir.path(), 6);
    let r = recipe.to_str().unwrap();
    let mut child = run_until_paused(
        dir.path(),
        &["run", r, "--store", "s", "--quiet", "--threads", "1"],
        "after-files:3",
    );
    child.kill().unwrap();
    child.wait().unwrap();
    let s = dir.path().join("s");
    assert_eq!(commits(&s).len(), 2);
    let files = stage_files(&s).len();
    // 4 tables per shard; the third shard's files exist but are not committed.
    assert_eq!(files, 3 * 4);
    // Nothing else writes to this store, so no grace period is needed.
    let o = gf(
        dir.path(),
        &["gc", "--store", "s", "--json", "--grace", "0"],
    );
    let g = json(&o);
    assert_eq!(g["removed"].as_array().unwrap().len(), 4, "{g}");
    assert_eq!(stage_files(&s).len(), 2 * 4);

    let o = gf(dir.path(), &["run", r, "--store", "s", "--json", "--quiet"]);
    let rep = json(&o);
    assert_eq!(rep["stages"][0]["cached"], 2);
    assert_eq!(rep["stages"][0]["built"], 4);
    let o = gf(dir.path(), &["run", r, "--store", "s", "--json", "--quiet"]);
    let rep = json(&o);
    assert_eq!(
        rep["stages"][0]["cached"], 6,
        "a rerun must skip every committed shard"
    );
    assert_eq!(rep["stages"][0]["built"], 0);
}

/// Two processes running the same recipe on one store at the same time: every shard is
/// committed exactly once, and nothing is lost.
#[test]
fn concurrent_processes_commit_each_shard_exactly_once() {
    let dir = tempfile::tempdir().unwrap();
    let recipe = builtin_recipe(dir.path(), 40);
    let r = recipe.to_str().unwrap();
    for round in 0..2 {
        let store = format!("shared-{round}");
        let spawn = || {
            bin()
                .current_dir(dir.path())
                .args([
                    "run",
                    r,
                    "--store",
                    &store,
                    "--quiet",
                    "--json",
                    "--threads",
                    "1",
                ])
                .spawn_out()
        };
        let (a, b) = (spawn(), spawn());
        let (a, b) = (a.wait_with_output().unwrap(), b.wait_with_output().unwrap());
        assert_eq!(code(&a), 0, "{}", text(&a));
        assert_eq!(code(&b), 0, "{}", text(&b));
        let c = commits(&dir.path().join(&store));
        assert_eq!(c.len(), 40, "every shard committed exactly once");
        let mut keys: Vec<&String> = c.iter().map(|x| &x.2).collect();
        keys.dedup();
        assert_eq!(keys.len(), 40, "no key committed twice");
        let built = |o: &std::process::Output| json(o)["stages"][0]["built"].as_u64().unwrap();
        assert_eq!(
            built(&a) + built(&b),
            40,
            "the two runs' own commits add up to the plan"
        );
        let o = gf(dir.path(), &["verify", "--store", &store]);
        assert_eq!(code(&o), 0, "{}", text(&o));
    }
}

trait SpawnOut {
    fn spawn_out(&mut self) -> std::process::Child;
}
impl SpawnOut for std::process::Command {
    fn spawn_out(&mut self) -> std::process::Child {
        self.stdout(std::process::Stdio::piped())
            .stderr(std::process::Stdio::piped())
            .spawn()
            .unwrap()
    }
}

/// The same recipe at 1 and 2 threads writes identical bytes.
#[test]
fn thread_count_does_not_change_bytes() {
    let dir = tempfile::tempdir().unwrap();
    let recipe = builtin_recipe(dir.path(), 16);
    let r = recipe.to_str().unwrap();
    for (store, t) in [("t1", "1"), ("t2", "2")] {
        let o = gf(
            dir.path(),
            &["run", r, "--store", store, "--threads", t, "--quiet"],
        );
        assert_eq!(code(&o), 0, "{}", text(&o));
    }
    let (a, b) = (
        stage_files(&dir.path().join("t1")),
        stage_files(&dir.path().join("t2")),
    );
    assert_eq!(a.len(), 16 * 4);
    assert!(a == b, "1 and 2 threads wrote different bytes");
    assert_eq!(
        commits(&dir.path().join("t1")),
        commits(&dir.path().join("t2"))
    );
}

/// gc beside a running writer: at its default grace period, the files a paused run has
/// written but not yet committed are kept, and the run then commits them; nothing is lost.
#[test]
fn gc_beside_a_running_writer_loses_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let recipe = builtin_recipe(dir.path(), 4);
    let r = recipe.to_str().unwrap();
    let o = gf(
        dir.path(),
        &["run", r, "--store", "clean", "--quiet", "--threads", "1"],
    );
    assert_eq!(code(&o), 0, "{}", text(&o));
    let resume = dir.path().join("resume");
    let mut child = run_until_paused_resumable(
        dir.path(),
        &["run", r, "--store", "s", "--quiet", "--threads", "1"],
        "after-files:2",
        Some(&resume),
    );
    let s = dir.path().join("s");
    let before = stage_files(&s);
    let o = gf(dir.path(), &["gc", "--store", "s", "--json"]);
    assert_eq!(code(&o), 0, "{}", text(&o));
    let g = json(&o);
    assert_eq!(g["removed"].as_array().unwrap().len(), 0, "{g}");
    assert_eq!(
        stage_files(&s),
        before,
        "gc removed a running writer's files"
    );
    // Let the writer go on.
    std::fs::write(&resume, b"").unwrap();
    assert!(child.wait().unwrap().success());
    assert_eq!(commits(&s), commits(&dir.path().join("clean")));
    assert!(stage_files(&s) == stage_files(&dir.path().join("clean")));
    let o = gf(dir.path(), &["verify", "--store", "s"]);
    assert_eq!(code(&o), 0, "{}", text(&o));
}

/// A gap in the log (an entry deleted by accident): gc refuses and deletes nothing, status
/// names the missing entry, and a rerun reads past the gap, so it commits no key twice.
#[test]
fn a_gap_in_the_log_makes_gc_refuse_and_no_key_is_committed_twice() {
    let dir = tempfile::tempdir().unwrap();
    let recipe = builtin_recipe(dir.path(), 6);
    let r = recipe.to_str().unwrap();
    let o = gf(dir.path(), &["run", r, "--store", "s", "--quiet"]);
    assert_eq!(code(&o), 0, "{}", text(&o));
    let s = dir.path().join("s");
    let before = stage_files(&s);
    let n = commits(&s).len();
    assert!(n >= 6, "{n} commits");
    std::fs::remove_file(s.join(format!("_log/{:020}.json", 2))).unwrap();
    let o = gf(dir.path(), &["gc", "--store", "s", "--grace", "0"]);
    assert_ne!(code(&o), 0, "gc must refuse on a gap: {}", text(&o));
    assert!(
        text(&o).contains("missing") && text(&o).contains('2'),
        "{}",
        text(&o)
    );
    assert_eq!(stage_files(&s), before, "gc deleted files past a gap");
    let o = gf(dir.path(), &["status", "--store", "s"]);
    assert!(text(&o).contains("entry 2 is missing"), "{}", text(&o));
    // verify names the missing entry and still checks every file of the others.
    let o = gf(dir.path(), &["verify", "--store", "s", "--json"]);
    assert_eq!(code(&o), 1, "{}", text(&o));
    let v = json(&o);
    let problems = v["problems"].as_array().unwrap();
    assert_eq!(problems.len(), 1, "{v}");
    assert!(
        problems[0]["path"]
            .as_str()
            .unwrap()
            .ends_with(&format!("{:020}.json", 2))
    );
    assert_eq!(v["log_entries"], n - 1, "{v}");
    assert_eq!(v["files_checked"], before.len() - 4, "{v}");
    // The rerun rebuilds the one shard whose entry is gone and commits it after the highest
    // entry; every other key is read past the gap and stays committed once.
    let o = gf(dir.path(), &["run", r, "--store", "s", "--quiet", "--json"]);
    assert_eq!(code(&o), 0, "{}", text(&o));
    let rep = json(&o);
    assert_eq!(rep["stages"][0]["built"], 1, "{rep}");
    let keys: Vec<String> = commits(&s).into_iter().map(|c| c.2).collect();
    let unique: std::collections::BTreeSet<&String> = keys.iter().collect();
    assert_eq!(unique.len(), keys.len(), "a key was committed twice");
    assert!(
        s.join(format!("_log/{:020}.json", n)).exists(),
        "appended after the highest entry"
    );
}
