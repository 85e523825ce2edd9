//! The `objects` stage end to end: bad meshes become rejects with their own reasons, real YCB
//! meshes ingest, and independent readers (pyarrow, DuckDB) read every table as documented.

mod common;
use std::path::Path;

use arrow_array::{Array, StringArray};
use common::*;

/// Read every committed file of `table` with the engine's decoder.
fn read_table(store: &Path, table: &str) -> Vec<arrow_array::RecordBatch> {
    let mut out = Vec::new();
    for e in std::fs::read_dir(store.join("_log")).unwrap().flatten() {
        let v: serde_json::Value =
            serde_json::from_slice(&std::fs::read(e.path()).unwrap()).unwrap();
        for f in v["files"].as_array().unwrap() {
            if f["table"] == table {
                let p = f["path"].as_str().unwrap();
                let b = std::fs::read(store.join(p)).unwrap();
                out.extend(graspforge_pipeline::parquet_io::decode(p, b.into()).unwrap());
            }
        }
    }
    out
}

fn strings(batches: &[arrow_array::RecordBatch], col: &str) -> Vec<Option<String>> {
    let mut v = Vec::new();
    for b in batches {
        let a = b
            .column_by_name(col)
            .unwrap()
            .as_any()
            .downcast_ref::<StringArray>()
            .unwrap();
        for i in 0..a.len() {
            v.push(if a.is_null(i) {
                None
            } else {
                Some(a.value(i).to_string())
            });
        }
    }
    v
}

fn bad_folder(dir: &Path) -> std::path::PathBuf {
    let m = dir.join("bad");
    std::fs::create_dir(&m).unwrap();
    let w = |name: &str, body: &[u8]| std::fs::write(m.join(name), body).unwrap();
    w("good.stl", &box_stl([0.02, 0.03, 0.04], [0.3, 0.0, 0.1]));
    w("good_obj.obj", b"v -0.02 -0.02 -0.02\nv 0.02 -0.02 -0.02\nv -0.02 0.02 -0.02\nv 0.02 0.02 -0.02\nv -0.02 -0.02 0.02\nv 0.02 -0.02 0.02\nv -0.02 0.02 0.02\nv 0.02 0.02 0.02\nf 1 3 2\nf 2 3 4\nf 5 6 7\nf 6 8 7\nf 1 2 5\nf 2 6 5\nf 3 7 4\nf 4 7 8\nf 1 5 3\nf 3 5 7\nf 2 4 6\nf 4 8 6\n");
    w("good_ascii.stl", ascii_box_stl(0.025).as_bytes());
    let cube = graspforge_datasets::builtin::cuboid(0.02, 0.025, 0.03);
    let v: Vec<[f32; 3]> = cube.vertices.iter().map(|p| p.map(|c| c as f32)).collect();
    let t: Vec<[i32; 3]> = cube.triangles.iter().map(|t| t.map(|i| i as i32)).collect();
    w("good_ply.ply", &binary_ply(&v, &t));
    w("empty.stl", &box_stl_empty());
    w(
        "nan.obj",
        b"v 0 0 0\nv nan 0 0\nv 0 0.05 0\nv 0 0 0.05\nf 1 2 3\nf 1 3 4\nf 1 4 2\nf 2 4 3\n",
    );
    w(
        "inf.ply",
        &binary_ply(
            &[
                [0.0, 0.0, 0.0],
                [f32::INFINITY, 0.0, 0.0],
                [0.0, 0.05, 0.0],
                [0.0, 0.0, 0.05],
            ],
            &[[0, 2, 1], [0, 3, 2], [0, 1, 3], [1, 2, 3]],
        ),
    );
    w("oob.ply", b"ply\nformat ascii 1.0\nelement vertex 4\nproperty float x\nproperty float y\nproperty float z\nelement face 4\nproperty list uchar int vertex_indices\nend_header\n0 0 0\n0.05 0 0\n0 0.05 0\n0 0 0.05\n3 0 2 1\n3 0 3 2\n3 0 1 9\n3 1 2 3\n");
    w("oob.obj", b"v 0 0 0\nv 0.05 0 0\nv 0 0.05 0\nf 1 2 7\n");
    w("flat.stl", &box_stl([0.03, 0.03, 0.0], [0.0; 3]));
    w("huge.stl", &box_stl([1.5, 1.5, 1.5], [0.0; 3]));
    w(
        "garbage.stl",
        b"solid? no: just some bytes that are not a mesh at all",
    );
    w("badmeta.stl", &box_stl([0.02, 0.02, 0.02], [0.0; 3]));
    w("objects.toml", b"[objects.badmeta]\nlevel = 9\n[objects.good]\nname = \"good box\"\nlevel = 1\nfriction = 0.8\n");
    m
}

/// A binary little-endian PLY (ply-rs refuses `inf` in ASCII files, so infinities are tested
/// where they really occur: in binary files).
fn binary_ply(v: &[[f32; 3]], t: &[[i32; 3]]) -> Vec<u8> {
    let mut b = format!(
        "ply\nformat binary_little_endian 1.0\nelement vertex {}\nproperty float x\nproperty float y\nproperty float z\nelement face {}\nproperty list uchar int vertex_indices\nend_header\n",
        v.len(),
        t.len()
    )
    .into_bytes();
    for p in v {
        for c in p {
            b.extend_from_slice(&c.to_le_bytes());
        }
    }
    for f in t {
        b.push(3);
        for i in f {
            b.extend_from_slice(&i.to_le_bytes());
        }
    }
    b
}

/// An ASCII STL cube of half side h (triangle soup, as ASCII STL always is).
fn ascii_box_stl(h: f64) -> String {
    let m = graspforge_datasets::builtin::cuboid(h, h, h);
    let mut s = String::from("solid cube\n");
    for t in &m.triangles {
        s.push_str("  facet normal 0 0 0\n    outer loop\n");
        for &i in t {
            let p = m.vertices[i as usize];
            s.push_str(&format!("      vertex {} {} {}\n", p[0], p[1], p[2]));
        }
        s.push_str("    endloop\n  endfacet\n");
    }
    s.push_str("endsolid cube\n");
    s
}

fn box_stl_empty() -> Vec<u8> {
    graspforge_datasets::mesh::write_stl(&[], &[])
}

#[test]
fn each_bad_mesh_kind_gets_its_own_reject_reason_and_the_run_goes_on() {
    let dir = tempfile::tempdir().unwrap();
    let m = bad_folder(dir.path());
    let r = folder_recipe(dir.path(), &m);
    let o = gf(
        dir.path(),
        &["run", r.to_str().unwrap(), "--store", "s", "--quiet"],
    );
    assert_eq!(code(&o), 0, "rejects are not failures: {}", text(&o));
    assert!(text(&o).contains("9 rejects"), "{}", text(&o));
    let s = dir.path().join("s");
    let rejects = read_table(&s, "rejects");
    let items = strings(&rejects, "item");
    let reasons = strings(&rejects, "reason");
    let files = strings(&rejects, "file");
    let fields = strings(&rejects, "field");
    let mut got: Vec<(String, String)> = items
        .iter()
        .zip(&reasons)
        .map(|(i, r)| (i.clone().unwrap(), r.clone().unwrap()))
        .collect();
    got.sort();
    let want = [
        ("badmeta", "bad_metadata"),
        ("empty", "empty_mesh"),
        ("flat", "zero_volume"),
        ("garbage", "unreadable_file"),
        ("huge", "absurd_size"),
        ("inf", "non_finite_coordinate"),
        ("nan", "non_finite_coordinate"),
        ("oob.obj", "index_out_of_range"),
        ("oob.ply", "index_out_of_range"),
    ];
    assert_eq!(
        got,
        want.map(|(a, b)| (a.to_string(), b.to_string())).to_vec()
    );
    // Every reject names its file; the elements at fault are named where known.
    for (i, f) in items.iter().zip(&files) {
        let f = f.as_deref().unwrap();
        assert!(
            f.starts_with(i.as_deref().unwrap().split('.').next().unwrap()),
            "{i:?} {f}"
        );
    }
    let field_of = |item: &str| {
        fields[items
            .iter()
            .position(|i| i.as_deref() == Some(item))
            .unwrap()]
        .clone()
    };
    assert_eq!(field_of("nan").as_deref(), Some("vertex 1"));
    assert_eq!(field_of("inf").as_deref(), Some("vertex 1"));
    assert_eq!(field_of("oob.ply").as_deref(), Some("triangle 2"));
    assert_eq!(
        field_of("badmeta").as_deref(),
        Some("objects.badmeta.level")
    );

    let objects = read_table(&s, "objects");
    let mut ids = strings(&objects, "object_id");
    ids.sort();
    assert_eq!(
        ids,
        ["good", "good_ascii", "good_obj", "good_ply"].map(|s| Some(s.to_string()))
    );
    // Every format (binary and ASCII STL, OBJ, binary PLY) read into a closed box.
    for b in &objects {
        let wt = b.column_by_name("watertight").unwrap();
        let wt = wt
            .as_any()
            .downcast_ref::<arrow_array::BooleanArray>()
            .unwrap();
        assert!(
            (0..wt.len()).all(|i| wt.value(i)),
            "an accepted box is not watertight"
        );
    }
    let names = strings(&objects, "name");
    assert!(names.contains(&Some("good box".to_string())));
}

#[test]
fn ycb_meshes_ingest_with_centres_of_mass_away_from_their_origins() {
    let Some(ycb) = ycb() else { return };
    let dir = tempfile::tempdir().unwrap();
    let recipe = concat!(env!("CARGO_MANIFEST_DIR"), "/datasets/recipes/ycb.toml");
    let src = format!("objects.source={:?}", ycb.display().to_string());
    let o = gf(
        dir.path(),
        &[
            "run", recipe, "--store", "s", "--quiet", "--json", "--until", "objects", "--set", &src,
        ],
    );
    assert_eq!(code(&o), 0, "{}", text(&o));
    let rep = json(&o);
    assert_eq!(rep["stages"][0]["built"], 78);
    // The bowl is a one-sided scanned shell: no voxel fill seals it.
    assert_eq!(
        rep["stages"][0]["rejects_by_reason"],
        serde_json::json!({"open_unfillable": 1}),
        "{rep}"
    );
    let rejects = read_table(&dir.path().join("s"), "rejects");
    assert_eq!(strings(&rejects, "item"), [Some("024_bowl".to_string())]);
    let objects = read_table(&dir.path().join("s"), "objects");
    let rows: usize = objects.iter().map(|b| b.num_rows()).sum();
    assert_eq!(rows, 77);
    let mut offset = 0;
    for b in &objects {
        let com = b
            .column_by_name("com_in_source")
            .unwrap()
            .as_any()
            .downcast_ref::<arrow_array::FixedSizeListArray>()
            .unwrap();
        let mass = b
            .column_by_name("mass")
            .unwrap()
            .as_any()
            .downcast_ref::<arrow_array::Float64Array>()
            .unwrap();
        for i in 0..b.num_rows() {
            assert!(mass.value(i) > 0.0);
            let v = com.value(i);
            let v = v
                .as_any()
                .downcast_ref::<arrow_array::Float64Array>()
                .unwrap();
            if (0..3).map(|k| v.value(k).abs()).fold(0.0, f64::max) > 0.005 {
                offset += 1;
            }
        }
    }
    assert!(
        offset > 39,
        "YCB origins are not at the centroid; only {offset} of 77 were offset by > 5 mm"
    );
}

/// pyarrow and DuckDB, independent of arrow-rs, read every table written, with the schema the
/// project documents (`graspforge schemas --json`, the same as docs/schemas.md), and with
/// row counts equal to the commit log's.
#[test]
fn pyarrow_and_duckdb_read_every_table_as_documented() {
    let Some(py) = python() else { return };
    let dir = tempfile::tempdir().unwrap();
    let r = builtin_recipe(dir.path(), 16);
    assert_eq!(
        code(&gf(
            dir.path(),
            &["run", r.to_str().unwrap(), "--store", "s", "--quiet"]
        )),
        0
    );
    let m = bad_folder(dir.path());
    let r2 = folder_recipe(dir.path(), &m);
    assert_eq!(
        code(&gf(
            dir.path(),
            &["run", r2.to_str().unwrap(), "--store", "s", "--quiet"]
        )),
        0
    );
    let schemas = gf(dir.path(), &["schemas", "--json"]);
    std::fs::write(dir.path().join("schemas.json"), &schemas.stdout).unwrap();
    let script = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/python/check_tables.py");
    let o = std::process::Command::new(py)
        .args([
            script,
            dir.path().join("s").to_str().unwrap(),
            dir.path().join("schemas.json").to_str().unwrap(),
        ])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", text(&o));
    let t = text(&o);
    for table in ["objects", "object_meshes", "object_hulls", "rejects"] {
        assert!(t.contains(&format!("table {table}:")), "{t}");
    }
}

/// `objects` alone over the folder `m`, into store `s`.
fn ingest(dir: &Path, m: &Path) -> std::process::Output {
    let r = folder_recipe(dir, m);
    gf(
        dir,
        &[
            "run",
            r.to_str().unwrap(),
            "--store",
            "s",
            "--quiet",
            "--until",
            "objects",
        ],
    )
}

/// Run graspforge, killing it if it has not finished within `secs` (a hang fails the test
/// instead of the suite).
fn gf_within(dir: &Path, args: &[&str], secs: u64) -> std::process::Output {
    use std::time::{Duration, Instant};
    let mut child = bin()
        .current_dir(dir)
        .args(args)
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .expect("graspforge runs");
    let t0 = Instant::now();
    while child.try_wait().expect("waits").is_none() {
        if t0.elapsed() > Duration::from_secs(secs) {
            child.kill().ok();
            panic!("graspforge {args:?} did not finish within {secs} s");
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    child.wait_with_output().expect("output")
}

#[cfg(unix)]
#[test]
fn link_loops_and_linked_duplicates_ingest_each_real_mesh_once() {
    use std::os::unix::fs::symlink;
    let dir = tempfile::tempdir().unwrap();
    let m = dir.path().join("meshes");
    std::fs::create_dir_all(m.join("sub")).unwrap();
    std::fs::write(m.join("box.stl"), box_stl([0.02, 0.03, 0.04], [0.0; 3])).unwrap();
    std::fs::write(m.join("sub/cube.stl"), box_stl([0.03; 3], [0.0; 3])).unwrap();
    // Two links back to the folder itself (a walk that follows them never ends), a link to a
    // sibling folder, and a link to a file.
    symlink(".", m.join("a")).unwrap();
    symlink(".", m.join("b")).unwrap();
    symlink("sub", m.join("again")).unwrap();
    symlink("box.stl", m.join("same.stl")).unwrap();
    let r = folder_recipe(dir.path(), &m);
    let args = [
        "run",
        r.to_str().unwrap(),
        "--store",
        "s",
        "--quiet",
        "--until",
        "objects",
    ];
    let o = gf_within(dir.path(), &args, 60);
    assert_eq!(code(&o), 0, "{}", text(&o));
    let s = dir.path().join("s");
    let mut ids: Vec<String> = strings(&read_table(&s, "objects"), "object_id")
        .into_iter()
        .flatten()
        .collect();
    ids.sort();
    assert_eq!(ids, ["box", "sub/cube"], "each real mesh once");
    let rejects = read_table(&s, "rejects");
    let got: Vec<(Option<String>, Option<String>)> = strings(&rejects, "item")
        .into_iter()
        .zip(strings(&rejects, "reason"))
        .collect();
    assert_eq!(
        got,
        [(Some("same".to_string()), Some("duplicate_file".to_string()))],
        "the linked file is named as a duplicate of box"
    );
    // Without following links, the linked file is not seen at all.
    let off = format!(
        "{}\nfollow_links = false\n",
        std::fs::read_to_string(&r).unwrap()
    );
    let r2 = write(dir.path(), "nolinks.toml", &off);
    let o = gf_within(
        dir.path(),
        &[
            "run",
            r2.to_str().unwrap(),
            "--store",
            "s2",
            "--quiet",
            "--until",
            "objects",
        ],
        60,
    );
    assert_eq!(code(&o), 0, "{}", text(&o));
    assert!(
        read_table(&dir.path().join("s2"), "rejects")
            .iter()
            .all(|b| b.num_rows() == 0)
    );
}

#[test]
fn a_binary_stl_whose_size_disagrees_with_its_header_is_truncated_file() {
    let dir = tempfile::tempdir().unwrap();
    let m = dir.path().join("meshes");
    std::fs::create_dir_all(&m).unwrap();
    std::fs::write(m.join("good.stl"), box_stl([0.02; 3], [0.0; 3])).unwrap();
    // A closed box (12 triangles) whose header says 3: read as 3 triangles it would be an
    // open surface with a wrong mass.
    let mut lying = box_stl([0.02; 3], [0.0; 3]);
    lying[80..84].copy_from_slice(&3u32.to_le_bytes());
    std::fs::write(m.join("lying.stl"), &lying).unwrap();
    // And one cut short in its last triangle.
    let full = box_stl([0.02; 3], [0.0; 3]);
    std::fs::write(m.join("short.stl"), &full[..full.len() - 20]).unwrap();
    let o = ingest(dir.path(), &m);
    assert_eq!(code(&o), 0, "{}", text(&o));
    let rejects = read_table(&dir.path().join("s"), "rejects");
    let mut got: Vec<(Option<String>, Option<String>)> = strings(&rejects, "item")
        .into_iter()
        .zip(strings(&rejects, "reason"))
        .collect();
    got.sort();
    let r = |i: &str| (Some(i.to_string()), Some("truncated_file".to_string()));
    assert_eq!(got, [r("lying"), r("short")]);
}

#[test]
fn a_set_with_no_accepted_object_fails_the_run_with_the_reasons() {
    let dir = tempfile::tempdir().unwrap();
    let m = dir.path().join("meshes");
    std::fs::create_dir_all(&m).unwrap();
    std::fs::write(m.join("flat.stl"), box_stl([0.03, 0.03, 0.0], [0.0; 3])).unwrap();
    std::fs::write(m.join("garbage.stl"), b"not a mesh at all").unwrap();
    let o = ingest(dir.path(), &m);
    assert_eq!(code(&o), 1, "an empty dataset is a failure: {}", text(&o));
    let t = text(&o);
    assert!(
        t.contains("none of the 2 objects was accepted") && t.contains("rejects"),
        "{t}"
    );
}

/// A mesh that is not a closed manifold is flagged with a reason and filled, or rejected when
/// no fill seals it: two boxes that share only an edge are `non_manifold` (that edge has four
/// triangles), a box whose top face is detached and 2% smaller (a 0.4 mm gap all round) is
/// `open`, both take their mass from the voxel fill, a box missing a whole face is rejected as
/// `open_unfillable`, and a whole box is `closed` with exact mesh mass.
#[test]
fn non_manifold_and_open_meshes_are_flagged_with_a_reason() {
    use graspforge_datasets::builtin::cuboid;
    use graspforge_datasets::mesh::write_stl;
    let dir = tempfile::tempdir().unwrap();
    let m = dir.path().join("meshes");
    std::fs::create_dir_all(&m).unwrap();
    let boxed = |c: [f64; 3]| -> (Vec<[f64; 3]>, Vec<[u32; 3]>) {
        let b = cuboid(0.02, 0.02, 0.02);
        let v = b
            .vertices
            .iter()
            .map(|p| [p[0] + c[0], p[1] + c[1], p[2] + c[2]])
            .collect();
        (v, b.triangles.iter().map(|t| t.map(|i| i as u32)).collect())
    };
    let (mut v, mut t) = boxed([0.0; 3]);
    let (v2, t2) = boxed([0.04, 0.04, 0.0]);
    let off = v.len() as u32;
    v.extend(v2);
    t.extend(t2.iter().map(|tri| tri.map(|i| i + off)));
    std::fs::write(m.join("bowtie.stl"), write_stl(&v, &t)).unwrap();
    let (v, mut t) = boxed([0.0; 3]);
    t.truncate(t.len() - 2);
    std::fs::write(m.join("holed.stl"), write_stl(&v, &t)).unwrap();
    let (mut v, mut t) = boxed([0.0; 3]);
    let n = v.len() as u32;
    for i in 0..n as usize {
        let p = v[i];
        v.push([p[0] * 0.98, p[1] * 0.98, p[2]]);
    }
    for tri in t.iter_mut() {
        if tri.iter().all(|&i| v[i as usize][2] > 0.0) {
            *tri = tri.map(|i| i + n);
        }
    }
    std::fs::write(m.join("open.stl"), write_stl(&v, &t)).unwrap();
    let (v, t) = boxed([0.0; 3]);
    std::fs::write(m.join("closed.stl"), write_stl(&v, &t)).unwrap();
    let o = ingest(dir.path(), &m);
    assert_eq!(code(&o), 0, "{}", text(&o));
    let objects = read_table(&dir.path().join("s"), "objects");
    let mut got: Vec<(Option<String>, Option<String>, bool)> = Vec::new();
    let mut sources = Vec::new();
    for b in &objects {
        let ids = strings(std::slice::from_ref(b), "object_id");
        let src = strings(std::slice::from_ref(b), "mass_source");
        sources.extend(ids.into_iter().zip(src));
        let manifold = b
            .column_by_name("manifold")
            .unwrap()
            .as_any()
            .downcast_ref::<arrow_array::BooleanArray>()
            .unwrap();
        let ids = strings(std::slice::from_ref(b), "object_id");
        let topo = strings(std::slice::from_ref(b), "topology");
        for i in 0..b.num_rows() {
            got.push((ids[i].clone(), topo[i].clone(), manifold.value(i)));
        }
    }
    got.sort();
    let row = |id: &str, t: &str, m: bool| (Some(id.to_string()), Some(t.to_string()), m);
    assert_eq!(
        got,
        [
            row("bowtie", "non_manifold", false),
            row("closed", "closed", true),
            row("open", "open", true)
        ]
    );
    sources.sort();
    let src = |id: &str, m: &str| (Some(id.to_string()), Some(m.to_string()));
    assert_eq!(
        sources,
        [
            src("bowtie", "voxel_fill"),
            src("closed", "mesh"),
            src("open", "voxel_fill")
        ]
    );
    let rejects = read_table(&dir.path().join("s"), "rejects");
    let got: Vec<(Option<String>, Option<String>)> = strings(&rejects, "item")
        .into_iter()
        .zip(strings(&rejects, "reason"))
        .collect();
    assert_eq!(got, [src("holed", "open_unfillable")]);
}
