//! objects → scenes → clouds through the real binary, and `render-scene`.

mod common;
use common::*;

#[test]
fn the_chain_runs_and_renders_a_view_to_png() {
    let dir = tempfile::tempdir().unwrap();
    let r = write(
        dir.path(),
        "chain.toml",
        "seed = 5\n[stages.objects]\nbuiltin_count = 10\n[stages.scenes]\ncount = 2\n[stages.clouds]\nsv_views = 1\nresolution_scale = 0.1\n",
    );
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
    let rep = json(&o);
    let names: Vec<&str> = rep["stages"]
        .as_array()
        .unwrap()
        .iter()
        .map(|s| s["stage"].as_str().unwrap())
        .collect();
    assert_eq!(names, ["objects", "scenes", "clouds"]);
    assert_eq!(rep["stages"][2]["built"], 2);
    // A clouds shard's key covers its scene and the objects in it: a scene parameter makes the
    // scenes and clouds stale, not the objects.
    let st = json(&gf(
        dir.path(),
        &[
            "status",
            "--store",
            "s",
            "--set",
            "scenes.drop_interval_steps=40",
            "--json",
        ],
    ));
    let counts: Vec<(u64, u64)> = st["stages"]
        .as_array()
        .unwrap()
        .iter()
        .map(|s| {
            (
                s["committed"].as_u64().unwrap(),
                s["stale"].as_u64().unwrap(),
            )
        })
        .collect();
    assert_eq!(counts, [(10, 0), (0, 2), (0, 2)]);
    let st = json(&gf(
        dir.path(),
        &[
            "status",
            "--store",
            "s",
            "--set",
            "scenes.drop_interval_steps=40",
            "--json",
        ],
    ));
    assert!(
        st["stages"][2]["stale_shards"][0]["reasons"]
            .to_string()
            .contains("upstream changed: scenes/")
    );

    let png = dir.path().join("view.png");
    let o = gf(
        dir.path(),
        &[
            "render-scene",
            "--store",
            "s",
            "--scene",
            "0000",
            "--view",
            "0",
            "--out",
            png.to_str().unwrap(),
        ],
    );
    assert_eq!(code(&o), 0, "{}", text(&o));
    let b = std::fs::read(&png).unwrap();
    assert_eq!(&b[..8], b"\x89PNG\r\n\x1a\n");
    // IHDR: width is depth + instances side by side (2 × 128), height 72.
    assert_eq!(u32::from_be_bytes(b[16..20].try_into().unwrap()), 256);
    assert_eq!(u32::from_be_bytes(b[20..24].try_into().unwrap()), 72);
    let o = gf(
        dir.path(),
        &[
            "render-scene",
            "--store",
            "s",
            "--scene",
            "9999",
            "--out",
            png.to_str().unwrap(),
        ],
    );
    assert_eq!(code(&o), 2, "{}", text(&o));
    // A --scale typo is refused with the size it would make, not an abort allocating
    // gigabytes.
    for scale in ["1000", "0", "nan"] {
        let o = gf(
            dir.path(),
            &[
                "render-scene",
                "--store",
                "s",
                "--scene",
                "0000",
                "--scale",
                scale,
                "--out",
                png.to_str().unwrap(),
            ],
        );
        assert_eq!(code(&o), 2, "--scale {scale}: {}", text(&o));
        assert!(text(&o).contains("--scale"), "{}", text(&o));
    }
}
