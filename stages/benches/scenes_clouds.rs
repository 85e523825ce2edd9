//! Scene assembly (scenes/s at 10 objects), ray casting (rays/s on a 10k-triangle mesh at
//! 640×480) and four-box gripper checks (checks/s against a 10k-triangle mesh; python-fcl does
//! ~16.6k/s on this machine).
//!
//!   cargo bench -p graspforge-stages --bench scenes_clouds

use std::sync::Arc;
use std::time::Duration;

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use graspforge_datasets::builtin;
use graspforge_datasets::process::{Material, ProcessOptions, process};
use graspforge_stages::common::bodies::Body;
use graspforge_stages::common::camera::Camera;
use graspforge_stages::common::geometry::{Instance, SceneGeometry};
use graspforge_stages::common::gripper_frame::gripper_rotation;
use graspforge_stages::scenes::{ScenesParams, assemble};
use parry3d::math::{Pose, Vector as Vec3};
use parry3d::shape::TriMesh;

fn bodies(n: usize) -> Vec<(String, Option<Arc<Body>>)> {
    (0..n)
        .map(|i| {
            let kind = builtin::KINDS[i % builtin::KINDS.len()];
            let spec = builtin::draw(kind, 100 + i as u64).unwrap();
            let p = process(
                kind,
                &builtin::mesh(&spec),
                Material {
                    scale: 1.0,
                    density: 50.0,
                },
                &ProcessOptions::default(),
            )
            .unwrap();
            let hulls = p
                .hulls
                .iter()
                .map(|h| {
                    h.vertices
                        .iter()
                        .map(|v| Vec3::new(v[0], v[1], v[2]))
                        .collect()
                })
                .collect();
            (
                kind.to_string(),
                Some(Arc::new(Body {
                    mass: p.mass,
                    inertia: p.inertia,
                    friction: 0.5,
                    hulls,
                })),
            )
        })
        .collect()
}

fn assembly(c: &mut Criterion) {
    let inst = bodies(10);
    let params = ScenesParams::default();
    let a = assemble(&params, 1, &inst).unwrap();
    eprintln!("scene of 10 objects: {} steps, {} kept", a.steps, a.kept());
    let mut g = c.benchmark_group("scenes");
    g.sample_size(10).measurement_time(Duration::from_secs(8));
    g.throughput(Throughput::Elements(1));
    g.bench_function("assemble-10-objects", |b| {
        b.iter(|| assemble(&params, 1, &inst).unwrap())
    });
    g.finish();
}

fn raycast(c: &mut Criterion) {
    let m = builtin::torus(0.06, 0.02, 100, 50);
    let mesh = TriMesh::new(
        m.vertices
            .iter()
            .map(|v| Vec3::new(v[0] as f32, v[1] as f32, v[2] as f32))
            .collect(),
        m.triangles.iter().map(|t| t.map(|i| i as u32)).collect(),
    )
    .unwrap();
    assert_eq!(mesh.indices().len(), 10_000);
    let scene = SceneGeometry {
        instances: vec![Instance::new(
            1,
            Arc::new(mesh),
            Pose::from_translation(Vec3::new(0.0, 0.0, 0.03)),
        )],
        table_half: 0.6,
    };
    // 640×480 close over the torus, so most rays hit the mesh (the rest: its hole and the table).
    let cam = Camera::look_at(
        Vec3::new(0.0, 0.02, 0.13),
        Vec3::new(0.0, 0.0, 0.03),
        (640, 480, 500.0, 500.0, 320.0, 240.0),
    );
    let hits = scene
        .render(&cam)
        .iter()
        .filter(|h| h.is_some_and(|h| h.instance == 1))
        .count();
    eprintln!("torus: {hits} of {} rays hit the mesh", 640 * 480);
    let mut g = c.benchmark_group("raycast");
    g.sample_size(10).measurement_time(Duration::from_secs(8));
    g.throughput(Throughput::Elements(640 * 480));
    for threads in [1, 2] {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        g.bench_function(format!("torus-10k-tris-640x480/threads-{threads}"), |b| {
            b.iter(|| pool.install(|| scene.render(&cam)))
        });
    }
    g.finish();
}

fn collision(c: &mut Criterion) {
    use graspforge_datasets::gripper::Gripper;
    use graspforge_stages::collision::{Scene, Solid, check};
    use rand::{Rng, SeedableRng};
    let mesh = graspforge_stages::inputs::trimesh(&builtin::torus(0.06, 0.02, 100, 50)).unwrap();
    let scene = Scene {
        solids: vec![Solid::new(
            1,
            Arc::new(mesh),
            Pose::from_translation(Vec3::new(0.0, 0.0, 0.02)),
        )],
        table_half: 0.6,
    };
    let gripper = Gripper::load("fetch").unwrap();
    // 1,000 candidate poses around the torus: origins within its extent, approaches over the
    // upper hemisphere, any in-plane angle (a realistic mix of passes and collisions).
    let mut r = rand_chacha::ChaCha8Rng::seed_from_u64(3);
    let poses: Vec<Pose> = (0..1000)
        .map(|_| {
            let o = Vec3::new(
                r.random_range(-0.09..0.09),
                r.random_range(-0.09..0.09),
                r.random_range(0.0..0.06),
            );
            let v = Vec3::new(
                r.random_range(-1.0..1.0),
                r.random_range(-1.0..1.0),
                r.random_range(0.2..1.0),
            )
            .normalize();
            Pose::from_parts(
                o,
                gripper_rotation(v, r.random_range(0.0..std::f32::consts::PI)),
            )
        })
        .collect();
    let passes = poses
        .iter()
        .filter(|p| check(&scene, 1, &gripper, p, 4).pass)
        .count();
    eprintln!("collision: {passes} of 1000 poses pass");
    let mut g = c.benchmark_group("collision");
    g.sample_size(10).measurement_time(Duration::from_secs(8));
    g.throughput(Throughput::Elements(poses.len() as u64));
    g.bench_function("four-box-checks-torus-10k-tris/threads-1", |b| {
        b.iter(|| {
            poses
                .iter()
                .filter(|p| check(&scene, 1, &gripper, p, 4).pass)
                .count()
        })
    });
    // The per-scene set-up cost: one solid (BVH reuse, occupancy grid) for the 10k torus.
    let shared = scene.solids[0].mesh.clone();
    g.throughput(Throughput::Elements(1));
    g.bench_function("solid-setup-torus-10k-tris", |b| {
        b.iter(|| Solid::new(1, shared.clone(), Pose::IDENTITY))
    });
    g.finish();
}

/// Grasp trials (`tug`, the default procedure): (a) a 5 cm box alone, grasped from above (a full
/// trial: approach, close, lift, 5 tugs); (b) a 15-object clutter scene, a top-down grasp at
/// the top of each object in turn (a realistic mix of early exits and full trials).
fn simulate(c: &mut Criterion) {
    use graspforge_datasets::gripper::Gripper;
    use graspforge_stages::simulate::{SimulateParams, trial_body};
    use graspforge_stages::trial::{GripperModel, NoObserver, Procedure, TrialScene, run};
    use rapier3d::prelude::SharedShape;
    let g = GripperModel::from_gripper(&Gripper::load("fetch").unwrap()).unwrap();
    let tp = SimulateParams::default();
    let top_down = |x: f32, y: f32, top: f32| {
        Pose::from_parts(Vec3::new(x, y, top - 0.03), gripper_rotation(Vec3::Z, 0.0))
    };
    let mut cube = trial_body(&Body {
        mass: 0.1,
        inertia: [
            1e-4 / 2.4,
            0.0,
            0.0,
            0.0,
            1e-4 / 2.4,
            0.0,
            0.0,
            0.0,
            1e-4 / 2.4,
        ],
        friction: 1.0,
        hulls: vec![],
    });
    cube.instance = 1;
    cube.shapes = vec![SharedShape::cuboid(0.025, 0.025, 0.025)];
    cube.pose = Pose::from_translation(Vec3::new(0.0, 0.0, 0.025));
    let single = TrialScene {
        bodies: vec![Arc::new(cube)],
        support: graspforge_stages::inputs::SceneSupport::default(),
    };
    let one = run(
        &single,
        1,
        &g,
        &top_down(0.0, 0.0, 0.05),
        Procedure::Tug,
        &tp,
        &mut NoObserver,
    )
    .unwrap();
    eprintln!("single object: {:?} in {} steps", one.outcome, one.steps);

    let inst = bodies(15);
    let a = assemble(&ScenesParams::default(), 2, &inst).unwrap();
    let mut clutter = TrialScene {
        bodies: vec![],
        support: graspforge_stages::inputs::SceneSupport::default(),
    };
    for (i, ((_, b), pose)) in inst.iter().zip(&a.poses).enumerate() {
        let (Some(b), Some((t, q)), None) = (b, pose, a.removed[i]) else {
            continue;
        };
        let mut tb = trial_body(b);
        tb.instance = i as u32 + 1;
        tb.pose = Pose::from_parts(
            Vec3::new(t[0] as f32, t[1] as f32, t[2] as f32),
            rapier3d::glamx::Quat::from_xyzw(q[0] as f32, q[1] as f32, q[2] as f32, q[3] as f32),
        );
        clutter.bodies.push(Arc::new(tb));
    }
    let grasps: Vec<(u32, Pose)> = clutter
        .bodies
        .iter()
        .map(|b| {
            let top = b
                .shapes
                .iter()
                .map(|s| s.compute_aabb(&b.pose).maxs.z)
                .fold(f32::MIN, f32::max);
            (
                b.instance,
                top_down(b.pose.translation.x, b.pose.translation.y, top),
            )
        })
        .collect();
    let (mut steps, mut outcomes) = (0, std::collections::BTreeMap::new());
    for (t, p) in &grasps {
        let r = run(&clutter, *t, &g, p, Procedure::Tug, &tp, &mut NoObserver).unwrap();
        steps += r.steps;
        *outcomes.entry(r.outcome.name()).or_insert(0) += 1;
    }
    eprintln!(
        "clutter: {} objects, {} trials, {:.0} steps per trial, outcomes {outcomes:?}",
        clutter.bodies.len(),
        grasps.len(),
        steps as f64 / grasps.len() as f64
    );
    let mut gr = c.benchmark_group("simulate");
    gr.sample_size(10).measurement_time(Duration::from_secs(10));
    gr.throughput(Throughput::Elements(1));
    gr.bench_function("tug-trial-single-object", |b| {
        b.iter(|| {
            run(
                &single,
                1,
                &g,
                &top_down(0.0, 0.0, 0.05),
                Procedure::Tug,
                &tp,
                &mut NoObserver,
            )
        })
    });
    gr.throughput(Throughput::Elements(grasps.len() as u64));
    gr.bench_function("tug-trials-clutter-15", |b| {
        b.iter(|| {
            grasps
                .iter()
                .map(|(t, p)| {
                    run(&clutter, *t, &g, p, Procedure::Tug, &tp, &mut NoObserver)
                        .unwrap()
                        .steps
                })
                .sum::<u32>()
        })
    });
    // A trial decided on its first step (the gripper starts inside an object): what building
    // a fresh 14-object world per trial costs, plus one step.
    let (t0, p0) = grasps[0];
    let inside = Pose::from_parts(
        clutter.bodies[0].pose.translation - Vec3::Z * 0.06,
        p0.rotation,
    );
    let r = run(
        &clutter,
        t0,
        &g,
        &inside,
        Procedure::Released,
        &tp,
        &mut NoObserver,
    )
    .unwrap();
    eprintln!(
        "world build + 1 step: {:?} after {} steps",
        r.outcome, r.steps
    );
    gr.throughput(Throughput::Elements(1));
    gr.bench_function("world-build-and-first-step-clutter-15", |b| {
        b.iter(|| {
            run(
                &clutter,
                t0,
                &g,
                &inside,
                Procedure::Released,
                &tp,
                &mut NoObserver,
            )
        })
    });
    gr.finish();
}

criterion_group!(benches, assembly, raycast, collision, simulate);
criterion_main!(benches);
