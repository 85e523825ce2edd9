//! The gripper check against an independent implementation: python-fcl replays 2,000 random
//! candidates of one scene and must agree with every finger/base verdict.

mod common;
use common::*;

#[test]
fn python_fcl_agrees_with_every_finger_and_base_verdict() {
    let Some(py) = python() else { return };
    let dir = tempfile::tempdir().unwrap();
    let r = write(
        dir.path(),
        "chain.toml",
        "seed = 5\n[stages.objects]\nbuiltin_count = 16\n[stages.scenes]\ncount = 1\nmin_objects = 10\nmax_objects = 12\n\
         [stages.clouds]\nsv_views = 0\nresolution_scale = 0.2\n[stages.centres]\nper_object = 30\n[stages.candidates]\n\
         [stages.collision]\nobject_cap = 0\n",
    );
    let o = gf(
        dir.path(),
        &["run", r.to_str().unwrap(), "--store", "s", "--quiet"],
    );
    assert_eq!(code(&o), 0, "{}", text(&o));
    let script = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/tests/python/check_collisions.py"
    );
    let gripper = concat!(env!("CARGO_MANIFEST_DIR"), "/datasets/grippers/fetch.toml");
    let o = std::process::Command::new(py)
        .args([
            script,
            dir.path().join("s").to_str().unwrap(),
            gripper,
            "0000",
            "2000",
            "7",
        ])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", text(&o));
    assert!(
        text(&o).contains("2000 of 2000 candidates agree with FCL"),
        "{}",
        text(&o)
    );
}
