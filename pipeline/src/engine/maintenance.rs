//! Maintenance: `verify` re-checks committed files, `gc` removes unreferenced ones.

use std::collections::BTreeSet;
use std::time::UNIX_EPOCH;

use rayon::prelude::*;
use serde::Serialize;

use crate::error::{PipelineError, Result};
use crate::log::{CommittedFile, LOG_PREFIX, Log};

use super::*;

#[derive(Debug, Clone, Serialize)]
pub struct Problem {
    pub path: String,
    pub problem: String,
}

#[derive(Debug, Clone, Serialize)]
pub struct VerifyReport {
    pub store: String,
    pub log_entries: usize,
    pub files_checked: usize,
    pub bytes_checked: u64,
    pub problems: Vec<Problem>,
}

#[derive(Debug, Clone, Serialize)]
pub struct GcReport {
    pub store: String,
    pub removed: Vec<String>,
    pub bytes: u64,
    pub kept_recent: usize,
    pub dry_run: bool,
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
    /// Re-check every committed file's size and checksum, and the log's numbering.
    pub fn verify(&self) -> Result<VerifyReport> {
        let mut problems = Vec::new();
        let log = match Log::load(&self.store) {
            Ok(l) => l,
            Err(e) => {
                return Ok(VerifyReport {
                    store: self.store.description().to_string(),
                    log_entries: 0,
                    files_checked: 0,
                    bytes_checked: 0,
                    problems: vec![Problem {
                        path: LOG_PREFIX.into(),
                        problem: e.to_string(),
                    }],
                });
            }
        };
        for e in self.store.list(LOG_PREFIX)? {
            let n = e
                .path
                .strip_prefix(&format!("{LOG_PREFIX}/"))
                .and_then(|f| f.strip_suffix(".json"))
                .and_then(|f| f.parse::<u64>().ok());
            match n {
                Some(_) => {}
                None => problems.push(Problem {
                    path: e.path.clone(),
                    problem: "not a commit entry name".into(),
                }),
            }
        }
        for n in &log.gaps {
            problems.push(Problem {
                path: crate::log::entry_path(*n),
                problem: "missing: a gap in the log (the entries past it are read; gc refuses until it is repaired)".into(),
            });
        }
        for k in log.duplicate_keys() {
            problems.push(Problem {
                path: LOG_PREFIX.into(),
                problem: format!("shard key {k} committed more than once"),
            });
        }
        let files: Vec<&CommittedFile> = log.referenced_files().collect();
        let checked: Vec<(u64, Option<Problem>)> = files
            .par_iter()
            .map(|f| match self.store.get_opt(&f.path) {
                Err(e) => (
                    0,
                    Some(Problem {
                        path: f.path.clone(),
                        problem: format!("unreadable: {e}"),
                    }),
                ),
                Ok(None) => (
                    0,
                    Some(Problem {
                        path: f.path.clone(),
                        problem: "missing".into(),
                    }),
                ),
                Ok(Some(b)) => {
                    let n = b.len() as u64;
                    if n != f.size {
                        (
                            n,
                            Some(Problem {
                                path: f.path.clone(),
                                problem: format!("corrupt: size {n}, committed {}", f.size),
                            }),
                        )
                    } else if blake3::hash(&b).to_hex().as_str() != f.blake3 {
                        (
                            n,
                            Some(Problem {
                                path: f.path.clone(),
                                problem: "corrupt: blake3 checksum differs from the commit".into(),
                            }),
                        )
                    } else {
                        (n, None)
                    }
                }
            })
            .collect();
        let bytes_checked = checked.iter().map(|c| c.0).sum();
        problems.extend(checked.into_iter().filter_map(|c| c.1));
        Ok(VerifyReport {
            store: self.store.description().to_string(),
            log_entries: log.entries.len(),
            files_checked: files.len(),
            bytes_checked,
            problems,
        })
    }

    /// Remove files under `stages/` that no commit references (and interrupted uploads of a
    /// local store), if older than `grace_seconds`. Never touches committed files.
    pub fn gc(&self, grace_seconds: u64, dry_run: bool) -> Result<GcReport> {
        let log = Log::load(&self.store)?;
        // A missing entry may have listed any file: with a gap nothing can be proven
        // unreferenced, so gc deletes nothing.
        if !log.gaps.is_empty() {
            return Err(PipelineError::Corrupt {
                path: format!("{}/_log", self.store.description()),
                message: format!(
                    "entries {} are missing (a gap in the log): gc deletes nothing until the log is repaired",
                    log.gaps
                        .iter()
                        .map(|n| n.to_string())
                        .collect::<Vec<_>>()
                        .join(", ")
                ),
            });
        }
        let referenced: BTreeSet<&str> = log.referenced_files().map(|f| f.path.as_str()).collect();
        let cutoff = now_unix() as i64 - grace_seconds as i64;
        let mut removed = Vec::new();
        let mut bytes = 0;
        let mut kept_recent = 0;
        for e in self.store.list(STAGES_PREFIX)? {
            if referenced.contains(e.path.as_str()) {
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
        Ok(GcReport {
            store: self.store.description().to_string(),
            removed,
            bytes,
            kept_recent,
            dry_run,
        })
    }
}
