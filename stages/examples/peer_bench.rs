//! The side-by-side benchmark's Rust half: writes the inputs of `graspforge_stages::fixtures`
//! to DIR (raw little-endian arrays listed in `inputs.json`, which `bench/peers/*.py` read),
//! times graspforge on them and writes `ours.json`. `scripts/bench.sh` runs it, then the peers
//! on the same files, and prints the table.
//!
//!   cargo run --release -p graspforge-stages --example peer_bench -- DIR [--quick]
//!       [--only rays,fps,collision,trials]
//!
//! Every figure is the median over repetitions, and each repetition repeats its call until it
//! has run for at least `MIN_REP_SECS`, so a figure of a few milliseconds is not one
//! scheduler tick's noise (`bench/peers/common.py` times the peers the same way).

use std::collections::BTreeMap;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::Instant;

use graspforge_stages::centres::{fps, fps_bucketed};
use graspforge_stages::collision::{Scene, Solid, check};
use graspforge_stages::common::camera::Camera;
use graspforge_stages::common::geometry::SceneGeometry;
use graspforge_stages::fixtures;
use graspforge_stages::simulate::{SimulateParams, probe};
use graspforge_stages::trial::{GripperModel, NoObserver, Procedure, run};
use parry3d::math::Vector as Vec3;
use serde_json::{Value, json};

struct Out {
    dir: PathBuf,
    manifest: BTreeMap<String, Value>,
}

impl Out {
    fn put<T: Copy>(&mut self, name: &str, dtype: &str, shape: &[usize], data: &[T]) {
        assert_eq!(shape.iter().product::<usize>(), data.len(), "{name}");
        let bytes = unsafe {
            std::slice::from_raw_parts(data.as_ptr() as *const u8, std::mem::size_of_val(data))
        };
        let file = format!("{name}.bin");
        std::fs::write(self.dir.join(&file), bytes).expect("write an input");
        self.manifest.insert(
            name.to_string(),
            json!({"file": file, "dtype": dtype, "shape": shape}),
        );
    }
}

/// The least time one repetition runs its call for, s.
const MIN_REP_SECS: f64 = 0.25;

/// The median over `reps` repetitions of the time of one call of `f`, in seconds; each
/// repetition calls `f` until `MIN_REP_SECS` have passed and divides by the calls.
fn median_secs(reps: usize, mut f: impl FnMut()) -> f64 {
    let mut t: Vec<f64> = (0..reps)
        .map(|_| {
            let s = Instant::now();
            let mut calls = 0u32;
            while calls == 0 || s.elapsed().as_secs_f64() < MIN_REP_SECS {
                f();
                calls += 1;
            }
            s.elapsed().as_secs_f64() / calls as f64
        })
        .collect();
    t.sort_by(f64::total_cmp);
    t[reps / 2]
}

fn pool(threads: usize) -> rayon::ThreadPool {
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .expect("a thread pool")
}

/// Every pixel's ray (origin, direction), row-major, as `render` casts them.
fn rays(cam: &Camera) -> Vec<f32> {
    let mut out = Vec::with_capacity((cam.width * cam.height * 6) as usize);
    for v in 0..cam.height {
        for u in 0..cam.width {
            let r = cam.ray(u, v);
            out.extend(r.origin.to_array());
            out.extend(r.dir.to_array());
        }
    }
    out
}

fn put_mesh(o: &mut Out, name: &str, scene: &SceneGeometry) {
    // Each instance's triangles in the world frame, with (first vertex, vertices, first
    // triangle, triangles) per instance.
    let (mut v, mut t, mut ranges) = (Vec::new(), Vec::new(), Vec::new());
    for inst in &scene.instances {
        let v0 = v.len() / 3;
        let t0 = t.len() / 3;
        for p in inst.mesh.vertices() {
            v.extend((inst.pose * *p).to_array());
        }
        for tri in inst.mesh.indices() {
            t.extend(tri.iter().map(|i| i + v0 as u32));
        }
        let n_v = inst.mesh.vertices().len();
        let n_t = inst.mesh.indices().len();
        ranges.extend([v0 as u32, n_v as u32, t0 as u32, n_t as u32, inst.id]);
    }
    o.put(&format!("{name}_vertices"), "<f4", &[v.len() / 3, 3], &v);
    o.put(&format!("{name}_triangles"), "<u4", &[t.len() / 3, 3], &t);
    o.put(
        &format!("{name}_instances"),
        "<u4",
        &[ranges.len() / 5, 5],
        &ranges,
    );
}

fn ray_figures(scene: &SceneGeometry, cam: &Camera, reps: usize) -> Value {
    let n = (cam.width * cam.height) as f64;
    let hits = scene.render(cam);
    let on_mesh = hits.iter().flatten().filter(|h| h.instance != 0).count();
    let on_table = hits.iter().flatten().filter(|h| h.instance == 0).count();
    let mut out = json!({"rays": n, "hits_mesh": on_mesh, "hits_table": on_table});
    for threads in [1, 2] {
        let p = pool(threads);
        let s = median_secs(reps, || {
            std::hint::black_box(p.install(|| scene.render(cam)));
        });
        out[format!("mrays_per_s_{threads}t")] = json!(n / s / 1e6);
    }
    out
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let usage = "usage: peer_bench DIR [--quick] [--only rays,fps,collision,trials]";
    let dir = PathBuf::from(args.first().expect(usage));
    let quick = args.iter().any(|a| a == "--quick");
    let sections = ["rays", "fps", "collision", "trials"];
    let only: Vec<String> = match args.iter().position(|a| a == "--only") {
        Some(i) => args
            .get(i + 1)
            .expect(usage)
            .split(',')
            .map(str::to_string)
            .collect(),
        None => sections.iter().map(|s| s.to_string()).collect(),
    };
    if let Some(bad) = only.iter().find(|s| !sections.contains(&s.as_str())) {
        panic!("peer_bench: --only takes {}, not {bad}", sections.join(","));
    }
    let runs = |s: &str| only.iter().any(|o| o == s);
    let reps = if quick { 1 } else { 5 };
    std::fs::create_dir_all(&dir).expect("create DIR");
    let mut o = Out {
        dir: dir.clone(),
        manifest: BTreeMap::new(),
    };
    let mut ours = serde_json::Map::new();
    let one = pool(1);
    let clutter = fixtures::clutter();
    let gripper = fixtures::fetch();
    let mut boxes: Vec<Value> = Vec::new();
    let mut trial = Value::Null;

    // Ray casting: the torus, and the clutter scene from the released top camera.
    if runs("rays") {
        eprintln!("rays…");
        let (torus, cam) = fixtures::torus_view();
        let geometry = clutter.geometry();
        let top = fixtures::Clutter::top_camera();
        for (name, scene, cam) in [("torus", &torus, &cam), ("clutter", &geometry, &top)] {
            put_mesh(&mut o, name, scene);
            let n = (cam.width * cam.height) as usize;
            o.put(&format!("{name}_rays"), "<f4", &[n, 6], &rays(cam));
            ours.insert(format!("rays_{name}"), ray_figures(scene, cam, reps));
        }
    }

    // Exact FPS: 1,024 picks from 100k points, starting at point 0.
    if runs("fps") {
        eprintln!("fps…");
        let (x, y, z) = fixtures::fps_points(100_000);
        let xyz: Vec<f32> = (0..x.len()).flat_map(|i| [x[i], y[i], z[i]]).collect();
        o.put("fps_points", "<f4", &[x.len(), 3], &xyz);
        let picks = fps(&x, &y, &z, 1024, 0);
        let s = median_secs(reps, || {
            std::hint::black_box(one.install(|| fps(&x, &y, &z, 1024, 0)));
        });
        o.put("fps_ours", "<u4", &[picks.len()], &picks);
        ours.insert("fps_exact".into(), json!({"k": 1024, "ms": s * 1e3}));
        // The bucketed FPS the `centres` stage uses: the same picks, fewer distance updates.
        let same = fps_bucketed(&x, &y, &z, 1024, 0) == picks;
        let s = median_secs(reps, || {
            std::hint::black_box(one.install(|| fps_bucketed(&x, &y, &z, 1024, 0)));
        });
        ours.insert(
            "fps_bucketed".into(),
            json!({"k": 1024, "ms": s * 1e3, "same_as_exact": same}),
        );
    }

    // Four-box gripper checks against the torus.
    if runs("collision") {
        eprintln!("collision…");
        let mesh = graspforge_stages::inputs::trimesh(&fixtures::torus_mesh()).unwrap();
        let cscene = Scene {
            solids: vec![Solid::new(
                1,
                std::sync::Arc::new(mesh),
                fixtures::collision_torus_pose(),
            )],
            table_half: 0.6,
        };
        let poses = fixtures::collision_poses();
        // Translation, then the rotation as a quaternion x, y, z, w (gripper to world).
        let pq: Vec<f32> = poses
            .iter()
            .flat_map(|p| {
                let mut v = p.translation.to_array().to_vec();
                v.extend(p.rotation.to_array());
                v
            })
            .collect();
        o.put("collision_poses", "<f4", &[poses.len(), 7], &pq);
        let cv: Vec<f32> = fixtures::torus_mesh()
            .vertices
            .iter()
            .flat_map(|v| {
                (fixtures::collision_torus_pose()
                    * Vec3::new(v[0] as f32, v[1] as f32, v[2] as f32))
                .to_array()
            })
            .collect();
        let ct: Vec<u32> = fixtures::torus_mesh()
            .triangles
            .iter()
            .flat_map(|t| t.map(|i| i as u32))
            .collect();
        o.put("collision_vertices", "<f4", &[cv.len() / 3, 3], &cv);
        o.put("collision_triangles", "<u4", &[ct.len() / 3, 3], &ct);
        let verdicts: Vec<u8> = poses
            .iter()
            .map(|p| check(&cscene, 1, &gripper, p, 4).pass as u8)
            .collect();
        o.put("collision_ours", "|u1", &[verdicts.len()], &verdicts);
        let s = median_secs(reps, || {
            std::hint::black_box(
                poses
                    .iter()
                    .filter(|p| check(&cscene, 1, &gripper, p, 4).pass)
                    .count(),
            );
        });
        ours.insert(
            "collision".into(),
            json!({"checks": poses.len(), "checks_per_s": poses.len() as f64 / s,
               "passes": verdicts.iter().filter(|v| **v == 1).count()}),
        );
        boxes = gripper
        .boxes
        .iter()
        .map(|b| json!({"name": b.name, "role": format!("{:?}", b.role).to_lowercase(), "size": b.size, "centre": b.centre}))
        .collect();
    }

    // Grasp trials: the full single-cube trial and one top-down grasp per clutter object.
    if runs("trials") {
        eprintln!("trials…");
        let g = GripperModel::from_gripper(&gripper).unwrap();
        let tp = SimulateParams::default();
        // The clutter trials are the speed probe's workload, which `simulate` times in every
        // shard: the bench's "ours" and a run's probe figure are the same measurement.
        let mut outcomes = BTreeMap::new();
        let mut steps = 0u64;
        for r in probe::run_workload() {
            steps += r.steps as u64;
            *outcomes.entry(r.outcome.name().to_string()).or_insert(0u32) += 1;
        }
        let trials = probe::workload_trials();
        // The same grasps, for PyBullet's side below.
        let grasps = probe::workload_grasps();
        let s = median_secs(reps.min(3), || {
            std::hint::black_box(probe::run_workload());
        });
        let single = fixtures::single_cube();
        let cube_pose = fixtures::top_down(0.0, 0.0, 0.05);
        let cube = || {
            run(
                &single,
                1,
                &g,
                &cube_pose,
                Procedure::Tug,
                &tp,
                &mut NoObserver,
            )
        };
        let r1 = cube().unwrap();
        let s1 = median_secs(reps, || {
            std::hint::black_box(cube());
        });
        ours.insert(
        "trials".into(),
        json!({"clutter_trials": trials, "clutter_ms_per_trial": s * 1e3 / trials as f64,
               "clutter_steps_per_trial": steps as f64 / trials as f64,
               "clutter_outcomes": outcomes,
               "single_ms": s1 * 1e3, "single_steps": r1.steps, "single_outcome": r1.outcome.name()}),
    );
        // The trial scene for PyBullet: convex parts per body (object frame), poses, masses.
        let (mut hv, mut hr, mut bodies) = (Vec::new(), Vec::new(), Vec::new());
        for (id, i, pose) in &clutter.placed {
            let b = &clutter.objects[*i].body;
            for h in &b.hulls {
                hr.extend([
                    bodies.len() as u32 / 9,
                    (hv.len() / 3) as u32,
                    h.len() as u32,
                ]);
                for p in h {
                    hv.extend(p.to_array());
                }
            }
            bodies.extend(pose.translation.to_array());
            bodies.extend(pose.rotation.to_array());
            bodies.extend([b.mass as f32, *id as f32]);
        }
        o.put("trial_hull_vertices", "<f4", &[hv.len() / 3, 3], &hv);
        o.put("trial_hull_ranges", "<u4", &[hr.len() / 3, 3], &hr);
        o.put("trial_bodies", "<f4", &[bodies.len() / 9, 9], &bodies);
        let gp: Vec<f32> = grasps
            .iter()
            .flat_map(|(t, p)| {
                let mut v = vec![*t as f32];
                v.extend(p.translation.to_array());
                v.extend(p.rotation.to_array());
                v
            })
            .collect();
        o.put("trial_grasps", "<f4", &[grasps.len(), 8], &gp);
        let v3 = |v: Vec3| v.to_array();
        trial = json!({
            "dt": tp.dt, "settle_time": tp.settle_time, "pregrasp_offset": tp.pregrasp_offset,
            "approach_speed": tp.approach_speed, "close_timeout": tp.close_timeout,
            "lift_height": tp.lift_height, "lift_speed": tp.lift_speed,
            "tug_duration": tp.tug_duration, "tug_g": tp.tug_g, "rise_tolerance": tp.rise_tolerance,
            "friction": 0.5, "table_half": 0.6, "table_friction": 0.5,
            "palm": g.palm.iter().map(|(h, c)| json!({"half": v3(*h), "centre": v3(*c)})).collect::<Vec<_>>(),
            "fingers": g.fingers.iter().map(|(h, c, d)| json!({"half": v3(*h), "centre": v3(*c), "closing": v3(*d)})).collect::<Vec<_>>(),
            "finger_force": g.finger_force, "closing_speed": g.closing_speed,
            "finger_mass": g.finger_mass, "finger_friction": g.finger_friction, "stroke": g.stroke,
            "grip_force_per_weight": tp.grip_force_per_weight,
            "grip_compliance": tp.grip_compliance,
            "single": {"half": 0.025, "mass": 0.1, "friction": 1.0, "grasp": [0.0, 0.0, 0.02]},
        });
    }
    let inputs = json!({"arrays": o.manifest, "gripper_boxes": boxes, "trial": trial,
                        "table_half": 0.6, "fps_k": 1024});
    write_json(&dir.join("inputs.json"), &inputs);
    write_json(&dir.join("ours.json"), &Value::Object(ours));
    eprintln!("wrote {}", dir.display());
}

fn write_json(p: &Path, v: &Value) {
    let mut f = std::fs::File::create(p).expect("create a JSON file");
    f.write_all(serde_json::to_string_pretty(v).unwrap().as_bytes())
        .unwrap();
}
