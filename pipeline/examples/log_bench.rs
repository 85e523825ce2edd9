//! The commit log at scale: how fast W writers commit to one store, and how long a process
//! takes to load a log of N entries (its startup), with and without log checkpoints.
//!
//!   cargo run --release -p graspforge-pipeline --example log_bench -- STORE ENTRIES WRITERS [fill] [all]
//!
//! STORE is a folder or `s3://bucket/prefix` (AWS_* variables as for `graspforge`).
//! - By default the writers commit ENTRIES entries between them, each shaped like a real
//!   shard's (two files, upstream keys, metrics), through `Log::commit`, the path `graspforge
//!   run` takes, racing for entry numbers (and writing checkpoints as they go).
//! - `fill` builds the same log faster, for large N: WRITERS threads create entry i at number
//!   i with put-if-absent, then a load reads it without checkpoints (the startup of a store
//!   that has none), and `write_missing_checkpoints` (what `gc` does) adds them.
//!
//! Then a fresh `Log::load` reads the log from its checkpoints and the entries past them;
//! with `all`, `Log::load_all` (verify's read) also reads every entry file. Prints one JSON
//! object.

use std::collections::BTreeMap;
use std::time::Instant;

use graspforge_pipeline::ShardKey;
use graspforge_pipeline::key::UpstreamKey;
use graspforge_pipeline::log::{
    CommitEntry, CommitOutcome, CommittedFile, ENTRY_FORMAT, Log, LogEntry, Provenance,
    entry_bytes, entry_path,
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
            timings: BTreeMap::new(),
        },
    }
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let [store, n, w, flags @ ..] = &args[..] else {
        return Err("usage: log_bench STORE ENTRIES WRITERS [fill] [all]".into());
    };
    let (n, w): (u64, u64) = (n.parse()?, w.parse()?);
    let fill = flags.iter().any(|f| f == "fill");
    let all = flags.iter().any(|f| f == "all");
    let store = Store::open(store)?;
    let mut out = serde_json::json!({
        "store": store.description(),
        "entries": n,
        "writers": w,
        "mode": if fill { "fill" } else { "commit" },
    });
    let t0 = Instant::now();
    if fill {
        std::thread::scope(|s| {
            for k in 0..w {
                let store = store.clone();
                s.spawn(move || {
                    for i in (k..n).step_by(w as usize) {
                        let b = entry_bytes(&LogEntry::Commit(Box::new(entry(i))));
                        store.put_if_absent(&entry_path(i), b).expect("put");
                    }
                });
            }
        });
        out["fill_seconds"] = (t0.elapsed().as_secs_f64()).into();
        let t = Instant::now();
        let log = Log::load(&store)?;
        out["load_without_checkpoints_seconds"] = t.elapsed().as_secs_f64().into();
        let t = Instant::now();
        let written = log.write_missing_checkpoints(&store)?;
        out["checkpoints_written"] = written.len().into();
        out["write_checkpoints_seconds"] = t.elapsed().as_secs_f64().into();
    } else {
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
        out["commits_per_s"] = (n as f64 / commit_s).into();
        out["commit_seconds"] = commit_s.into();
        out["already_committed"] = lost.into();
    }
    let checkpoint_bytes: u64 = store
        .list(graspforge_pipeline::checkpoint::CHECKPOINT_PREFIX)?
        .iter()
        .map(|e| e.size)
        .sum();
    out["checkpoint_bytes"] = checkpoint_bytes.into();
    let t = Instant::now();
    let log = Log::load(&store)?;
    out["load_seconds"] = t.elapsed().as_secs_f64().into();
    out["from_checkpoints"] = log.from_checkpoints.into();
    let live = log.live().count() as u64;
    out["live_entries"] = live.into();
    out["duplicate_keys"] = log.duplicate_keys().len().into();
    if all {
        let t = Instant::now();
        let full = Log::load_all(&store)?;
        out["load_all_seconds"] = t.elapsed().as_secs_f64().into();
        if full.entries != log.entries {
            return Err("load_all and load disagree".into());
        }
    }
    println!("{out}");
    if live != n || !log.duplicate_keys().is_empty() {
        return Err(format!("{live} live entries of {n}, or a key committed twice").into());
    }
    Ok(())
}
