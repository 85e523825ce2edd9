//! The commit log: create-only numbered JSON entries under `_log/`, as delta-rs keeps.
//!
//! A writer appends entry N only after it has read every entry below N and found none that
//! commits the same shard key; entry N is written with put-if-absent, so two writers cannot
//! both create it. Hence: no shard key is ever committed twice, and no commit is lost (a
//! writer that loses the race reads the winner's entry and tries N+1).

use std::collections::{BTreeMap, HashMap};

use bytes::Bytes;
use serde::{Deserialize, Serialize};
use serde_json::Value;

use crate::error::{PipelineError, Result};
use crate::key::{ShardKey, UpstreamKey};
use crate::store::Store;

pub const LOG_PREFIX: &str = "_log";
pub const ENTRY_FORMAT: u32 = 1;

pub fn entry_path(n: u64) -> String {
    format!("{LOG_PREFIX}/{n:020}.json")
}

/// A file a commit makes visible.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CommittedFile {
    pub table: String,
    pub path: String,
    pub size: u64,
    pub blake3: String,
    pub rows: u64,
}

/// Where a shard came from; not part of the key.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Provenance {
    pub graspforge: String,
    /// Versions of the numeric crates (rapier3d, parry3d, nalgebra...).
    pub numerics: BTreeMap<String, String>,
    /// Time spent computing and writing the shard.
    pub wall_seconds: f64,
    pub committed_unix: u64,
    pub threads: usize,
}

/// One commit: one shard of one stage.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CommitEntry {
    pub format: u32,
    pub stage: String,
    pub shard_id: String,
    pub key: ShardKey,
    pub stage_version: u32,
    pub schemas: Vec<(String, u32)>,
    pub params: Value,
    pub seed: u64,
    pub fingerprint: Option<String>,
    pub upstream: Vec<UpstreamKey>,
    pub files: Vec<CommittedFile>,
    pub rejects: u64,
    pub metrics: BTreeMap<String, f64>,
    pub provenance: Provenance,
}

/// The outcome of a commit attempt.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CommitOutcome {
    /// This call wrote entry `n`.
    Committed(u64),
    /// Another writer had already committed the same key, in entry `n`.
    AlreadyCommitted(u64),
}

/// The log as read so far.
#[derive(Debug, Default)]
pub struct Log {
    pub entries: Vec<(u64, CommitEntry)>,
    by_key: HashMap<ShardKey, usize>,
    next: u64,
    /// Entry numbers below the highest present that are missing (damage: entries are only
    /// ever appended, never removed). Nothing past a gap is skipped.
    pub gaps: Vec<u64>,
}

impl Log {
    /// Read every entry up to the highest number present. Writers number entries from 0
    /// without gaps, so a missing number below the highest is damage: it is recorded in
    /// `gaps` (and the entries past it are read, never skipped). An undecodable entry is an
    /// error naming the file.
    pub fn load(store: &Store) -> Result<Self> {
        let mut log = Log::default();
        let mut present: Vec<u64> = store
            .list(LOG_PREFIX)?
            .iter()
            .filter_map(|e| {
                let name = e.path.rsplit('/').next()?;
                name.strip_suffix(".json")?.parse().ok()
            })
            .collect();
        present.sort_unstable();
        let mut expect = 0;
        for n in present {
            log.gaps.extend(expect..n);
            let p = entry_path(n);
            if let Some(b) = store.get_opt(&p)? {
                log.push(n, decode_entry(&p, &b)?);
            }
            expect = n + 1;
        }
        log.refresh(store)?;
        Ok(log)
    }

    /// Read entries from `next` on, until the first missing number.
    pub fn refresh(&mut self, store: &Store) -> Result<()> {
        loop {
            let p = entry_path(self.next);
            match store.get_opt(&p)? {
                Some(b) => self.push(self.next, decode_entry(&p, &b)?),
                None => break,
            }
        }
        Ok(())
    }

    fn push(&mut self, n: u64, e: CommitEntry) {
        self.by_key.entry(e.key).or_insert(self.entries.len());
        self.entries.push((n, e));
        self.next = n + 1;
    }

    pub fn get(&self, key: &ShardKey) -> Option<&CommitEntry> {
        self.by_key.get(key).map(|&i| &self.entries[i].1)
    }

    pub fn contains(&self, key: &ShardKey) -> bool {
        self.by_key.contains_key(key)
    }

    /// The latest entry for (stage, shard id), whatever its key.
    pub fn latest_for(&self, stage: &str, shard_id: &str) -> Option<&CommitEntry> {
        self.entries
            .iter()
            .rev()
            .map(|(_, e)| e)
            .find(|e| e.stage == stage && e.shard_id == shard_id)
    }

    /// Append `entry` unless its key is already committed.
    pub fn commit(&mut self, store: &Store, entry: CommitEntry) -> Result<CommitOutcome> {
        let body = Bytes::from(serde_json::to_vec_pretty(&entry).expect("entries serialise"));
        loop {
            self.refresh(store)?;
            if let Some(&i) = self.by_key.get(&entry.key) {
                return Ok(CommitOutcome::AlreadyCommitted(self.entries[i].0));
            }
            let n = self.next;
            if store.put_if_absent(&entry_path(n), body.clone())? {
                self.push(n, entry);
                return Ok(CommitOutcome::Committed(n));
            }
            // Lost the race for n: the refresh at the top reads the winner's entry.
        }
    }

    /// Every file path any commit references.
    pub fn referenced_files(&self) -> impl Iterator<Item = &CommittedFile> {
        self.entries.iter().flat_map(|(_, e)| e.files.iter())
    }

    /// Entries whose keys were committed more than once (must always be empty).
    pub fn duplicate_keys(&self) -> Vec<ShardKey> {
        let mut seen = HashMap::new();
        for (_, e) in &self.entries {
            *seen.entry(e.key).or_insert(0usize) += 1;
        }
        let mut d: Vec<ShardKey> = seen
            .into_iter()
            .filter(|(_, c)| *c > 1)
            .map(|(k, _)| k)
            .collect();
        d.sort();
        d
    }
}

fn decode_entry(path: &str, b: &[u8]) -> Result<CommitEntry> {
    let e: CommitEntry = serde_json::from_slice(b).map_err(|err| PipelineError::Corrupt {
        path: path.to_string(),
        message: format!("commit entry: {err}"),
    })?;
    if e.format != ENTRY_FORMAT {
        return Err(PipelineError::Corrupt {
            path: path.to_string(),
            message: format!(
                "commit entry format {} (this build reads {ENTRY_FORMAT})",
                e.format
            ),
        });
    }
    Ok(e)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn entry(i: u64) -> CommitEntry {
        CommitEntry {
            format: ENTRY_FORMAT,
            stage: "s".into(),
            shard_id: i.to_string(),
            key: ShardKey(*blake3::hash(&i.to_le_bytes()).as_bytes()),
            stage_version: 1,
            schemas: vec![],
            params: Value::Null,
            seed: 0,
            fingerprint: None,
            upstream: vec![],
            files: vec![],
            rejects: 0,
            metrics: BTreeMap::new(),
            provenance: Provenance {
                graspforge: "test".into(),
                numerics: BTreeMap::new(),
                wall_seconds: 0.0,
                committed_unix: 0,
                threads: 1,
            },
        }
    }

    /// Four independent writers (each with its own view of the log, as separate processes
    /// have) commit the same 50 keys at once: each key lands exactly once, nothing is lost.
    #[test]
    fn racing_writers_commit_each_key_exactly_once() {
        let store = Store::memory();
        let outcomes: Vec<Vec<CommitOutcome>> = std::thread::scope(|s| {
            let hs: Vec<_> = (0..4)
                .map(|w| {
                    let store = store.clone();
                    s.spawn(move || {
                        let mut log = Log::load(&store).unwrap();
                        let mut order: Vec<u64> = (0..50).collect();
                        if w % 2 == 1 {
                            order.reverse();
                        }
                        order
                            .into_iter()
                            .map(|i| log.commit(&store, entry(i)).unwrap())
                            .collect()
                    })
                })
                .collect();
            hs.into_iter().map(|h| h.join().unwrap()).collect()
        });
        let log = Log::load(&store).unwrap();
        assert_eq!(log.entries.len(), 50);
        assert!(log.duplicate_keys().is_empty());
        let won: usize = outcomes
            .iter()
            .flatten()
            .filter(|o| matches!(o, CommitOutcome::Committed(_)))
            .count();
        assert_eq!(won, 50);
        for i in 0..50 {
            assert!(log.contains(&entry(i).key));
        }
    }
}
