//! Exact farthest point sampling: 1,024 and 4,096 picks from 100k points.
//! The figure to beat on this machine: fpsample's exact `fps_sampling`, ~720 ms for 1,024.
//!
//!   cargo bench -p graspforge-stages --bench fps

use std::time::Duration;

use criterion::{BenchmarkId, Criterion, criterion_group, criterion_main};
use graspforge_stages::centres::fps;
use rand::{Rng, SeedableRng};

fn bench(c: &mut Criterion) {
    let mut r = rand_chacha::ChaCha8Rng::seed_from_u64(1);
    let n = 100_000;
    let (x, y, z): (Vec<f32>, Vec<f32>, Vec<f32>) = (0..n)
        .map(|_| {
            (
                r.random_range(-1.0..1.0f32),
                r.random_range(-1.0..1.0f32),
                r.random_range(-1.0..1.0f32),
            )
        })
        .fold(
            (Vec::new(), Vec::new(), Vec::new()),
            |(mut a, mut b, mut c), (p, q, s)| {
                a.push(p);
                b.push(q);
                c.push(s);
                (a, b, c)
            },
        );
    let mut g = c.benchmark_group("fps-exact-100k");
    g.sample_size(10).measurement_time(Duration::from_secs(8));
    for k in [1024usize, 4096] {
        g.bench_with_input(BenchmarkId::from_parameter(k), &k, |b, &k| {
            b.iter(|| fps(&x, &y, &z, k, 0))
        });
    }
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
