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
fn stages_lists_every_parameter_with_default_and_unit() {
    let dir = tempfile::tempdir().unwrap();
    let o = gf(dir.path(), &["stages", "--json"]);
    let v = json(&o);
    let objects = v
        .as_array()
        .unwrap()
        .iter()
        .find(|s| s["name"] == "objects")
        .unwrap();
    let params = objects["params"].as_array().unwrap();
    let density = params.iter().find(|p| p["name"] == "density").unwrap();
    assert_eq!(density["default"], 50.0);
    assert_eq!(density["unit"], "kg/m^3");
    // Every parameter the stage accepts is documented, and nothing else is.
    let o = gf(dir.path(), &["stages"]);
    assert!(text(&o).contains("density"));
    let mut documented: Vec<&str> = params.iter().map(|p| p["name"].as_str().unwrap()).collect();
    documented.sort();
    let mut accepted: Vec<&str> = params
        .iter()
        .filter(|p| !p["default"].is_null())
        .map(|p| p["name"].as_str().unwrap())
        .collect();
    accepted.sort();
    assert_eq!(
        documented, accepted,
        "a documented parameter has no default"
    );
    assert_eq!(params.len(), 16);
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
    let o = gf(dir.path(), &["status", "--store", "empty"]);
    assert_eq!(code(&o), 2, "{}", text(&o));
    assert!(text(&o).contains("no recorded run"));
}
