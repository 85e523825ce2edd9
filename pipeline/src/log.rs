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

use crate::checkpoint::{
    self, CHECKPOINT_PREFIX, checkpoint_every, checkpoint_path, checkpoint_range,
};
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
    /// The stage's own wall-clock figures (`ShardOutput::timings`); absent when it has none.
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    pub timings: BTreeMap<String, f64>,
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

/// A checkpoint readers skipped, or one that disagrees with the entry files.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CheckpointProblem {
    pub path: String,
    pub problem: String,
}

/// A block of entries taken from a checkpoint, each taken out as it is replayed.
struct Block {
    from: u64,
    upto: u64,
    path: String,
    entries: Vec<Option<LogEntry>>,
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
    /// Entries taken from checkpoints rather than read one by one.
    pub from_checkpoints: u64,
    /// Entries a sound checkpoint holds (taken from it, or, in `load_all`, checked against it).
    pub checkpoint_covered: u64,
    /// Checkpoints skipped (they fail a check) or that disagree with an entry file.
    pub checkpoint_problems: Vec<CheckpointProblem>,
    /// `load_all` only: entries whose file is missing or undecodable while a checkpoint holds
    /// a sound copy (number, what is wrong with the file). The copy is in the log; `repair`
    /// writes it back.
    pub restorable: Vec<(u64, String)>,
}

impl Log {
    /// Read the log: every checkpoint that passes its checks (module `checkpoint`), then,
    /// one by one, the entries no checkpoint covers. Writers number entries from 0 without
    /// gaps, so a missing number below the highest is damage: it is recorded in `gaps`, and
    /// the entries past it are read, never skipped. An undecodable entry is recorded too (see
    /// `damage`) and reading goes on.
    pub fn load(store: &Store) -> Result<Self> {
        Self::load_with(store, false)
    }

    /// Like `load`, but every entry file is read and checked, also those a checkpoint covers
    /// (verify and repair): a checkpoint that disagrees with an entry is reported, and a
    /// missing or undecodable entry file that a checkpoint holds is taken from the checkpoint
    /// and listed in `restorable`.
    pub fn load_all(store: &Store) -> Result<Self> {
        Self::load_with(store, true)
    }

    fn load_with(store: &Store, every_file: bool) -> Result<Self> {
        let mut log = Log::default();
        let mut blocks = log.read_checkpoints(store)?;
        let covered_to = blocks.last().map_or(0, |b| b.upto);
        let mut fetch: Vec<u64> = Vec::new();
        if every_file {
            fetch.extend(
                store
                    .list(LOG_PREFIX)?
                    .iter()
                    .filter_map(|e| entry_number(&e.path)),
            );
        } else {
            // The numbers between blocks, then the entries listed past the last block.
            let mut at = 0;
            for b in &blocks {
                fetch.extend(at..b.from);
                at = b.upto;
            }
            let listed = if covered_to == 0 {
                store.list(LOG_PREFIX)?
            } else {
                store.list_after(LOG_PREFIX, &entry_path(covered_to - 1))?
            };
            fetch.extend(
                listed
                    .iter()
                    .filter_map(|e| entry_number(&e.path))
                    .filter(|&n| n >= covered_to),
            );
        }
        fetch.sort_unstable();
        fetch.dedup();
        let hi = fetch.last().map_or(0, |n| n + 1).max(covered_to);
        // Read in parallel (bounded: `Store::get_many`), a block of numbers at a time so the
        // raw bodies of a long log are never all in memory at once; replay in number order.
        let (mut fi, mut bi) = (0, 0);
        let mut start = 0;
        while start < hi {
            let end = (start + LOAD_BLOCK as u64).min(hi);
            let j = fi + fetch[fi..].partition_point(|&n| n < end);
            let nums = &fetch[fi..j];
            fi = j;
            let paths: Vec<String> = nums.iter().map(|&n| entry_path(n)).collect();
            let mut bodies = store.get_many(&paths)?.into_iter();
            let mut k = 0;
            for n in start..end {
                let file = (k < nums.len() && nums[k] == n).then(|| {
                    k += 1;
                    bodies.next().flatten()
                });
                while bi < blocks.len() && blocks[bi].upto <= n {
                    bi += 1;
                }
                let copy = blocks
                    .get_mut(bi)
                    .filter(|b| b.from <= n)
                    .and_then(|b| Some((b.path.clone(), b.entries[(n - b.from) as usize].take()?)));
                log.place(n, file.flatten(), copy, every_file);
            }
            start = end;
        }
        log.refresh(store)?;
        Ok(log)
    }

    /// Put entry `n` in the log from its file (if read) or a checkpoint's copy.
    fn place(
        &mut self,
        n: u64,
        file: Option<Bytes>,
        copy: Option<(String, LogEntry)>,
        every_file: bool,
    ) {
        let path = entry_path(n);
        self.checkpoint_covered += copy.is_some() as u64;
        match (file.map(|b| decode_entry(&path, &b)), copy) {
            (Some(Ok(e)), Some((cp, c))) => {
                if entry_value(&e) != entry_value(&c) {
                    self.checkpoint_problems.push(CheckpointProblem {
                        path: cp,
                        problem: format!("its copy of entry {n} differs from {path}"),
                    });
                }
                self.push(n, e);
            }
            (Some(Ok(e)), None) => self.push(n, e),
            (Some(Err(e)), Some((_, c))) => {
                self.restorable.push((n, format!("undecodable: {e}")));
                self.from_checkpoints += 1;
                self.push(n, c);
            }
            (Some(Err(e)), None) => {
                self.undecodable.insert(n, e.to_string());
                self.next = n + 1;
            }
            (None, Some((_, c))) => {
                if every_file {
                    self.restorable.push((n, "missing".into()));
                }
                self.from_checkpoints += 1;
                self.push(n, c);
            }
            (None, None) => self.gaps.push(n),
        }
    }

    /// Every checkpoint that passes its checks, in order, without overlaps; the others are
    /// recorded in `checkpoint_problems`.
    fn read_checkpoints(&mut self, store: &Store) -> Result<Vec<Block>> {
        let mut named: Vec<(u64, u64, String)> = Vec::new();
        for e in store.list(CHECKPOINT_PREFIX)? {
            match checkpoint_range(&e.path) {
                Some((a, b)) => named.push((a, b, e.path)),
                None => self.checkpoint_problems.push(CheckpointProblem {
                    path: e.path,
                    problem: "not a checkpoint name".into(),
                }),
            }
        }
        named.sort();
        let paths: Vec<String> = named.iter().map(|c| c.2.clone()).collect();
        let mut blocks: Vec<Block> = Vec::new();
        for ((from, upto, path), body) in named.into_iter().zip(store.get_many(&paths)?) {
            if blocks.last().is_some_and(|b| b.upto > from) {
                continue; // overlaps a block already taken (another interval); not needed
            }
            let decoded = body
                .ok_or_else(|| "vanished while being read".to_string())
                .and_then(|b| {
                    checkpoint::decode(from, upto, &b)?
                        .into_iter()
                        .map(|(n, v)| {
                            decode_value(&entry_path(n), v)
                                .map(Some)
                                .map_err(|e| format!("entry {n}: {e}"))
                        })
                        .collect::<std::result::Result<Vec<_>, String>>()
                });
            match decoded {
                Ok(entries) => blocks.push(Block {
                    from,
                    upto,
                    path,
                    entries,
                }),
                Err(problem) => self
                    .checkpoint_problems
                    .push(CheckpointProblem { path, problem }),
            }
        }
        Ok(blocks)
    }

    /// The JSON of every entry `from..upto`, in order, or None when the log lacks one of them
    /// (a gap, or an undecodable entry).
    fn block_values(&self, from: u64, upto: u64) -> Option<Vec<(u64, Value)>> {
        let i = self.entries.partition_point(|(m, _)| *m < from);
        let mut v: Vec<(u64, Value)> = self.entries[i..]
            .iter()
            .take_while(|(m, _)| *m < upto)
            .map(|(m, c)| (*m, serde_json::to_value(c).expect("entries serialise")))
            .chain(
                self.tombstones
                    .iter()
                    .filter(|(m, _)| (from..upto).contains(m))
                    .map(|(m, t)| (*m, serde_json::to_value(t).expect("tombstones serialise"))),
            )
            .collect();
        v.sort_by_key(|e| e.0);
        v.iter().map(|e| e.0).eq(from..upto).then_some(v)
    }

    /// Write the checkpoint of entries `from..upto` if this log holds every one of them.
    /// Returns its path when this call created it; None when the block is incomplete, would
    /// not read back as these entries, or exists already.
    pub fn write_checkpoint(&self, store: &Store, from: u64, upto: u64) -> Result<Option<String>> {
        let Some(values) = self.block_values(from, upto) else {
            return Ok(None);
        };
        let bytes = checkpoint::encode(from, upto, &values);
        // A reader must get these entries back. One whose JSON does not decode (a NaN metric
        // is written as null) would make a block every reader skips: leave the range to be
        // read entry by entry instead.
        let reads_back = checkpoint::decode(from, upto, &bytes).is_ok_and(|got| {
            got.into_iter().all(|(n, v)| {
                decode_value(&entry_path(n), v.clone()).is_ok_and(|e| entry_value(&e) == v)
            })
        });
        if !reads_back {
            return Ok(None);
        }
        let path = checkpoint_path(from, upto);
        Ok(store.put_if_absent(&path, bytes)?.then_some(path))
    }

    /// Write every checkpoint block (`checkpoint_every()` entries) below `next` that no
    /// checkpoint covers yet and this log holds whole. Returns the paths written.
    pub fn write_missing_checkpoints(&self, store: &Store) -> Result<Vec<String>> {
        let every = checkpoint_every();
        if every == 0 {
            return Ok(Vec::new());
        }
        let existing: Vec<(u64, u64)> = store
            .list(CHECKPOINT_PREFIX)?
            .iter()
            .filter_map(|e| checkpoint_range(&e.path))
            .collect();
        let mut written = Vec::new();
        let mut from = 0;
        while from + every <= self.next {
            let upto = from + every;
            if !existing.iter().any(|&(a, b)| a < upto && from < b)
                && let Some(p) = self.write_checkpoint(store, from, upto)?
            {
                written.push(p);
            }
            from = upto;
        }
        Ok(written)
    }

    /// After appending entry `n`: if it closes a checkpoint block, write the checkpoint. A
    /// failure is only a warning: the commit stands, and `gc` writes the checkpoint later.
    fn checkpoint_after(&self, store: &Store, n: u64) {
        let every = checkpoint_every();
        if every == 0 || !(n + 1).is_multiple_of(every) {
            return;
        }
        if let Err(e) = self.write_checkpoint(store, n + 1 - every, n + 1) {
            eprintln!(
                "warning: checkpoint {} not written ({e}); readers read those entries one by one until `graspforge gc` writes it",
                checkpoint_path(n + 1 - every, n + 1)
            );
        }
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

    /// Entry `n` as this log holds it (commit or tombstone), if it holds one.
    pub fn entry_at(&self, n: u64) -> Option<LogEntry> {
        let i = self.entries.partition_point(|(m, _)| *m < n);
        if let Some((m, c)) = self.entries.get(i)
            && *m == n
        {
            return Some(LogEntry::Commit(Box::new(c.clone())));
        }
        self.tombstones
            .iter()
            .find(|(m, _)| *m == n)
            .map(|(_, t)| LogEntry::Tombstone(t.clone()))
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
                self.checkpoint_after(store, n);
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
                self.checkpoint_after(store, n);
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

/// The JSON of an entry, as a checkpoint holds it.
pub fn entry_value(e: &LogEntry) -> Value {
    match e {
        LogEntry::Commit(c) => serde_json::to_value(c).expect("entries serialise"),
        LogEntry::Tombstone(t) => serde_json::to_value(t).expect("tombstones serialise"),
    }
}

/// The bytes an entry file holds (what `commit` and `tombstone` write).
pub fn entry_bytes(e: &LogEntry) -> Bytes {
    Bytes::from(serde_json::to_vec_pretty(&entry_value(e)).expect("entries serialise"))
}

fn decode_entry(path: &str, b: &[u8]) -> Result<LogEntry> {
    let v: Value = serde_json::from_slice(b).map_err(|e| PipelineError::Corrupt {
        path: path.to_string(),
        message: format!("entry: {e}"),
    })?;
    decode_value(path, v)
}

fn decode_value(path: &str, v: Value) -> Result<LogEntry> {
    let corrupt = |message: String| PipelineError::Corrupt {
        path: path.to_string(),
        message,
    };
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
pub(crate) mod tests {
    use super::*;
    use crate::checkpoint::CHECKPOINT_EVERY;

    /// A commit of shard `i` of stage `s`, with nothing in it.
    pub(crate) fn entry(i: u64) -> CommitEntry {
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
                timings: BTreeMap::new(),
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

    /// 2,500 commits through `commit`; `CHECKPOINT_EVERY` is 1,000 unless the environment says
    /// otherwise, and these tests assume the default.
    fn checkpointed_store() -> Store {
        assert_eq!(
            checkpoint_every(),
            CHECKPOINT_EVERY,
            "unset GRASPFORGE_CHECKPOINT_EVERY"
        );
        let store = Store::memory();
        let mut log = Log::load(&store).unwrap();
        for i in 0..2500 {
            log.commit(&store, entry(i)).unwrap();
        }
        store
    }

    fn keys(log: &Log) -> Vec<ShardKey> {
        log.live().map(|(_, e)| e.key).collect()
    }

    /// The committer of each 1,000th entry writes the block's checkpoint; a reader takes the
    /// blocks from the checkpoints and reads only the 500 entries past them, and ends with
    /// the same log as a reader of every file.
    #[test]
    fn checkpoints_replace_the_entries_they_cover() {
        let store = checkpointed_store();
        let cps: Vec<String> = store
            .list(CHECKPOINT_PREFIX)
            .unwrap()
            .into_iter()
            .map(|e| e.path)
            .collect();
        assert_eq!(cps, [checkpoint_path(0, 1000), checkpoint_path(1000, 2000)]);
        let fast = Log::load(&store).unwrap();
        let all = Log::load_all(&store).unwrap();
        assert_eq!(fast.from_checkpoints, 2000);
        assert_eq!((all.from_checkpoints, all.checkpoint_covered), (0, 2000));
        for log in [&fast, &all] {
            assert!(log.damage().is_empty() && log.checkpoint_problems.is_empty());
            assert!(log.restorable.is_empty());
            assert_eq!(log.entries, all.entries);
            assert_eq!(log.next, 2500);
        }
        assert_eq!(
            keys(&fast),
            (0..2500).map(|i| entry(i).key).collect::<Vec<_>>()
        );
        // Whoever writes a block writes the same bytes, and the second write is refused.
        let cp = store.get(&cps[0]).unwrap();
        assert_eq!(fast.write_checkpoint(&store, 0, 1000).unwrap(), None);
        store.delete(&cps[0]).unwrap();
        assert_eq!(
            fast.write_missing_checkpoints(&store).unwrap(),
            [cps[0].clone()]
        );
        assert_eq!(store.get(&cps[0]).unwrap(), cp);
    }

    /// A block is written only if it reads back as the entries it holds: one entry whose JSON
    /// would not decode (a NaN metric becomes null) leaves its block unwritten, and readers
    /// read that range entry by entry rather than skip a bad block with a warning.
    #[test]
    fn a_block_that_would_not_read_back_is_not_written() {
        let store = Store::memory();
        let mut log = Log::load(&store).unwrap();
        for i in 0..999 {
            log.commit(&store, entry(i)).unwrap();
        }
        let mut bad = entry(999);
        bad.metrics.insert("loss".into(), f64::NAN);
        log.commit(&store, bad).unwrap();
        assert!(store.list(CHECKPOINT_PREFIX).unwrap().is_empty());
        assert_eq!(log.write_checkpoint(&store, 0, 1000).unwrap(), None);
        let fresh = Log::load(&store).unwrap();
        assert!(fresh.checkpoint_problems.is_empty());
        assert_eq!(fresh.from_checkpoints, 0);
    }

    /// An entry file lost or garbled under a checkpoint is not lost: both readers take the
    /// checkpoint's copy, and `load_all` names it restorable. A checkpoint that fails its
    /// checksum is skipped and its entries are read one by one, so damage under it shows.
    #[test]
    fn a_checkpoint_is_a_second_copy_and_a_bad_one_is_skipped() {
        let store = checkpointed_store();
        store.delete(&entry_path(5)).unwrap();
        store
            .put(
                &entry_path(1500),
                Bytes::from_static(b"{\"format\": 1, \"sta"),
            )
            .unwrap();
        store.delete(&entry_path(2400)).unwrap();
        let want: Vec<ShardKey> = (0..2500)
            .filter(|&i| i != 2400)
            .map(|i| entry(i).key)
            .collect();

        let fast = Log::load(&store).unwrap();
        assert_eq!(keys(&fast), want);
        assert_eq!(fast.gaps, [2400], "the tail has no checkpoint");
        let all = Log::load_all(&store).unwrap();
        assert_eq!(keys(&all), want);
        assert_eq!(all.restorable.len(), 2);
        assert_eq!(all.restorable[0], (5, "missing".to_string()));
        assert_eq!(all.restorable[1].0, 1500);
        assert!(
            all.restorable[1].1.starts_with("undecodable"),
            "{:?}",
            all.restorable
        );
        assert_eq!(all.gaps, [2400]);

        let p = checkpoint_path(0, 1000);
        let mut b = store.get(&p).unwrap().to_vec();
        let last = b.len() - 1;
        b[last] ^= 0x40;
        store.put(&p, Bytes::from(b)).unwrap();
        let fast = Log::load(&store).unwrap();
        assert_eq!(fast.checkpoint_problems.len(), 1);
        assert_eq!(fast.checkpoint_problems[0].path, p);
        assert!(fast.checkpoint_problems[0].problem.contains("checksum"));
        assert_eq!(fast.from_checkpoints, 1000);
        assert_eq!(fast.gaps, [5, 2400], "entry 5 has no sound copy left");
        assert!(!fast.contains(&entry(5).key));
        assert!(
            fast.contains(&entry(1500).key),
            "the second checkpoint still holds 1500"
        );
    }

    /// A checkpoint whose copy of an entry differs from the entry file is reported; `load`
    /// trusts the checkpoint and `load_all` the file, which is why verify fails on it.
    #[test]
    fn a_disagreeing_checkpoint_is_reported() {
        let store = checkpointed_store();
        let mut e = entry(7);
        e.rejects = 99;
        store.delete(&entry_path(7)).unwrap();
        store
            .put(&entry_path(7), entry_bytes(&LogEntry::Commit(Box::new(e))))
            .unwrap();
        let all = Log::load_all(&store).unwrap();
        assert_eq!(all.checkpoint_problems.len(), 1);
        assert_eq!(all.checkpoint_problems[0].path, checkpoint_path(0, 1000));
        assert!(
            all.checkpoint_problems[0]
                .problem
                .contains("entry 7 differs")
        );
        assert_eq!(all.get(&entry(7).key).unwrap().rejects, 99);
        assert_eq!(
            Log::load(&store)
                .unwrap()
                .get(&entry(7).key)
                .unwrap()
                .rejects,
            0
        );
    }

    /// verify names a lost entry file and a bad checkpoint; repair writes the entry back from
    /// the other checkpoint, removes and rewrites the bad one, and verify passes again with
    /// every commit still there (no tombstone: nothing was lost).
    #[test]
    fn verify_names_and_repair_restores_from_checkpoints() {
        let store = checkpointed_store();
        let engine = crate::Engine::new(store.clone(), crate::Registry::new());
        store.delete(&entry_path(1234)).unwrap();
        let p = checkpoint_path(0, 1000);
        let b = store.get(&p).unwrap();
        store.put(&p, b.slice(..b.len() / 2)).unwrap();

        let v = engine.verify().unwrap();
        let paths: Vec<&str> = v.problems.iter().map(|x| x.path.as_str()).collect();
        assert_eq!(
            paths,
            [p.as_str(), entry_path(1234).as_str()],
            "{:?}",
            v.problems
        );
        assert_eq!(v.checkpointed_entries, 1000);

        let r = engine.repair(false, false).unwrap();
        assert!(r.repaired.is_empty(), "no tombstones: {:?}", r.repaired);
        assert_eq!(r.restored, [1234]);
        assert_eq!(
            (r.checkpoints_removed.clone(), r.checkpoints_rewritten),
            (vec![p.clone()], vec![p.clone()])
        );
        let v = engine.verify().unwrap();
        assert!(v.problems.is_empty(), "{:?}", v.problems);
        assert_eq!(v.checkpointed_entries, 2000);
        let log = Log::load_all(&store).unwrap();
        assert_eq!(
            keys(&log),
            (0..2500).map(|i| entry(i).key).collect::<Vec<_>>()
        );
        assert_eq!(log.get(&entry(1234).key), Some(&entry(1234)));
    }
}
