//! Maintenance: `verify` re-checks committed files, `gc` removes unreferenced ones, and
//! `repair` writes tombstones for damaged entries and shards (docs/storage.md).

use std::time::UNIX_EPOCH;

use rayon::prelude::*;
use serde::Serialize;

use crate::error::{PipelineError, Result};
use crate::log::{
    CommitEntry, CommittedFile, ENTRY_FORMAT, LOG_PREFIX, Log, Tombstone, Voids, entry_bytes,
    entry_number, entry_path, salvage_paths,
};

use super::*;

#[derive(Debug, Clone, Serialize)]
pub struct Problem {
    pub path: String,
    pub problem: String,
}

#[derive(Debug, Clone, Serialize)]
pub struct VerifyReport {
    pub store: String,
    /// Readable commit entries (voided ones included).
    pub log_entries: usize,
    /// Tombstones written by repair.
    pub tombstones: usize,
    pub files_checked: usize,
    pub bytes_checked: u64,
    /// Entries a checkpoint holds (each also checked against its own file).
    pub checkpointed_entries: u64,
    pub problems: Vec<Problem>,
}

/// One tombstone `repair` wrote (or, with `dry_run`, would write).
#[derive(Debug, Clone, Serialize)]
pub struct Repaired {
    /// The entry number written (None in a dry run, or when the missing entry reappeared).
    pub written: Option<u64>,
    /// The entry it voids.
    pub voids: u64,
    /// `missing`, `undecodable` or `shard` (a readable commit with bad files).
    pub kind: &'static str,
    pub reason: String,
    /// The files the voided entry covered; gc keeps them.
    pub files: Vec<String>,
}

#[derive(Debug, Clone, Serialize)]
pub struct RepairReport {
    pub store: String,
    pub dry_run: bool,
    /// Committed files whose checksums were checked (0 without file checks).
    pub files_checked: usize,
    pub repaired: Vec<Repaired>,
    /// Entries whose file was missing or undecodable, written back from a checkpoint's copy.
    pub restored: Vec<u64>,
    /// Checkpoints removed because they fail a check or disagree with the entries (readers
    /// already skipped them); `rewritten` lists the ones written again from the entries.
    pub checkpoints_removed: Vec<String>,
    pub checkpoints_rewritten: Vec<String>,
}

#[derive(Debug, Clone, Serialize)]
pub struct GcReport {
    pub store: String,
    pub removed: Vec<String>,
    pub bytes: u64,
    pub kept_recent: usize,
    pub dry_run: bool,
    /// Checkpoints gc wrote because none covered a whole block of entries yet.
    pub checkpoints_written: Vec<String>,
}

/// A tombstone voiding `voids`, written now by this build.
pub(super) fn tombstone(voids: Voids, reason: String, files: Vec<String>) -> Tombstone {
    Tombstone {
        format: ENTRY_FORMAT,
        tombstone: voids,
        reason,
        files,
        graspforge: env!("CARGO_PKG_VERSION").to_string(),
        written_unix: now_unix(),
    }
}

/// The tombstone voiding the readable commit `n` (`e`), whose files are bad for `reason`.
pub(super) fn shard_tombstone(n: u64, e: &CommitEntry, reason: String) -> Tombstone {
    tombstone(
        Voids::Shard {
            entry: n,
            stage: e.stage.clone(),
            shard_id: e.shard_id.clone(),
            key: e.key,
        },
        reason,
        e.files.iter().map(|f| f.path.clone()).collect(),
    )
}

/// Interrupted uploads of a local store: object_store stages a put as `<name>#<digits>` and
/// hides such files from listings.
pub(super) fn staged_uploads(root: &std::path::Path) -> Vec<(std::path::PathBuf, u64, i64)> {
    let mut out = Vec::new();
    let mut dirs = vec![root.to_path_buf()];
    while let Some(d) = dirs.pop() {
        let Ok(rd) = std::fs::read_dir(&d) else {
            continue;
        };
        for ent in rd.flatten() {
            let p = ent.path();
            let Ok(md) = ent.metadata() else { continue };
            if md.is_dir() {
                dirs.push(p);
            } else if let Some(name) = p.file_name().and_then(|n| n.to_str())
                && let Some((_, suffix)) = name.rsplit_once('#')
                && !suffix.is_empty()
                && suffix.bytes().all(|c| c.is_ascii_digit())
            {
                let modified = md
                    .modified()
                    .ok()
                    .and_then(|m| m.duration_since(UNIX_EPOCH).ok())
                    .map(|d| d.as_secs() as i64)
                    .unwrap_or(0);
                out.push((p, md.len(), modified));
            }
        }
    }
    out.sort();
    out
}

impl Engine {
    /// Size and checksum of one committed file against its commit: None if it matches, else
    /// what is wrong. Also returns the bytes read.
    pub(super) fn check_file(&self, f: &CommittedFile) -> (u64, Option<String>) {
        match self.store.get_opt(&f.path) {
            Err(e) => (0, Some(format!("unreadable: {e}"))),
            Ok(None) => (0, Some("missing".into())),
            Ok(Some(b)) => {
                let n = b.len() as u64;
                if n != f.size {
                    (n, Some(format!("corrupt: size {n}, committed {}", f.size)))
                } else if blake3::hash(&b).to_hex().as_str() != f.blake3 {
                    (
                        n,
                        Some("corrupt: blake3 checksum differs from the commit".into()),
                    )
                } else {
                    (n, None)
                }
            }
        }
    }

    /// What is wrong with commit `e`'s files (`path: problem`, joined), or None when every
    /// file matches its size and checksum.
    pub(super) fn commit_problems(&self, e: &CommitEntry) -> Option<String> {
        let problems: Vec<String> = e
            .files
            .iter()
            .filter_map(|f| self.check_file(f).1.map(|p| format!("{}: {p}", f.path)))
            .collect();
        (!problems.is_empty()).then(|| problems.join("; "))
    }

    /// Re-check every live commit's files (size and checksum), and the log itself: every
    /// readable entry is checked even when others are damaged.
    pub fn verify(&self) -> Result<VerifyReport> {
        let mut problems = Vec::new();
        let log = Log::load_all(&self.store)?;
        for c in &log.checkpoint_problems {
            problems.push(Problem {
                path: c.path.clone(),
                problem: format!(
                    "checkpoint {}; readers skip it, `graspforge repair` rewrites it",
                    c.problem
                ),
            });
        }
        for (n, what) in &log.restorable {
            problems.push(Problem {
                path: entry_path(*n),
                problem: format!("{what}; a checkpoint holds a sound copy, which readers use and `graspforge repair` writes back"),
            });
        }
        for e in self.store.list(LOG_PREFIX)? {
            if entry_number(&e.path).is_none() {
                problems.push(Problem {
                    path: e.path.clone(),
                    problem: "not a commit entry name".into(),
                });
            }
        }
        for d in log.damage() {
            problems.push(Problem {
                path: d.path,
                problem: format!(
                    "{}: the entries past it are read; gc refuses until `graspforge repair` writes a tombstone",
                    d.problem
                ),
            });
        }
        for k in log.duplicate_keys() {
            problems.push(Problem {
                path: LOG_PREFIX.into(),
                problem: format!("shard key {k} committed more than once"),
            });
        }
        let files: Vec<&CommittedFile> = log.live_files().collect();
        let checked: Vec<(u64, Option<Problem>)> = files
            .par_iter()
            .map(|f| {
                let (n, p) = self.check_file(f);
                (
                    n,
                    p.map(|problem| Problem {
                        path: f.path.clone(),
                        problem,
                    }),
                )
            })
            .collect();
        let bytes_checked = checked.iter().map(|c| c.0).sum();
        problems.extend(checked.into_iter().filter_map(|c| c.1));
        Ok(VerifyReport {
            store: self.store.description().to_string(),
            log_entries: log.entries.len(),
            tombstones: log.tombstones.len(),
            files_checked: files.len(),
            bytes_checked,
            checkpointed_entries: log.checkpoint_covered,
            problems,
        })
    }

    /// Make a damaged log readable again, writing only new (create-only) tombstone entries:
    /// - each missing entry number gets a tombstone at that number;
    /// - each undecodable entry gets a tombstone appended after the highest;
    /// - with `check_files`, each live commit whose files are missing or corrupt gets a
    ///   tombstone, so its shard is planned as missing and the next `run` rebuilds it.
    ///
    /// Each tombstone lists the files its entry covered: a readable commit's own list; for a
    /// missing or undecodable entry, the paths still legible in its bytes plus every file
    /// under `stages/` that no readable entry names. gc keeps every file a tombstone lists.
    pub fn repair(&self, check_files: bool, dry_run: bool) -> Result<RepairReport> {
        let mut log = Log::load_all(&self.store)?;
        // A checkpoint is a second copy of its entries: an entry file that is missing or
        // garbled is written back from it (the only overwrite repair makes: the file held
        // nothing readable, and every reader already takes the checkpoint's copy).
        let mut restored = Vec::new();
        for (n, what) in &log.restorable {
            let entry = log.entry_at(*n).expect("a restorable entry is in the log");
            if !dry_run {
                let (p, b) = (entry_path(*n), entry_bytes(&entry));
                if what == "missing" {
                    self.store.put_if_absent(&p, b)?;
                } else {
                    self.store.put(&p, b)?;
                }
            }
            restored.push(*n);
        }
        // Checkpoints that fail a check are derived data: remove them and write them again
        // from the entries (where the log holds their block whole).
        let mut checkpoints_removed = Vec::new();
        for c in &log.checkpoint_problems {
            if !dry_run {
                self.store.delete(&c.path)?;
            }
            checkpoints_removed.push(c.path.clone());
        }
        checkpoints_removed.sort();
        checkpoints_removed.dedup();
        let damage = log.damage();
        let mut unnamed: Vec<String> = Vec::new();
        if !damage.is_empty() {
            unnamed = self
                .store
                .list(STAGES_PREFIX)?
                .into_iter()
                .map(|e| e.path)
                .filter(|p| !log.names(p))
                .collect();
        }
        let mut todo: Vec<(&'static str, Tombstone)> = Vec::new();
        for d in &damage {
            let (kind, mut files) = if log.gaps.contains(&d.entry) {
                ("missing", Vec::new())
            } else {
                let bytes = self.store.get_opt(&d.path)?.unwrap_or_default();
                ("undecodable", salvage_paths(&bytes))
            };
            for p in &unnamed {
                if !files.contains(p) {
                    files.push(p.clone());
                }
            }
            let voids = Voids::Entry { entry: d.entry };
            todo.push((kind, tombstone(voids, d.problem.clone(), files)));
        }
        let mut files_checked = 0;
        if check_files {
            let live: Vec<&(u64, CommitEntry)> = log.live().collect();
            files_checked = live.iter().map(|(_, e)| e.files.len()).sum();
            let bad: Vec<(&'static str, Tombstone)> = live
                .par_iter()
                .filter_map(|(n, e)| {
                    let reason = self.commit_problems(e)?;
                    Some(("shard", shard_tombstone(*n, e, reason)))
                })
                .collect();
            todo.extend(bad);
        }
        let mut repaired = Vec::new();
        for (kind, t) in todo {
            let entry = match &t.tombstone {
                Voids::Entry { entry } | Voids::Shard { entry, .. } => *entry,
            };
            let (reason, files) = (t.reason.clone(), t.files.clone());
            let written = if dry_run {
                None
            } else {
                log.tombstone(&self.store, t)?
            };
            repaired.push(Repaired {
                written,
                voids: entry,
                kind,
                reason,
                files,
            });
        }
        let checkpoints_rewritten = if dry_run {
            Vec::new()
        } else {
            log.write_missing_checkpoints(&self.store)?
        };
        Ok(RepairReport {
            store: self.store.description().to_string(),
            dry_run,
            files_checked,
            repaired,
            restored,
            checkpoints_removed,
            checkpoints_rewritten,
        })
    }

    /// Remove files under `stages/` that no entry names (and interrupted uploads of a local
    /// store), if older than `grace_seconds`. Never touches a file that a readable commit
    /// (voided or not) or a tombstone lists, and refuses to delete anything while the log
    /// has damage no tombstone accounts for: a missing or unreadable entry may have listed
    /// any file.
    pub fn gc(&self, grace_seconds: u64, dry_run: bool) -> Result<GcReport> {
        let log = Log::load(&self.store)?;
        let damage = log.damage();
        if !damage.is_empty() {
            return Err(PipelineError::Corrupt {
                path: format!("{}/_log", self.store.description()),
                message: format!(
                    "{}: gc deletes nothing until `graspforge repair` has written a tombstone for each",
                    damage
                        .iter()
                        .map(|d| format!("entry {} is {}", d.entry, d.problem))
                        .collect::<Vec<_>>()
                        .join("; ")
                ),
            });
        }
        let cutoff = now_unix() as i64 - grace_seconds as i64;
        let mut removed = Vec::new();
        let mut bytes = 0;
        let mut kept_recent = 0;
        // Unnamed shard files, and scratch files (a long shard's working state: a run killed
        // and not resumed within the grace period leaves them; a live one rewrites its
        // checkpoint every epoch).
        let scratch = self.store.list(SCRATCH_PREFIX)?;
        for e in self.store.list(STAGES_PREFIX)?.into_iter().chain(scratch) {
            if log.names(&e.path) {
                continue;
            }
            if e.modified_unix > cutoff {
                kept_recent += 1;
                continue;
            }
            if !dry_run {
                self.store.delete(&e.path)?;
            }
            bytes += e.size;
            removed.push(e.path);
        }
        if let Some(root) = self.store.local_root() {
            for (path, size, modified) in staged_uploads(root) {
                if modified > cutoff {
                    kept_recent += 1;
                    continue;
                }
                if !dry_run {
                    std::fs::remove_file(&path)
                        .map_err(|e| PipelineError::store(path.display().to_string(), e))?;
                }
                bytes += size;
                removed.push(
                    path.strip_prefix(root)
                        .unwrap_or(&path)
                        .display()
                        .to_string(),
                );
            }
        }
        let checkpoints_written = if dry_run {
            Vec::new()
        } else {
            log.write_missing_checkpoints(&self.store)?
        };
        Ok(GcReport {
            store: self.store.description().to_string(),
            removed,
            bytes,
            kept_recent,
            dry_run,
            checkpoints_written,
        })
    }
}
