//! Scene assembly (scenes/s at 10 objects), ray casting (rays/s on a 10k-triangle mesh at
//! 640×480) and four-box gripper checks (checks/s against a 10k-triangle mesh; python-fcl does
//! ~16.6k/s on this machine). The inputs are `graspforge_stages::fixtures`, which the
//! side-by-side peer benchmark (`scripts/bench.sh`) measures too.
//!
//!   cargo bench -p graspforge-stages --bench scenes_clouds

use std::sync::Arc;
use std::time::Duration;

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use graspforge_stages::fixtures;
use graspforge_stages::scenes::{ScenesParams, assemble};
use parry3d::math::{Pose, Vector as Vec3};

fn assembly(c: &mut Criterion) {
    let inst = fixtures::assembly_input(&fixtures::objects(10));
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
    let (scene, cam) = fixtures::torus_view();
    assert_eq!(scene.instances[0].mesh.indices().len(), 10_000);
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
    use graspforge_stages::collision::{Scene, Solid, check};
    let mesh = graspforge_stages::inputs::trimesh(&fixtures::torus_mesh()).unwrap();
    let scene = Scene {
        solids: vec![Solid::new(
            1,
            Arc::new(mesh),
            fixtures::collision_torus_pose(),
        )],
        table_half: 0.6,
    };
    let gripper = fixtures::fetch();
    let poses = fixtures::collision_poses();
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
    use graspforge_stages::simulate::SimulateParams;
    use graspforge_stages::trial::{GripperModel, NoObserver, Procedure, run};
    let g = GripperModel::from_gripper(&fixtures::fetch()).unwrap();
    let tp = SimulateParams::default();
    let top_down = fixtures::top_down;
    let single = fixtures::single_cube();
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

    let (clutter, grasps) = fixtures::clutter().trials();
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
