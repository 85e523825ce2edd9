//! Ingestion throughput of the `objects` stage, through the engine on an in-memory store:
//! objects/s on the built-in set and on the YCB folder (skipped, with a note, if
//! `data/ycb` — or `$GRASPFORGE_YCB` — is missing; `scripts/fetch-ycb.sh` fetches it).
//!
//!   cargo bench -p graspforge-stages --bench ingest

use std::path::PathBuf;
use std::time::Duration;

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use graspforge_pipeline::{Engine, Recipe, RecipeFile, RunOptions, Store};

fn recipe(stage_table: &str) -> Recipe {
    let text = format!("seed = 7\n[stages.objects]\n{stage_table}\n");
    Recipe::resolve(
        &RecipeFile::parse(&text, "bench").unwrap(),
        &graspforge_stages::registry(),
    )
    .unwrap()
}

fn ingest(c: &mut Criterion, name: &str, r: &Recipe, n: u64, threads: usize) {
    let mut g = c.benchmark_group("ingest");
    g.sample_size(10)
        .warm_up_time(Duration::from_secs(1))
        .measurement_time(Duration::from_secs(10));
    g.throughput(Throughput::Elements(n));
    g.bench_function(format!("{name}/threads-{threads}"), |b| {
        b.iter(|| {
            let engine = Engine::new(Store::memory(), graspforge_stages::registry());
            let rep = engine
                .run(
                    r,
                    &RunOptions {
                        threads,
                        ..Default::default()
                    },
                )
                .unwrap();
            assert_eq!(rep.stages[0].built as u64, n);
        })
    });
    g.finish();
}

fn benches(c: &mut Criterion) {
    let builtin = recipe("source = \"builtin\"\nbuiltin_count = 48");
    for t in [1, 2] {
        ingest(c, "builtin-48", &builtin, 48, t);
    }
    let ycb = std::env::var_os("GRASPFORGE_YCB")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../data/ycb")));
    if ycb.is_dir() {
        let r = recipe(&format!("source = {:?}", ycb.display().to_string()));
        ingest(c, "ycb-78", &r, 78, 2);
    } else {
        eprintln!(
            "ingest/ycb-78 skipped: {} is missing (scripts/fetch-ycb.sh)",
            ycb.display()
        );
    }
}

criterion_group!(ingest_benches, benches);
criterion_main!(ingest_benches);
