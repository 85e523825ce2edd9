//! The commit log at scale: how fast W writers commit to one store, and how long a process
//! takes to load a log of N entries (its startup).
//!
//!   cargo run --release -p graspforge-pipeline --example log_bench -- STORE ENTRIES WRITERS
//!
//! STORE is a folder or `s3://bucket/prefix` (AWS_* variables as for `graspforge`). The
//! writers commit ENTRIES entries between them, each entry shaped like a real shard's (two
//! files, upstream keys, metrics), through `Log::commit`, the path `graspforge run` takes,
//! racing for entry numbers. Then a fresh `Log::load` reads the whole log. Prints one JSON
//! object: commits/s, races lost, load seconds, and whether every key is committed once.

use std::collections::BTreeMap;
use std::time::Instant;

use graspforge_pipeline::ShardKey;
use graspforge_pipeline::key::UpstreamKey;
use graspforge_pipeline::log::{
    CommitEntry, CommitOutcome, CommittedFile, ENTRY_FORMAT, Log, Provenance,
};
use graspforge_pipeline::store::Store;

fn entry(i: u64) -> CommitEntry {
    let key = |x: u64| ShardKey(*blake3::hash(&x.to_le_bytes()).as_bytes());
    let file = |t: &str| CommittedFile {
        table: t.into(),
        path: format!("stages/bench/{}/{t}.parquet", key(i).hex()),
        size: 123_456,
        blake3: key(i + 7).hex(),
        rows: 1000,
    };
    CommitEntry {
        format: ENTRY_FORMAT,
        stage: "bench".into(),
        shard_id: format!("scene-{i:06}"),
        key: key(i),
        stage_version: 1,
        schemas: vec![("bench".into(), 1), ("rejects".into(), 1)],
        params: serde_json::json!({"a": 1, "b": [1, 2, 3]}),
        seed: i,
        fingerprint: None,
        upstream: (0..3)
            .map(|u| UpstreamKey {
                stage: "up".into(),
                shard_id: format!("scene-{i:06}-{u}"),
                key: key(1 << 40 | i << 2 | u),
            })
            .collect(),
        files: vec![file("bench"), file("rejects")],
        rejects: 0,
        metrics: BTreeMap::from([("counts.trials".to_string(), 100.0)]),
        provenance: Provenance {
            graspforge: env!("CARGO_PKG_VERSION").into(),
            numerics: BTreeMap::new(),
            wall_seconds: 1.0,
            committed_unix: 0,
            threads: 1,
        },
    }
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let [store, n, w] = &args[..] else {
        return Err("usage: log_bench STORE ENTRIES WRITERS".into());
    };
    let (n, w): (u64, u64) = (n.parse()?, w.parse()?);
    let store = Store::open(store)?;
    let t0 = Instant::now();
    let lost: u64 = std::thread::scope(|s| {
        let handles: Vec<_> = (0..w)
            .map(|k| {
                let store = store.clone();
                s.spawn(move || {
                    let mut log = Log::load(&store).expect("log loads");
                    let mut lost = 0;
                    for i in (k..n).step_by(w as usize) {
                        match log.commit(&store, entry(i)).expect("commit") {
                            CommitOutcome::Committed(_) => {}
                            CommitOutcome::AlreadyCommitted(_) => lost += 1,
                        }
                    }
                    lost
                })
            })
            .collect();
        handles.into_iter().map(|h| h.join().unwrap()).sum()
    });
    let commit_s = t0.elapsed().as_secs_f64();
    let t1 = Instant::now();
    let log = Log::load(&store)?;
    let load_s = t1.elapsed().as_secs_f64();
    let live = log.live().count() as u64;
    println!(
        "{}",
        serde_json::json!({
            "store": store.description(),
            "entries": n,
            "writers": w,
            "commits_per_s": n as f64 / commit_s,
            "commit_seconds": commit_s,
            "already_committed": lost,
            "load_seconds": load_s,
            "live_entries": live,
            "duplicate_keys": log.duplicate_keys().len(),
        })
    );
    if live != n || !log.duplicate_keys().is_empty() {
        return Err(format!("{live} live entries of {n}, or a key committed twice").into());
    }
    Ok(())
}
