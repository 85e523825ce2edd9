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
            let o = gf(dir.path(), &["gc", "--store", &store]);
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
    let o = gf(dir.path(), &["gc", "--store", "s", "--json"]);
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
