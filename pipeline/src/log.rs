//! The commit log: create-only numbered JSON entries under `_log/`, as delta-rs keeps.
//!
//! A writer appends entry N only after it has read every entry below N and found none that
//! commits the same shard key; entry N is written with put-if-absent, so two writers cannot
//! both create it. Hence: no shard key has two live commits, and no commit is lost (a
//! writer that loses the race reads the winner's entry and tries N+1).
//!
//! An entry is a commit or a tombstone. `graspforge repair` writes tombstones, create-only
//! like every entry: one fills a missing number, one voids an undecodable entry, or one voids
//! a readable commit whose files are missing or corrupt. A voided commit's key is no longer
//! committed, so the engine plans its shard as missing and rebuilds it.

use std::collections::{BTreeMap, HashMap, HashSet};

use bytes::Bytes;
use serde::{Deserialize, Serialize};
use serde_json::Value;

use crate::error::{PipelineError, Result};
use crate::key::{ShardKey, UpstreamKey};
use crate::store::Store;

pub const LOG_PREFIX: &str = "_log";

/// Entries `Log::load` fetches per block (each block with `READ_CONCURRENCY` requests in
/// flight against an object store).
const LOAD_BLOCK: usize = 4096;
pub const ENTRY_FORMAT: u32 = 1;

pub fn entry_path(n: u64) -> String {
    format!("{LOG_PREFIX}/{n:020}.json")
}

/// The entry number of a `_log/` path, if it is named like one.
pub fn entry_number(path: &str) -> Option<u64> {
    path.strip_prefix(LOG_PREFIX)?
        .strip_prefix('/')?
        .strip_suffix(".json")?
        .parse()
        .ok()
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

/// What a tombstone voids.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum Voids {
    /// Entry `entry` is missing or cannot be decoded: whatever it committed is not committed.
    Entry { entry: u64 },
    /// The commit in entry `entry` (readable) lists files that are missing or corrupt: its
    /// key is no longer committed.
    Shard {
        entry: u64,
        stage: String,
        shard_id: String,
        key: ShardKey,
    },
}

/// A repair record. It never deletes anything: it says which entry no longer counts, why,
/// and which files that entry covered (gc keeps those files).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Tombstone {
    pub format: u32,
    pub tombstone: Voids,
    pub reason: String,
    /// Files the voided entry covered, as repair established them: for a readable commit its
    /// own list; for a missing or undecodable one the paths salvaged from its bytes, plus the
    /// files under `stages/` that no readable commit lists.
    pub files: Vec<String>,
    pub graspforge: String,
    pub written_unix: u64,
}

/// One numbered entry.
#[derive(Debug, Clone, PartialEq)]
pub enum LogEntry {
    Commit(Box<CommitEntry>),
    Tombstone(Tombstone),
}

/// An entry that is missing or cannot be read, and no tombstone accounts for.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Damage {
    pub entry: u64,
    pub path: String,
    pub problem: String,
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
    /// Every readable commit, in entry order, voided ones included (see `live`).
    pub entries: Vec<(u64, CommitEntry)>,
    pub tombstones: Vec<(u64, Tombstone)>,
    /// Live commits by key: the first commit of a key that no tombstone has voided.
    by_key: HashMap<ShardKey, usize>,
    /// Entry numbers voided by a tombstone.
    voided: HashSet<u64>,
    /// Undecodable entries (number → what is wrong), tombstoned or not.
    undecodable: BTreeMap<u64, String>,
    /// Every path a readable commit or a tombstone names.
    named: HashSet<String>,
    next: u64,
    /// Entry numbers below the highest present that are missing (damage: entries are only
    /// ever appended, never removed). Nothing past a gap is skipped.
    pub gaps: Vec<u64>,
}

impl Log {
    /// Read every entry up to the highest number present. Writers number entries from 0
    /// without gaps, so a missing number below the highest is damage: it is recorded in
    /// `gaps`, and the entries past it are read, never skipped. An undecodable entry is
    /// recorded too (see `damage`) and reading goes on.
    pub fn load(store: &Store) -> Result<Self> {
        let mut log = Log::default();
        let mut present: Vec<u64> = store
            .list(LOG_PREFIX)?
            .iter()
            .filter_map(|e| entry_number(&e.path))
            .collect();
        present.sort_unstable();
        let mut expect = 0;
        // Read in parallel (bounded: `Store::get_many`), a block at a time so the raw bodies
        // of a long log are never all in memory at once.
        for block in present.chunks(LOAD_BLOCK) {
            let paths: Vec<String> = block.iter().map(|&n| entry_path(n)).collect();
            for ((&n, p), b) in block.iter().zip(&paths).zip(store.get_many(&paths)?) {
                log.gaps.extend(expect..n);
                if let Some(b) = b {
                    log.read(n, p, &b);
                }
                expect = n + 1;
            }
        }
        log.refresh(store)?;
        Ok(log)
    }

    /// Read entries from `next` on, until the first missing number.
    pub fn refresh(&mut self, store: &Store) -> Result<()> {
        loop {
            let p = entry_path(self.next);
            match store.get_opt(&p)? {
                Some(b) => self.read(self.next, &p, &b),
                None => break,
            }
        }
        Ok(())
    }

    fn read(&mut self, n: u64, path: &str, b: &[u8]) {
        match decode_entry(path, b) {
            Ok(e) => self.push(n, e),
            Err(e) => {
                self.undecodable.insert(n, e.to_string());
                self.next = n + 1;
            }
        }
    }

    fn push(&mut self, n: u64, e: LogEntry) {
        match e {
            LogEntry::Commit(c) => {
                self.named.extend(c.files.iter().map(|f| f.path.clone()));
                self.by_key.entry(c.key).or_insert(self.entries.len());
                self.entries.push((n, *c));
            }
            LogEntry::Tombstone(t) => {
                let voided = match &t.tombstone {
                    Voids::Entry { entry } | Voids::Shard { entry, .. } => *entry,
                };
                self.voided.insert(voided);
                // The live commit of that entry's key, if it is that entry, stops counting;
                // a later commit of the same key becomes the live one.
                if let Some(pos) = self.entries.iter().position(|(m, _)| *m == voided) {
                    let key = self.entries[pos].1.key;
                    if self.by_key.get(&key) == Some(&pos) {
                        self.by_key.remove(&key);
                        if let Some(later) = self.entries[pos + 1..]
                            .iter()
                            .position(|(m, c)| c.key == key && !self.voided.contains(m))
                        {
                            self.by_key.insert(key, pos + 1 + later);
                        }
                    }
                }
                self.named.extend(t.files.iter().cloned());
                self.tombstones.push((n, t));
            }
        }
        self.next = n + 1;
    }

    /// Entries that are missing or undecodable and that no tombstone accounts for, in
    /// entry order. Empty for a healthy (or repaired) log.
    pub fn damage(&self) -> Vec<Damage> {
        let mut d: Vec<Damage> = self
            .gaps
            .iter()
            .map(|&n| Damage {
                entry: n,
                path: entry_path(n),
                problem: "missing (a gap in the log)".into(),
            })
            .chain(
                self.undecodable
                    .iter()
                    .filter(|(n, _)| !self.voided.contains(n))
                    .map(|(&n, m)| Damage {
                        entry: n,
                        path: entry_path(n),
                        problem: format!("undecodable: {m}"),
                    }),
            )
            .collect();
        d.sort_by_key(|x| x.entry);
        d
    }

    /// The live commit of `key`, if any.
    pub fn get(&self, key: &ShardKey) -> Option<&CommitEntry> {
        self.by_key.get(key).map(|&i| &self.entries[i].1)
    }

    /// Whether `key` has a live commit.
    pub fn contains(&self, key: &ShardKey) -> bool {
        self.by_key.contains_key(key)
    }

    /// The entry number of the live commit of `key`.
    pub fn entry_of(&self, key: &ShardKey) -> Option<u64> {
        self.by_key.get(key).map(|&i| self.entries[i].0)
    }

    /// Live commits (not voided by a tombstone), in entry order.
    pub fn live(&self) -> impl DoubleEndedIterator<Item = &(u64, CommitEntry)> {
        self.entries
            .iter()
            .filter(|(n, _)| !self.voided.contains(n))
    }

    /// Whether a readable commit or a tombstone names `path` (such a file is never
    /// overwritten or deleted).
    pub fn names(&self, path: &str) -> bool {
        self.named.contains(path)
    }

    /// The latest live entry for (stage, shard id), whatever its key.
    pub fn latest_for(&self, stage: &str, shard_id: &str) -> Option<&CommitEntry> {
        self.live()
            .rev()
            .map(|(_, e)| e)
            .find(|e| e.stage == stage && e.shard_id == shard_id)
    }

    /// Append `entry` unless its key already has a live commit.
    pub fn commit(&mut self, store: &Store, entry: CommitEntry) -> Result<CommitOutcome> {
        let body = Bytes::from(serde_json::to_vec_pretty(&entry).expect("entries serialise"));
        loop {
            self.refresh(store)?;
            if let Some(&i) = self.by_key.get(&entry.key) {
                return Ok(CommitOutcome::AlreadyCommitted(self.entries[i].0));
            }
            let n = self.next;
            if store.put_if_absent(&entry_path(n), body.clone())? {
                self.push(n, LogEntry::Commit(Box::new(entry)));
                return Ok(CommitOutcome::Committed(n));
            }
            // Lost the race for n: the refresh at the top reads the winner's entry.
        }
    }

    /// Write a tombstone: at the number of the missing entry it voids (filling the gap), or
    /// else appended after the highest entry. Returns the entry number written, or None
    /// when the missing number was created by someone else meanwhile (read it instead).
    pub fn tombstone(&mut self, store: &Store, t: Tombstone) -> Result<Option<u64>> {
        let body = Bytes::from(serde_json::to_vec_pretty(&t).expect("tombstones serialise"));
        if let Voids::Entry { entry } = t.tombstone
            && let Some(pos) = self.gaps.iter().position(|&g| g == entry)
        {
            if store.put_if_absent(&entry_path(entry), body)? {
                self.gaps.remove(pos);
                self.push_at(entry, LogEntry::Tombstone(t));
                return Ok(Some(entry));
            }
            return Ok(None);
        }
        loop {
            self.refresh(store)?;
            let n = self.next;
            if store.put_if_absent(&entry_path(n), body.clone())? {
                self.push(n, LogEntry::Tombstone(t));
                return Ok(Some(n));
            }
        }
    }

    /// Record an entry written below `next` (a filled gap) without moving `next` back.
    fn push_at(&mut self, n: u64, e: LogEntry) {
        let next = self.next;
        self.push(n, e);
        self.next = next.max(n + 1);
    }

    /// Files of live commits only (what verify checks).
    pub fn live_files(&self) -> impl Iterator<Item = &CommittedFile> {
        self.live().flat_map(|(_, e)| e.files.iter())
    }

    /// Keys with more than one live commit (must always be empty).
    pub fn duplicate_keys(&self) -> Vec<ShardKey> {
        let mut seen = HashMap::new();
        for (_, e) in self.live() {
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

/// Paths of committed files that can still be read out of a damaged entry's bytes (a
/// truncated or garbled JSON keeps most of its `"path": "stages/..."` strings).
pub fn salvage_paths(b: &[u8]) -> Vec<String> {
    let s = String::from_utf8_lossy(b);
    let mut out = Vec::new();
    let mut rest = s.as_ref();
    while let Some(i) = rest.find("\"path\"") {
        rest = &rest[i + 6..];
        let Some(q) = rest.find('"') else { break };
        let after = &rest[q + 1..];
        let Some(end) = after.find('"') else { break };
        let p = &after[..end];
        if p.starts_with("stages/") && !out.iter().any(|o: &String| o == p) {
            out.push(p.to_string());
        }
        rest = &after[end..];
    }
    out
}

fn decode_entry(path: &str, b: &[u8]) -> Result<LogEntry> {
    let corrupt = |message: String| PipelineError::Corrupt {
        path: path.to_string(),
        message,
    };
    let v: Value = serde_json::from_slice(b).map_err(|e| corrupt(format!("entry: {e}")))?;
    let format = v.get("format").and_then(Value::as_u64);
    if format != Some(ENTRY_FORMAT as u64) {
        return Err(corrupt(format!(
            "entry format {} (this build reads {ENTRY_FORMAT})",
            format.map_or("missing".to_string(), |f| f.to_string())
        )));
    }
    if v.get("tombstone").is_some() {
        serde_json::from_value(v)
            .map(LogEntry::Tombstone)
            .map_err(|e| corrupt(format!("tombstone: {e}")))
    } else {
        serde_json::from_value(v)
            .map(|c| LogEntry::Commit(Box::new(c)))
            .map_err(|e| corrupt(format!("commit entry: {e}")))
    }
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

    fn tomb(voids: Voids) -> Tombstone {
        Tombstone {
            format: ENTRY_FORMAT,
            tombstone: voids,
            reason: "test".into(),
            files: vec!["stages/s/x/t-0.parquet".into()],
            graspforge: "test".into(),
            written_unix: 0,
        }
    }

    /// An undecodable entry is recorded and read past; a tombstone accounts for it; a shard
    /// tombstone makes its key uncommitted, and a later commit of that key is the live one.
    #[test]
    fn tombstones_void_entries_and_keys() {
        let store = Store::memory();
        let mut log = Log::load(&store).unwrap();
        for i in 0..3 {
            log.commit(&store, entry(i)).unwrap();
        }
        store
            .put(&entry_path(3), Bytes::from_static(b"{\"format\": 1, \"stage\": \"s\", \"files\": [{\"path\": \"stages/s/k/t-1.parquet\""))
            .unwrap();
        log.commit(&store, entry(4)).unwrap();
        let mut log = Log::load(&store).unwrap();
        assert_eq!(log.entries.len(), 4, "read past the bad entry");
        let d = log.damage();
        assert_eq!(d.len(), 1);
        assert_eq!(d[0].entry, 3);
        assert!(d[0].problem.starts_with("undecodable"), "{d:?}");
        assert_eq!(
            salvage_paths(&store.get(&entry_path(3)).unwrap()),
            ["stages/s/k/t-1.parquet"]
        );
        assert_eq!(
            log.tombstone(&store, tomb(Voids::Entry { entry: 3 }))
                .unwrap(),
            Some(5)
        );
        assert!(Log::load(&store).unwrap().damage().is_empty());

        let key = entry(1).key;
        assert!(log.contains(&key));
        log.tombstone(
            &store,
            tomb(Voids::Shard {
                entry: 1,
                stage: "s".into(),
                shard_id: "1".into(),
                key,
            }),
        )
        .unwrap();
        let mut log = Log::load(&store).unwrap();
        assert!(
            !log.contains(&key),
            "a voided commit's key is not committed"
        );
        assert!(
            log.names("stages/s/x/t-0.parquet"),
            "tombstone files are named"
        );
        assert_eq!(
            log.commit(&store, entry(1)).unwrap(),
            CommitOutcome::Committed(7)
        );
        let log = Log::load(&store).unwrap();
        assert_eq!(log.entry_of(&key), Some(7));
        assert!(log.duplicate_keys().is_empty());
        assert_eq!(log.live().count(), 4);
    }

    /// A gap's tombstone takes the missing number; the numbering is whole again.
    #[test]
    fn a_gap_tombstone_fills_its_number() {
        let store = Store::memory();
        let mut log = Log::load(&store).unwrap();
        for i in 0..3 {
            log.commit(&store, entry(i)).unwrap();
        }
        store.delete(&entry_path(1)).unwrap();
        let mut log = Log::load(&store).unwrap();
        assert_eq!(log.gaps, [1]);
        assert!(!log.contains(&entry(1).key));
        assert_eq!(
            log.tombstone(&store, tomb(Voids::Entry { entry: 1 }))
                .unwrap(),
            Some(1)
        );
        let log = Log::load(&store).unwrap();
        assert!(log.gaps.is_empty() && log.damage().is_empty());
        assert_eq!(log.tombstones.len(), 1);
    }
}
