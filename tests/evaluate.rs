//! Stages `evaluate` and `eval_summary` and `graspforge infer` through the real binary: a tiny
//! recipe is generated, trained and evaluated at 1 and at 2 threads (the same `evaluations`
//! bytes); the summary agrees with the rows it summarises; `infer` reads a cloud of the store,
//! a PLY written by trimesh, and refuses broken clouds with exit 2, naming the field.

mod common;
use common::*;

use arrow_array::Array;
use arrow_array::cast::AsArray;
use arrow_array::types::{Float64Type, UInt32Type};

const RECIPE: &str = EVAL_RECIPE;

fn strings(b: &arrow_array::RecordBatch, n: &str) -> Vec<String> {
    let c = b.column_by_name(n).unwrap().as_string::<i32>();
    (0..b.num_rows()).map(|i| c.value(i).to_string()).collect()
}

fn u32s(b: &arrow_array::RecordBatch, n: &str) -> Vec<u32> {
    let c = b.column_by_name(n).unwrap().as_primitive::<UInt32Type>();
    (0..b.num_rows()).map(|i| c.value(i)).collect()
}

#[test]
fn evaluation_is_thread_count_deterministic_and_its_summary_adds_up() {
    let dir = tempfile::tempdir().unwrap();
    let r = write(dir.path(), "eval.toml", RECIPE);
    let r = r.to_str().unwrap();
    for (store, threads) in [("s1", "1"), ("s2", "2")] {
        let o = gf(
            dir.path(),
            &["run", r, "--store", store, "--quiet", "--threads", threads],
        );
        assert_eq!(code(&o), 0, "{}", text(&o));
    }
    let (s1, s2) = (dir.path().join("s1"), dir.path().join("s2"));
    let files = |s: &std::path::Path| -> Vec<(String, Vec<u8>)> {
        stage_files(s)
            .into_iter()
            .filter(|(p, _)| p.contains("stages/evaluate/") || p.contains("stages/eval_summary/"))
            .collect()
    };
    let (f1, f2) = (files(&s1), files(&s2));
    assert!(
        f1.len() >= 4,
        "{:?}",
        f1.iter().map(|f| &f.0).collect::<Vec<_>>()
    );
    assert_eq!(f1, f2, "the evaluation differs between 1 and 2 threads");

    // Every (cloud, method) of the AP task, and both clutter scenes for each method.
    let clouds = read_batches(&s1, "evaluate", "evaluation_clouds");
    let grasps = read_batches(&s1, "evaluate", "evaluations");
    let mut seen = std::collections::BTreeSet::new();
    let (mut ap_clouds, mut clutter_rounds) = (0, 0);
    for b in &clouds {
        let (task, method, scene) = (
            strings(b, "task"),
            strings(b, "method"),
            strings(b, "scene_id"),
        );
        let (kept, executed) = (u32s(b, "kept"), u32s(b, "executed"));
        for i in 0..b.num_rows() {
            seen.insert((task[i].clone(), method[i].clone()));
            if task[i] == "ap" {
                ap_clouds += 1;
                // The top 10% of the kept grasps, at least one when there is any.
                let want = if kept[i] == 0 {
                    0
                } else {
                    (kept[i] as f64 * 0.1).ceil().max(1.0) as u32
                };
                assert_eq!(executed[i], want, "{} {}", scene[i], method[i]);
            } else {
                clutter_rounds += 1;
                assert!(executed[i] <= 1);
            }
        }
    }
    for t in ["ap", "clutter"] {
        for m in ["model", "gpd", "random"] {
            assert!(
                seen.contains(&(t.to_string(), m.to_string())),
                "no {t} rows for {m}: {seen:?}"
            );
        }
    }
    assert!(
        ap_clouds >= 6 && clutter_rounds >= 6,
        "{ap_clouds} {clutter_rounds}"
    );
    // Each executed grasp row: an outcome of the tug trial or `no_target`, success iff success,
    // and a target exactly when something was between the fingers.
    let trial_outcomes = graspforge_schemas::simulations::OUTCOMES;
    let mut executed_rows = 0;
    for b in &grasps {
        let outcome = strings(b, "outcome");
        let success = b.column_by_name("success").unwrap().as_boolean().clone();
        let target = b.column_by_name("target_instance").unwrap().clone();
        for i in 0..b.num_rows() {
            executed_rows += 1;
            assert!(
                outcome[i] == "no_target" || trial_outcomes.contains(&outcome[i].as_str()),
                "{}",
                outcome[i]
            );
            assert_eq!(success.value(i), outcome[i] == "success");
            assert_eq!(target.is_null(i), outcome[i] == "no_target");
        }
    }
    assert!(executed_rows > 0);

    // The summary's model AP Top-1 per split and cloud kind, recomputed from the rows: per
    // cloud the rank-0 grasp's success (0 when nothing was kept), averaged.
    let mut per: std::collections::BTreeMap<(String, String), Vec<f64>> = Default::default();
    let mut top1: std::collections::BTreeMap<(String, u32), bool> = Default::default();
    for b in &grasps {
        let (scene, task, method, rank) = (
            strings(b, "scene_id"),
            strings(b, "task"),
            strings(b, "method"),
            u32s(b, "rank"),
        );
        let cloud = u32s(b, "cloud_id");
        let success = b.column_by_name("success").unwrap().as_boolean().clone();
        for i in 0..b.num_rows() {
            if task[i] == "ap" && method[i] == "model" && rank[i] == 0 {
                top1.insert((scene[i].clone(), cloud[i]), success.value(i));
            }
        }
    }
    for b in &clouds {
        let (scene, task, method, split, kind) = (
            strings(b, "scene_id"),
            strings(b, "task"),
            strings(b, "method"),
            strings(b, "split"),
            strings(b, "cloud_kind"),
        );
        let cloud = u32s(b, "cloud_id");
        for i in 0..b.num_rows() {
            if task[i] == "ap" && method[i] == "model" {
                let ok = top1
                    .get(&(scene[i].clone(), cloud[i]))
                    .copied()
                    .unwrap_or(false);
                per.entry((split[i].clone(), kind[i].clone()))
                    .or_default()
                    .push(ok as u8 as f64);
            }
        }
    }
    let summary = read_batches(&s1, "eval_summary", "evaluation_summary");
    let mut checked = 0;
    for b in &summary {
        let (task, method, split, kind, metric) = (
            strings(b, "task"),
            strings(b, "method"),
            strings(b, "split"),
            strings(b, "cloud_kind"),
            strings(b, "metric"),
        );
        let value = b
            .column_by_name("value")
            .unwrap()
            .as_primitive::<Float64Type>()
            .clone();
        for i in 0..b.num_rows() {
            if !value.is_null(i) {
                assert!((0.0..=100.0).contains(&value.value(i)));
            }
            if task[i] == "ap" && method[i] == "model" && metric[i] == "top1" {
                let v = &per[&(split[i].clone(), kind[i].clone())];
                let want = 100.0 * v.iter().sum::<f64>() / v.len() as f64;
                assert!(
                    (value.value(i) - want).abs() < 1e-9,
                    "{} {}: {} vs {want}",
                    split[i],
                    kind[i],
                    value.value(i)
                );
                checked += 1;
            }
        }
    }
    assert!(checked >= 2, "model AP Top-1 rows: {checked}");

    // eval-report: the table, JSON and the chart.
    let o = gf(
        dir.path(),
        &["eval-report", "--store", "s1", "--out", "rep"],
    );
    assert_eq!(code(&o), 0, "{}", text(&o));
    assert!(
        text(&o).contains("Top-1") && text(&o).contains("GSR"),
        "{}",
        text(&o)
    );
    let png = std::fs::read(dir.path().join("rep/evaluation.png")).unwrap();
    assert_eq!(&png[1..4], b"PNG");
    let j = json(&gf(dir.path(), &["eval-report", "--store", "s1", "--json"]));
    assert!(j["metrics"].as_array().unwrap().len() >= 8, "{j}");
    // The audit's HTML report carries the same chart and table.
    let o = gf(
        dir.path(),
        &[
            "audit",
            "--store",
            "s1",
            "--robustness",
            "0",
            "--html",
            "audit",
        ],
    );
    assert_eq!(code(&o), 0, "{}", text(&o));
    let html = std::fs::read_to_string(dir.path().join("audit/index.html")).unwrap();
    assert!(html.contains("src=\"evaluation.png\"") && html.contains("<h2>Evaluation</h2>"));
    assert_eq!(
        &std::fs::read(dir.path().join("audit/evaluation.png")).unwrap()[1..4],
        b"PNG"
    );

    infer_reads_store_and_outside_clouds_and_refuses_broken_ones(dir.path());
}

fn infer_reads_store_and_outside_clouds_and_refuses_broken_ones(dir: &std::path::Path) {
    // A test scene's merged cloud of the store.
    let scene = {
        let b = &read_batches(&dir.join("s1"), "evaluate", "evaluation_clouds")[0];
        strings(b, "scene_id")[0].clone()
    };
    let scene = if scene.starts_with("clutter") {
        "0000".to_string()
    } else {
        scene
    };
    let o = gf(
        dir,
        &[
            "infer",
            "--model",
            "s1",
            "--scene",
            &scene,
            "--out",
            "g.parquet",
            "--min-score",
            "0",
            "--json",
        ],
    );
    assert_eq!(code(&o), 0, "{}", text(&o));
    let j = json(&o);
    let f = std::fs::File::open(dir.join("g.parquet")).unwrap();
    let rows: usize = parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder::try_new(f)
        .unwrap()
        .build()
        .unwrap()
        .map(|b| b.unwrap().num_rows())
        .sum();
    assert_eq!(rows as u64, j["grasps"].as_u64().unwrap());

    // Broken clouds: exit 2, the file and the field named, no output written.
    let bad = [
        (
            "nonormals.ply",
            "ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\nproperty float z\nend_header\n0 0 0\n",
            "nx",
        ),
        (
            "empty.ply",
            "ply\nformat ascii 1.0\nelement vertex 0\nproperty float x\nproperty float y\nproperty float z\nproperty float nx\nproperty float ny\nproperty float nz\nend_header\n",
            "zero points",
        ),
    ];
    // A binary PLY (ASCII has no NaN) whose second point has a NaN coordinate.
    let mut nan = b"ply\nformat binary_little_endian 1.0\nelement vertex 2\nproperty float x\nproperty float y\nproperty float z\nproperty float nx\nproperty float ny\nproperty float nz\nend_header\n".to_vec();
    for v in [
        0.0f32,
        0.0,
        0.0,
        0.0,
        0.0,
        1.0,
        0.0,
        f32::NAN,
        0.0,
        0.0,
        0.0,
        1.0,
    ] {
        nan.extend(v.to_le_bytes());
    }
    std::fs::write(dir.join("nan.ply"), nan).unwrap();
    let bad = bad.iter().map(|(n, b, s)| (*n, Some(*b), *s)).chain([(
        "nan.ply",
        None,
        "points: point 1 has a non-finite",
    )]);
    for (name, body, says) in bad {
        if let Some(body) = body {
            write(dir, name, body);
        }
        let out = format!("{name}.json");
        let o = gf(dir, &["infer", "--model", "s1", name, "--out", &out]);
        assert_eq!(code(&o), 2, "{name}: {}", text(&o));
        assert!(
            text(&o).contains(name) && text(&o).contains(says),
            "{name}: {}",
            text(&o)
        );
        assert!(!dir.join(&out).exists());
    }

    // A PLY made by an outside tool: trimesh writes a sphere's vertices with their normals.
    let Some(py) = python() else { return };
    let script = "import sys, trimesh\n\
                  m = trimesh.creation.icosphere(subdivisions=4, radius=0.04)\n\
                  m.apply_translation([0.0, 0.0, 0.04])\n\
                  open(sys.argv[1], 'wb').write(trimesh.exchange.ply.export_ply(m, vertex_normal=True))\n\
                  import numpy as np\n\
                  p = m.vertices.copy(); p[3, 1] = np.nan\n\
                  np.savez(sys.argv[2], points=p, normals=m.vertex_normals)\n";
    let o = std::process::Command::new(&py)
        .args(["-c", script, "sphere.ply", "nan.npz"])
        .current_dir(dir)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", text(&o));
    let o = gf(
        dir,
        &[
            "infer",
            "--model",
            "s1",
            "sphere.ply",
            "--out",
            "sphere.json",
            "--min-score",
            "0",
            "--json",
        ],
    );
    assert_eq!(code(&o), 0, "{}", text(&o));
    let grasps: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.join("sphere.json")).unwrap()).unwrap();
    let g = grasps.as_array().unwrap();
    assert!(!g.is_empty(), "no grasp on a 8 cm sphere: {}", text(&o));
    for x in g {
        let q: Vec<f64> = x["orientation"]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_f64().unwrap())
            .collect();
        assert!((q.iter().map(|v| v * v).sum::<f64>() - 1.0).abs() < 1e-4);
    }
    let o = gf(
        dir,
        &["infer", "--model", "s1", "nan.npz", "--out", "n.json"],
    );
    assert_eq!(code(&o), 2, "{}", text(&o));
    assert!(
        text(&o).contains("nan.npz") && text(&o).contains("points: point 3"),
        "{}",
        text(&o)
    );
}
