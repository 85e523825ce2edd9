//! Exact farthest point sampling: 1,024 and 4,096 picks from 100k points, flat and bucketed
//! (the same picks). The figures to beat on this machine: fpsample's exact `fps_sampling`,
//! ~720 ms for 1,024, and its approximate `bucket_fps_kdline`, ~20 ms.
//!
//!   cargo bench -p graspforge-stages --bench fps

use std::time::Duration;

use criterion::{BenchmarkId, Criterion, criterion_group, criterion_main};
use graspforge_stages::centres::{fps, fps_bucketed};
use graspforge_stages::fixtures;

fn bench(c: &mut Criterion) {
    let (x, y, z) = fixtures::fps_points(100_000);
    let mut g = c.benchmark_group("fps-exact-100k");
    g.sample_size(10).measurement_time(Duration::from_secs(8));
    for k in [1024usize, 4096] {
        g.bench_with_input(BenchmarkId::new("flat", k), &k, |b, &k| {
            b.iter(|| fps(&x, &y, &z, k, 0))
        });
        g.bench_with_input(BenchmarkId::new("bucketed", k), &k, |b, &k| {
            b.iter(|| fps_bucketed(&x, &y, &z, k, 0))
        });
    }
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
