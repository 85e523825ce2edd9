//! The command line contract: errors name the file and key, exit codes, listings.

mod common;
use common::*;

fn recipe_error(body: &str, extra: &[&str]) -> String {
    let dir = tempfile::tempdir().unwrap();
    let r = write(dir.path(), "bad.toml", body);
    let mut args = vec!["run", r.to_str().unwrap(), "--store", "s"];
    args.extend_from_slice(extra);
    let o = gf(dir.path(), &args);
    assert_eq!(code(&o), 2, "bad recipe must exit 2: {}", text(&o));
    assert!(
        !dir.path().join("s/_log").exists(),
        "nothing may run on a bad recipe"
    );
    text(&o)
}

/// nan, inf and -inf would all serialise to JSON null and share one shard key, and the recorded
/// recipe could not be read back: every float parameter rejects them at parse time, in a
/// recipe or a `--set`, scalar or inside an array, naming the key path.
#[test]
fn non_finite_parameters_exit_2_with_the_key_path() {
    let body = "seed = 1\n[stages.objects]\n[stages.scenes]\n[stages.simulate]\n";
    for (set, path) in [
        (
            "scenes.bin_wall_height=nan",
            "stages.scenes.bin_wall_height",
        ),
        (
            "simulate.explode_speed=inf",
            "stages.simulate.explode_speed",
        ),
        ("simulate.dt=-inf", "stages.simulate.dt"),
        ("scenes.drop_x=[0.0, -inf]", "stages.scenes.drop_x"),
    ] {
        let e = recipe_error(body, &["--set", set]);
        assert!(e.contains(path) && e.contains("finite"), "--set {set}: {e}");
    }
    let e = recipe_error("seed = 1\n[stages.objects]\ndensity = nan\n", &[]);
    assert!(
        e.contains("bad.toml") && e.contains("stages.objects.density"),
        "{e}"
    );
}

#[test]
fn bad_recipes_name_the_file_and_key_path() {
    let e = recipe_error("seed = 1\n[stages.objcts]\n", &[]);
    assert!(
        e.contains("bad.toml") && e.contains("stages.objcts") && e.contains("unknown stage"),
        "{e}"
    );
    let e = recipe_error("seed = 1\n[stages.objects]\ndensty = 3.0\n", &[]);
    assert!(
        e.contains("bad.toml") && e.contains("stages.objects") && e.contains("densty"),
        "{e}"
    );
    let e = recipe_error("seed = 1\n[stages.objects]\ndensity = \"heavy\"\n", &[]);
    assert!(e.contains("stages.objects.density"), "{e}");
    let e = recipe_error("seed = 1\n[stages.objects]\ndensity = -3.0\n", &[]);
    assert!(
        e.contains("stages.objects.density") && e.contains("positive"),
        "{e}"
    );
    let e = recipe_error(
        "seed = 1\n[stages.objects]\nsource = \"/no/such/folder\"\n",
        &[],
    );
    assert!(e.contains("stages.objects.source"), "{e}");
    let e = recipe_error("[stages.objects]\n", &[]);
    assert!(e.contains("seed"), "{e}");
    let e = recipe_error("seed = 1\nsed = 2\n[stages.objects]\n", &[]);
    assert!(e.contains("sed") && e.contains("unknown key"), "{e}");
    let e = recipe_error("seed = 1\n[stages.objects]\n", &["--set", "objects.nope=1"]);
    assert!(
        e.contains("--set objects.nope=1") && e.contains("nope"),
        "{e}"
    );
    let e = recipe_error("seed = 1\n[stages.objects]\n", &["--until", "simulate"]);
    assert!(e.contains("simulate"), "{e}");
    let e = recipe_error("seed = 1\n[stages.objects\n", &[]);
    assert!(e.contains("bad.toml"), "{e}");
}

#[test]
fn set_overrides_parameters_with_the_same_validation() {
    let dir = tempfile::tempdir().unwrap();
    let r = builtin_recipe(dir.path(), 2);
    let o = gf(
        dir.path(),
        &[
            "run",
            r.to_str().unwrap(),
            "--store",
            "s",
            "--quiet",
            "--json",
            "--set",
            "objects.builtin_count=3",
        ],
    );
    assert_eq!(code(&o), 0, "{}", text(&o));
    assert_eq!(json(&o)["stages"][0]["planned"], 3);
}

#[test]
fn stages_lists_every_parameter_of_every_stage_with_doc_default_and_unit() {
    let dir = tempfile::tempdir().unwrap();
    let o = gf(dir.path(), &["stages", "--json"]);
    let v = json(&o);
    let stages = v.as_array().unwrap();
    let names: Vec<&str> = stages.iter().map(|s| s["name"].as_str().unwrap()).collect();
    assert_eq!(
        names,
        [
            "objects",
            "splits",
            "scenes",
            "clouds",
            "centres",
            "candidates",
            "collision",
            "simulate",
            "scores",
            "train",
            "evaluate",
            "eval_summary"
        ]
    );
    let mut total = 0;
    for s in stages {
        let params = s["params"].as_array().unwrap();
        assert!(!params.is_empty(), "{}: no parameters listed", s["name"]);
        for p in params {
            let what = format!("{}.{}", s["name"], p["name"]);
            assert!(
                p["doc"].as_str().is_some_and(|d| d.len() > 3),
                "{what} has no doc"
            );
            assert!(
                p["unit"].as_str().is_some_and(|u| !u.is_empty()),
                "{what} has no unit"
            );
            assert!(!p["default"].is_null(), "{what} has no default");
            total += 1;
        }
    }
    // The physics' parameters are listed too (they once lived in a struct of their own).
    let simulate = stages.iter().find(|s| s["name"] == "simulate").unwrap();
    assert!(
        simulate["params"]
            .as_array()
            .unwrap()
            .iter()
            .any(|p| p["name"] == "solver_iterations" && p["range"] == "[1, ∞)")
    );
    assert!(total > 100, "only {total} parameters listed");
    let objects = stages.iter().find(|s| s["name"] == "objects").unwrap();
    let density = objects["params"]
        .as_array()
        .unwrap()
        .iter()
        .find(|p| p["name"] == "density")
        .unwrap();
    assert_eq!(density["default"], 50.0);
    assert_eq!(density["unit"], "kg/m^3");
    let o = gf(dir.path(), &["stages"]);
    assert!(text(&o).contains("density"));
}

#[test]
fn docs_parameters_md_is_generated_from_the_code() {
    let dir = tempfile::tempdir().unwrap();
    let o = gf(dir.path(), &["stages", "--markdown"]);
    let want = String::from_utf8(o.stdout).unwrap();
    assert!(want.contains("| `solver_iterations` | `8` | count | [1, ∞) |"));
    let have = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/docs/parameters.md"))
        .unwrap();
    assert!(
        have == want,
        "docs/parameters.md is out of date: run `cargo run -- stages --markdown > docs/parameters.md`"
    );
}

#[test]
fn docs_schemas_md_is_generated_from_the_code() {
    let dir = tempfile::tempdir().unwrap();
    let o = gf(dir.path(), &["schemas"]);
    let want = String::from_utf8(o.stdout).unwrap();
    let have =
        std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/docs/schemas.md")).unwrap();
    assert!(
        have == want,
        "docs/schemas.md is out of date: run `cargo run -- schemas > docs/schemas.md`"
    );
}

#[test]
fn status_without_a_run_is_a_usage_error() {
    let dir = tempfile::tempdir().unwrap();
    // A store with an (empty) log, but no run recorded.
    std::fs::create_dir_all(dir.path().join("empty/_log")).unwrap();
    let o = gf(dir.path(), &["status", "--store", "empty"]);
    assert_eq!(code(&o), 2, "{}", text(&o));
    assert!(text(&o).contains("no recorded run"), "{}", text(&o));
}

/// Commands that read or maintain a store refuse a path that is not one (a typo would
/// otherwise create an empty store and report it "ok"), and create nothing there.
#[test]
fn reading_a_path_that_is_not_a_store_exits_2_and_creates_nothing() {
    let dir = tempfile::tempdir().unwrap();
    for args in [
        &["verify", "--store", "nostore"][..],
        &["gc", "--store", "nostore"],
        &["status", "--store", "nostore"],
        &["tag", "--list", "--store", "nostore"],
        &["audit", "--store", "nostore"],
        &["export", "--training", "out", "--store", "nostore"],
    ] {
        let o = gf(dir.path(), args);
        assert_eq!(code(&o), 2, "{args:?}: {}", text(&o));
        assert!(
            text(&o).contains("not a graspforge store"),
            "{args:?}: {}",
            text(&o)
        );
        assert!(
            !dir.path().join("nostore").exists(),
            "{args:?} created the store"
        );
    }
}

/// `graspforge stages | head`: the reader goes away, and the process ends quietly (killed by
/// SIGPIPE like any Unix tool), not with a panic about a broken pipe.
#[cfg(unix)]
#[test]
fn a_closed_pipe_ends_quietly() {
    use std::os::unix::process::ExitStatusExt;
    let dir = tempfile::tempdir().unwrap();
    let mut child = bin()
        .current_dir(dir.path())
        .args(["stages", "--json"])
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    drop(child.stdout.take());
    let o = child.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!err.contains("panicked"), "{err}");
    assert!(
        o.status.success() || o.status.signal() == Some(libc_sigpipe()),
        "{:?}: {err}",
        o.status
    );
}

#[cfg(unix)]
fn libc_sigpipe() -> i32 {
    13
}
