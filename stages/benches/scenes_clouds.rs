//! Scene assembly (scenes/s at 10 objects) and ray casting (rays/s on a 10k-triangle mesh at
//! 640×480).
//!
//!   cargo bench -p graspforge-stages --bench scenes_clouds

use std::sync::Arc;
use std::time::Duration;

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use graspforge_datasets::builtin;
use graspforge_datasets::process::{Material, ProcessOptions, process};
use graspforge_stages::clouds::{Camera, Instance, SceneGeometry};
use graspforge_stages::scenes::{Body, ScenesParams, assemble};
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

criterion_group!(benches, assembly, raycast);
criterion_main!(benches);
