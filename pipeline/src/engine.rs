//! The engine: plans shards and their keys, runs the missing ones in parallel, writes their
//! Parquet files, commits them, and answers status / verify / gc / tag.

use std::collections::{BTreeMap, BTreeSet, HashMap};
use std::panic::AssertUnwindSafe;
use std::sync::{Arc, Mutex};
use std::time::{Instant, SystemTime, UNIX_EPOCH};

use arrow_array::{RecordBatch, StringArray};
use bytes::Bytes;
use graspforge_schemas::{TableSchema, engine::rejects as rejects_schema};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use serde_json::Value;

use crate::error::{PipelineError, Result, StageError};
use crate::faults;
use crate::key::{KeyInputs, ShardKey, UpstreamKey, derive_seed};
use crate::log::{
    CommitEntry, CommitOutcome, CommittedFile, ENTRY_FORMAT, LOG_PREFIX, Log, Provenance,
};
use crate::parquet_io::{self, FileMeta, Layout};
use crate::progress;
use crate::recipe::{Recipe, RecipeRecord};
use crate::stage::{
    AnyParams, DynStage, InputReader, PlanContext, PlannedShard, Registry, ShardContext, ShardPlan,
};
use crate::store::Store;

pub const STAGES_PREFIX: &str = "stages";
pub const RECIPE_RECORD: &str = "_meta/recipe.json";
pub const TAGS_PREFIX: &str = "_tags";

/// How to run (none of this enters a key).
#[derive(Debug, Clone)]
pub struct RunOptions {
    /// Worker threads; 0 = one per core.
    pub threads: usize,
    pub quiet: bool,
    pub layout: Layout,
}

impl Default for RunOptions {
    fn default() -> Self {
        RunOptions {
            threads: 0,
            quiet: true,
            layout: Layout::default(),
        }
    }
}

/// A shard with its key and what went into it.
#[derive(Debug, Clone)]
pub struct KeyedShard {
    pub plan: ShardPlan,
    pub inputs: KeyInputs,
    pub key: ShardKey,
}

/// One stage of a planned recipe.
pub struct StagePlan {
    pub stage: Arc<dyn DynStage>,
    pub params: AnyParams,
    pub tables: Vec<TableSchema>,
    pub shards: Vec<KeyedShard>,
}

impl StagePlan {
    pub fn name(&self) -> &'static str {
        self.stage.name()
    }
}

#[derive(Debug, Clone, Default, Serialize)]
pub struct StageRunReport {
    pub stage: String,
    pub planned: usize,
    /// Already committed before this run looked at them.
    pub cached: usize,
    /// Computed and committed by this run.
    pub built: usize,
    /// Computed here, but another writer committed the same key first.
    pub raced: usize,
    pub failed: Vec<ShardFailure>,
    /// Not run because an upstream shard they read is not committed.
    pub blocked: usize,
    pub rejects: u64,
    pub rejects_by_reason: BTreeMap<String, u64>,
    pub rows: BTreeMap<String, u64>,
    pub wall_seconds: f64,
}

#[derive(Debug, Clone, Serialize)]
pub struct ShardFailure {
    pub shard_id: String,
    pub error: String,
}

#[derive(Debug, Clone, Serialize)]
pub struct RunReport {
    pub store: String,
    pub stages: Vec<StageRunReport>,
}

impl RunReport {
    pub fn failed(&self) -> bool {
        self.stages
            .iter()
            .any(|s| !s.failed.is_empty() || s.blocked > 0)
    }
}

#[derive(Debug, Clone, Serialize)]
pub struct StaleShard {
    pub shard_id: String,
    pub reasons: Vec<String>,
}

#[derive(Debug, Clone, Serialize)]
pub struct StageStatus {
    pub stage: String,
    pub planned: usize,
    pub committed: usize,
    /// Planned, not committed under the current key, but committed under an older one.
    pub stale: usize,
    /// Planned and never committed under any key.
    pub missing: usize,
    /// Committed shard ids the current plan no longer has.
    pub orphaned: usize,
    pub stale_shards: Vec<StaleShard>,
    /// Over the shards committed under their current key: rows per table.
    pub rows: BTreeMap<String, u64>,
    /// Over the same shards: the sum of each metric the stage reported (counts such as
    /// `rejects.<reason>` or a stage's own `<thing>.<outcome>`).
    pub metrics: BTreeMap<String, f64>,
    /// Over the same shards: time spent computing and writing them (summed over workers), s.
    pub shard_seconds: f64,
}

#[derive(Debug, Clone, Serialize)]
pub struct StatusReport {
    pub store: String,
    pub recipe: String,
    pub log_entries: usize,
    pub stages: Vec<StageStatus>,
}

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

#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct TagShard {
    pub shard_id: String,
    pub key: ShardKey,
}

/// The shards of one dataset version: stage → shard id → key, with the recipe that made it.
#[derive(Debug, Clone, Serialize)]
pub struct Snapshot {
    pub label: String,
    pub recipe: RecipeRecord,
    pub shards: BTreeMap<String, BTreeMap<String, ShardKey>>,
}

/// A named dataset version.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Tag {
    pub name: String,
    pub created_unix: u64,
    /// Every planned shard was committed when the tag was made.
    pub complete: bool,
    pub recipe: RecipeRecord,
    pub stages: BTreeMap<String, Vec<TagShard>>,
}

pub struct Engine {
    pub store: Store,
    pub registry: Registry,
}

fn now_unix() -> u64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map(|d| d.as_secs())
        .unwrap_or(0)
}

fn shard_dir(stage: &str, key: &ShardKey) -> String {
    format!("{STAGES_PREFIX}/{stage}/{}", key.hex())
}

impl Engine {
    pub fn new(store: Store, registry: Registry) -> Self {
        Engine { store, registry }
    }

    /// Plan every stage of `recipe`: shards, key inputs and keys. Touches no stored data.
    pub fn plan(&self, recipe: &Recipe) -> Result<Vec<StagePlan>> {
        let mut out: Vec<StagePlan> = Vec::new();
        for rs in &recipe.stages {
            let stage = self
                .registry
                .get(&rs.name)
                .expect("resolved against this registry")
                .clone();
            let mut upstream: BTreeMap<String, Vec<PlannedShard>> = BTreeMap::new();
            let present: std::collections::BTreeSet<&str> =
                recipe.stages.iter().map(|s| s.name.as_str()).collect();
            for input in crate::dag::effective_inputs(&rs.name, &self.registry, &present) {
                let sp = out
                    .iter()
                    .find(|p| p.name() == input)
                    .expect("dag order puts inputs first");
                upstream.insert(
                    input.to_string(),
                    sp.shards
                        .iter()
                        .map(|s| PlannedShard {
                            id: s.plan.id.clone(),
                            key: s.key,
                            reads: s.plan.reads.clone(),
                            data: s.plan.data.clone(),
                        })
                        .collect(),
                );
            }
            let ctx = PlanContext {
                recipe_seed: recipe.seed,
                upstream: &upstream,
            };
            let plans = stage
                .plan(&rs.params, &ctx)
                .map_err(|e| PipelineError::Stage {
                    stage: rs.name.clone(),
                    shard: "(plan)".into(),
                    message: e.to_string(),
                })?;
            let mut tables = stage.tables();
            tables.push(rejects_schema());
            let mut schemas: Vec<(String, u32)> = tables
                .iter()
                .map(|t| (t.name.to_string(), t.version))
                .collect();
            schemas.sort();
            let key_params = stage.key_params(&rs.params);
            let mut seen = BTreeSet::new();
            let mut shards = Vec::with_capacity(plans.len());
            for plan in plans {
                if !seen.insert(plan.id.clone()) {
                    return Err(PipelineError::Stage {
                        stage: rs.name.clone(),
                        shard: plan.id.clone(),
                        message: "planned twice (shard ids must be unique)".into(),
                    });
                }
                let mut ups = Vec::new();
                for (us, uid) in &plan.reads {
                    let key = upstream
                        .get(us)
                        .and_then(|v| v.iter().find(|p| &p.id == uid))
                        .map(|p| p.key)
                        .ok_or_else(|| PipelineError::Stage {
                            stage: rs.name.clone(),
                            shard: plan.id.clone(),
                            message: format!("reads {us}/{uid}, which is not planned"),
                        })?;
                    ups.push(UpstreamKey {
                        stage: us.clone(),
                        shard_id: uid.clone(),
                        key,
                    });
                }
                ups.sort();
                let inputs = KeyInputs {
                    stage: rs.name.clone(),
                    stage_version: stage.version(),
                    schemas: schemas.clone(),
                    params: key_params.clone(),
                    seed: recipe.seed,
                    shard_id: plan.id.clone(),
                    fingerprint: plan.fingerprint.clone(),
                    upstream: ups,
                };
                let key = inputs.key();
                shards.push(KeyedShard { plan, inputs, key });
            }
            out.push(StagePlan {
                stage,
                params: rs.params.clone(),
                tables,
                shards,
            });
        }
        Ok(out)
    }

    /// Run `recipe`: every shard not yet committed is computed, written and committed.
    pub fn run(&self, recipe: &Recipe, opts: &RunOptions) -> Result<RunReport> {
        let plans = self.plan(recipe)?;
        let record = serde_json::to_vec_pretty(&recipe.record()).expect("records serialise");
        self.store.put(RECIPE_RECORD, Bytes::from(record))?;
        let log = Arc::new(Mutex::new(Log::load(&self.store)?));
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(opts.threads)
            .build()
            .map_err(|e| {
                PipelineError::Usage(format!("cannot start {} threads: {e}", opts.threads))
            })?;
        let threads = pool.current_num_threads();
        let keys = shard_keys(&plans);
        let reader = StoreReader {
            store: &self.store,
            log: log.clone(),
            keys: &keys,
        };
        let mut reports = Vec::new();
        for sp in &plans {
            let t0 = Instant::now();
            let mut rep = StageRunReport {
                stage: sp.name().to_string(),
                planned: sp.shards.len(),
                ..Default::default()
            };
            let todo: Vec<&KeyedShard> = {
                let l = log.lock().expect("log lock");
                sp.shards.iter().filter(|s| !l.contains(&s.key)).collect()
            };
            rep.cached = sp.shards.len() - todo.len();
            let (bar, items) = progress::stage_bars(
                sp.name(),
                sp.shards.len() as u64,
                opts.quiet,
                sp.stage.item_unit(),
            );
            bar.set_position(rep.cached as u64);
            let item_progress: &dyn crate::stage::ItemProgress = match &items {
                Some(b) => b,
                None => &crate::stage::NoProgress,
            };
            let results: Mutex<Vec<ShardResult>> = Mutex::new(Vec::new());
            pool.install(|| {
                todo.par_iter().for_each(|s| {
                    let r = self.run_one(
                        sp,
                        s,
                        recipe.seed,
                        &log,
                        &reader,
                        opts.layout,
                        threads,
                        item_progress,
                    );
                    bar.inc(1);
                    if let ShardResult::Failed(f) = &r {
                        bar.println(format!(
                            "{}: shard {} failed: {}",
                            sp.name(),
                            f.shard_id,
                            f.error
                        ));
                    }
                    results.lock().expect("results lock").push(r);
                })
            });
            bar.finish_and_clear();
            if let Some(b) = &items {
                b.bar.finish_and_clear();
            }
            let mut results = results.into_inner().expect("results lock");
            results.sort_by(|a, b| a.shard_id().cmp(b.shard_id()));
            for r in results {
                match r {
                    ShardResult::Built { entry, raced } => {
                        if raced {
                            rep.raced += 1;
                        } else {
                            rep.built += 1;
                        }
                        rep.rejects += entry.rejects;
                        for f in &entry.files {
                            *rep.rows.entry(f.table.clone()).or_default() += f.rows;
                        }
                        for (k, v) in &entry.metrics {
                            if let Some(reason) = k.strip_prefix("rejects.") {
                                *rep.rejects_by_reason.entry(reason.to_string()).or_default() +=
                                    *v as u64;
                            }
                        }
                    }
                    ShardResult::Failed(f) => rep.failed.push(f),
                    ShardResult::Blocked(_) => rep.blocked += 1,
                    ShardResult::Skipped(_) => rep.cached += 1,
                }
            }
            rep.wall_seconds = t0.elapsed().as_secs_f64();
            reports.push(rep);
        }
        Ok(RunReport {
            store: self.store.description().to_string(),
            stages: reports,
        })
    }

    #[allow(clippy::too_many_arguments)]
    fn run_one(
        &self,
        sp: &StagePlan,
        s: &KeyedShard,
        recipe_seed: u64,
        log: &Arc<Mutex<Log>>,
        reader: &StoreReader,
        layout: Layout,
        threads: usize,
        progress: &dyn crate::stage::ItemProgress,
    ) -> ShardResult {
        let t0 = Instant::now();
        let id = s.plan.id.clone();
        let fail = |e: String| {
            ShardResult::Failed(ShardFailure {
                shard_id: id.clone(),
                error: e,
            })
        };
        {
            let mut l = log.lock().expect("log lock");
            if let Err(e) = l.refresh(&self.store) {
                return fail(e.to_string());
            }
            if l.contains(&s.key) {
                return ShardResult::Skipped(id);
            }
            if s.inputs.upstream.iter().any(|u| !l.contains(&u.key)) {
                return ShardResult::Blocked(id);
            }
        }
        faults::point("before-run");
        let ctx = ShardContext {
            recipe_seed,
            seed: derive_seed(recipe_seed, sp.name(), &s.plan.id),
            inputs: reader,
            progress,
        };
        let out = match std::panic::catch_unwind(AssertUnwindSafe(|| {
            sp.stage.run_shard(&sp.params, &s.plan, &ctx)
        })) {
            Ok(Ok(o)) => o,
            Ok(Err(e)) => return fail(e.to_string()),
            Err(p) => {
                let msg = p
                    .downcast_ref::<String>()
                    .cloned()
                    .or_else(|| p.downcast_ref::<&str>().map(|s| s.to_string()))
                    .unwrap_or_else(|| "panic".into());
                return fail(format!("stage panicked: {msg}"));
            }
        };
        match self.write_and_commit(sp, s, out, log, layout, threads, t0) {
            Ok((entry, CommitOutcome::Committed(_))) => {
                faults::point("after-commit");
                ShardResult::Built {
                    entry: Box::new(entry),
                    raced: false,
                }
            }
            Ok((entry, CommitOutcome::AlreadyCommitted(_))) => ShardResult::Built {
                entry: Box::new(entry),
                raced: true,
            },
            Err(e) => fail(e.to_string()),
        }
    }

    #[allow(clippy::too_many_arguments)]
    fn write_and_commit(
        &self,
        sp: &StagePlan,
        s: &KeyedShard,
        mut out: crate::stage::ShardOutput,
        log: &Arc<Mutex<Log>>,
        layout: Layout,
        threads: usize,
        t0: Instant,
    ) -> Result<(CommitEntry, CommitOutcome)> {
        let stage = sp.name();
        for name in out.tables.keys() {
            if !sp.tables.iter().any(|t| t.name == name)
                || name == graspforge_schemas::engine::REJECTS
            {
                return Err(PipelineError::Stage {
                    stage: stage.into(),
                    shard: s.plan.id.clone(),
                    message: format!("returned undeclared table {name}"),
                });
            }
        }
        let mut by_reason: BTreeMap<String, u64> = BTreeMap::new();
        for r in &out.rejects {
            *by_reason.entry(r.reason.clone()).or_default() += 1;
        }
        let rejects_batch = rejects_batch(stage, &s.plan.id, &out.rejects)?;
        out.tables.insert(
            graspforge_schemas::engine::REJECTS.to_string(),
            vec![rejects_batch],
        );
        let key_hex = s.key.hex();
        let meta = FileMeta {
            stage,
            shard_id: &s.plan.id,
            shard_key: &key_hex,
        };
        let dir = shard_dir(stage, &s.key);
        let mut files = Vec::new();
        for table in &sp.tables {
            let batches = out.tables.remove(table.name).unwrap_or_default();
            let rows: u64 = batches.iter().map(|b| b.num_rows() as u64).sum();
            let bytes = parquet_io::encode(table, &batches, &meta, layout)?;
            let hash = blake3::hash(&bytes).to_hex().to_string();
            // Content-addressed name: unique per content, and identical bytes always get the
            // same name, so a rerun after a crash rewrites the orphan instead of adding one.
            let path = format!("{dir}/{}-{}.parquet", table.name, &hash[..16]);
            self.store.put(&path, bytes.clone())?;
            files.push(CommittedFile {
                table: table.name.to_string(),
                path,
                size: bytes.len() as u64,
                blake3: hash,
                rows,
            });
        }
        faults::point("after-files");
        let mut metrics = std::mem::take(&mut out.metrics);
        for (r, n) in by_reason {
            metrics.insert(format!("rejects.{r}"), n as f64);
        }
        let entry = CommitEntry {
            format: ENTRY_FORMAT,
            stage: stage.to_string(),
            shard_id: s.plan.id.clone(),
            key: s.key,
            stage_version: s.inputs.stage_version,
            schemas: s.inputs.schemas.clone(),
            params: s.inputs.params.clone(),
            seed: s.inputs.seed,
            fingerprint: s.inputs.fingerprint.clone(),
            upstream: s.inputs.upstream.clone(),
            files,
            rejects: out.rejects.len() as u64,
            metrics,
            provenance: Provenance {
                graspforge: env!("CARGO_PKG_VERSION").to_string(),
                numerics: self.registry.numerics.clone(),
                wall_seconds: t0.elapsed().as_secs_f64(),
                committed_unix: now_unix(),
                threads,
            },
        };
        let outcome = log
            .lock()
            .expect("log lock")
            .commit(&self.store, entry.clone())?;
        Ok((entry, outcome))
    }

    /// The recipe recorded by the last run on this store.
    pub fn recorded_recipe(&self) -> Result<Option<Recipe>> {
        match self.store.get_opt(RECIPE_RECORD)? {
            None => Ok(None),
            Some(b) => {
                let origin = format!("{}/{RECIPE_RECORD}", self.store.description());
                let rec: RecipeRecord =
                    serde_json::from_slice(&b).map_err(|e| PipelineError::Corrupt {
                        path: origin.clone(),
                        message: e.to_string(),
                    })?;
                Recipe::from_record(&rec, &self.registry, &rec.origin).map(Some)
            }
        }
    }

    /// Per stage: planned, committed, stale (and why), missing, orphaned.
    pub fn status(&self, recipe: &Recipe) -> Result<StatusReport> {
        let plans = self.plan(recipe)?;
        let log = Log::load(&self.store)?;
        let mut stages = Vec::new();
        for sp in &plans {
            let mut st = StageStatus {
                stage: sp.name().to_string(),
                planned: sp.shards.len(),
                committed: 0,
                stale: 0,
                missing: 0,
                orphaned: 0,
                stale_shards: Vec::new(),
                rows: BTreeMap::new(),
                metrics: BTreeMap::new(),
                shard_seconds: 0.0,
            };
            for s in &sp.shards {
                if let Some(e) = log.get(&s.key) {
                    st.committed += 1;
                    for f in &e.files {
                        *st.rows.entry(f.table.clone()).or_default() += f.rows;
                    }
                    for (k, v) in &e.metrics {
                        *st.metrics.entry(k.clone()).or_default() += v;
                    }
                    st.shard_seconds += e.provenance.wall_seconds;
                } else if let Some(old) = log.latest_for(sp.name(), &s.plan.id) {
                    st.stale += 1;
                    st.stale_shards.push(StaleShard {
                        shard_id: s.plan.id.clone(),
                        reasons: why_stale(old, &s.inputs),
                    });
                } else {
                    st.missing += 1;
                }
            }
            let planned: BTreeSet<&str> = sp.shards.iter().map(|s| s.plan.id.as_str()).collect();
            let committed_ids: BTreeSet<&str> = log
                .entries
                .iter()
                .filter(|(_, e)| e.stage == sp.name())
                .map(|(_, e)| e.shard_id.as_str())
                .collect();
            st.orphaned = committed_ids.difference(&planned).count();
            stages.push(st);
        }
        Ok(StatusReport {
            store: self.store.description().to_string(),
            recipe: recipe.origin.clone(),
            log_entries: log.entries.len(),
            stages,
        })
    }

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
                Some(n) if (n as usize) < log.entries.len() => {}
                Some(_) => problems.push(Problem {
                    path: e.path.clone(),
                    problem: format!(
                        "unreachable: the log has a gap (entries are read up to {})",
                        log.entries.len()
                    ),
                }),
                None => problems.push(Problem {
                    path: e.path.clone(),
                    problem: "not a commit entry name".into(),
                }),
            }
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

    /// Record a named version: every planned shard's committed key.
    pub fn tag(&self, name: &str, recipe: &Recipe, force: bool) -> Result<Tag> {
        if name.is_empty()
            || !name
                .chars()
                .all(|c| c.is_ascii_alphanumeric() || "._-".contains(c))
        {
            return Err(PipelineError::Usage(format!(
                "tag name {name:?}: use letters, digits, '.', '_' and '-'"
            )));
        }
        let plans = self.plan(recipe)?;
        let log = Log::load(&self.store)?;
        let mut complete = true;
        let mut stages = BTreeMap::new();
        for sp in &plans {
            let mut v = Vec::new();
            for s in &sp.shards {
                if log.contains(&s.key) {
                    v.push(TagShard {
                        shard_id: s.plan.id.clone(),
                        key: s.key,
                    });
                } else {
                    complete = false;
                }
            }
            stages.insert(sp.name().to_string(), v);
        }
        let tag = Tag {
            name: name.to_string(),
            created_unix: now_unix(),
            complete,
            recipe: recipe.record(),
            stages,
        };
        let path = format!("{TAGS_PREFIX}/{name}.json");
        let body = Bytes::from(serde_json::to_vec_pretty(&tag).expect("tags serialise"));
        if force {
            self.store.put(&path, body)?;
        } else if !self.store.put_if_absent(&path, body)? {
            return Err(PipelineError::Usage(format!(
                "tag {name} already exists (use --force to move it)"
            )));
        }
        Ok(tag)
    }

    pub fn tags(&self) -> Result<Vec<Tag>> {
        let mut out = Vec::new();
        for e in self.store.list(TAGS_PREFIX)? {
            let b = self.store.get(&e.path)?;
            out.push(
                serde_json::from_slice(&b).map_err(|err| PipelineError::Corrupt {
                    path: e.path.clone(),
                    message: err.to_string(),
                })?,
            );
        }
        Ok(out)
    }

    /// Call `f` with a reader of the shards committed under `recipe`'s current keys (what a
    /// shard of the recipe would read), e.g. to replay part of a stage's work for a person.
    pub fn with_inputs<R>(
        &self,
        recipe: &Recipe,
        f: impl FnOnce(&dyn InputReader) -> R,
    ) -> Result<R> {
        let plans = self.plan(recipe)?;
        let keys = shard_keys(&plans);
        let reader = StoreReader {
            store: &self.store,
            log: Arc::new(Mutex::new(Log::load(&self.store)?)),
            keys: &keys,
        };
        Ok(f(&reader))
    }

    /// Run `f` with a reader of the shards of `snap` (a tag's, say), whatever keys the current
    /// code would give them: how a study re-reads a dataset version after the code moved on.
    pub fn with_snapshot_inputs<R>(
        &self,
        snap: &Snapshot,
        f: impl FnOnce(&dyn InputReader) -> R,
    ) -> Result<R> {
        let keys: HashMap<(String, String), ShardKey> = snap
            .shards
            .iter()
            .flat_map(|(st, m)| m.iter().map(move |(id, k)| ((st.clone(), id.clone()), *k)))
            .collect();
        let reader = StoreReader {
            store: &self.store,
            log: Arc::new(Mutex::new(Log::load(&self.store)?)),
            keys: &keys,
        };
        Ok(f(&reader))
    }

    /// A dataset version to compare: a tag's shards, or (`tag` None) the shards of `recipe`
    /// committed under their current keys.
    pub fn snapshot(&self, tag: Option<&str>, recipe: Option<&Recipe>) -> Result<Snapshot> {
        if let Some(name) = tag {
            let t = self
                .tags()?
                .into_iter()
                .find(|t| t.name == name)
                .ok_or_else(|| {
                    PipelineError::Usage(format!("no tag {name} in {}", self.store.description()))
                })?;
            return Ok(Snapshot {
                label: format!("tag {name}"),
                recipe: t.recipe,
                shards: t
                    .stages
                    .into_iter()
                    .map(|(st, v)| (st, v.into_iter().map(|s| (s.shard_id, s.key)).collect()))
                    .collect(),
            });
        }
        let recipe = recipe
            .ok_or_else(|| PipelineError::Usage("a snapshot needs a recipe or a tag".into()))?;
        let log = Log::load(&self.store)?;
        let mut shards = BTreeMap::new();
        for sp in self.plan(recipe)? {
            let m: BTreeMap<String, ShardKey> = sp
                .shards
                .iter()
                .filter(|s| log.contains(&s.key))
                .map(|s| (s.plan.id.clone(), s.key))
                .collect();
            shards.insert(sp.name().to_string(), m);
        }
        Ok(Snapshot {
            label: self.store.description().to_string(),
            recipe: recipe.record(),
            shards,
        })
    }

    /// One committed shard's batches of `table`, by key.
    pub fn read_key(&self, key: &ShardKey, table: &str) -> Result<Vec<RecordBatch>> {
        let log = Log::load(&self.store)?;
        let e = log
            .get(key)
            .ok_or_else(|| PipelineError::Usage(format!("shard {key} is not committed")))?;
        read_committed(&self.store, e, table)
    }

    /// Read a committed table of a stage: every shard's batches, in plan order.
    pub fn read_table(
        &self,
        recipe: &Recipe,
        stage: &str,
        table: &str,
    ) -> Result<Vec<RecordBatch>> {
        let plans = self.plan(recipe)?;
        let sp = plans
            .iter()
            .find(|p| p.name() == stage)
            .ok_or_else(|| PipelineError::Usage(format!("the recipe has no stage {stage}")))?;
        let log = Log::load(&self.store)?;
        let mut out = Vec::new();
        for s in &sp.shards {
            if let Some(e) = log.get(&s.key) {
                out.extend(read_committed(&self.store, e, table)?);
            }
        }
        Ok(out)
    }
}

enum ShardResult {
    /// Committed; `raced` when another writer had committed the same key first.
    Built {
        entry: Box<CommitEntry>,
        raced: bool,
    },
    Failed(ShardFailure),
    Blocked(String),
    Skipped(String),
}

impl ShardResult {
    fn shard_id(&self) -> &str {
        match self {
            ShardResult::Built { entry, .. } => &entry.shard_id,
            ShardResult::Failed(f) => &f.shard_id,
            ShardResult::Blocked(s) | ShardResult::Skipped(s) => s,
        }
    }
}

fn read_committed(store: &Store, e: &CommitEntry, table: &str) -> Result<Vec<RecordBatch>> {
    let f = e.files.iter().find(|f| f.table == table).ok_or_else(|| {
        PipelineError::Usage(format!("stage {} writes no table {table}", e.stage))
    })?;
    let b = store.get(&f.path)?;
    if blake3::hash(&b).to_hex().as_str() != f.blake3 {
        return Err(PipelineError::Corrupt {
            path: f.path.clone(),
            message: "checksum differs from the commit".into(),
        });
    }
    parquet_io::decode(&f.path, b)
}

/// (stage, shard id) → the shard's current key.
fn shard_keys(plans: &[StagePlan]) -> HashMap<(String, String), ShardKey> {
    plans
        .iter()
        .flat_map(|p| {
            p.shards
                .iter()
                .map(move |s| ((p.name().to_string(), s.plan.id.clone()), s.key))
        })
        .collect()
}

struct StoreReader<'a> {
    store: &'a Store,
    log: Arc<Mutex<Log>>,
    keys: &'a HashMap<(String, String), ShardKey>,
}

impl InputReader for StoreReader<'_> {
    fn read(
        &self,
        stage: &str,
        shard_id: &str,
        table: &str,
    ) -> std::result::Result<Vec<RecordBatch>, StageError> {
        let key = self
            .keys
            .get(&(stage.to_string(), shard_id.to_string()))
            .ok_or_else(|| StageError::new(format!("{stage}/{shard_id} is not planned")))?;
        let entry = self
            .log
            .lock()
            .expect("log lock")
            .get(key)
            .cloned()
            .ok_or_else(|| StageError::new(format!("{stage}/{shard_id} is not committed")))?;
        read_committed(self.store, &entry, table).map_err(StageError::caused_by)
    }
}

fn rejects_batch(
    stage: &str,
    shard: &str,
    rejects: &[crate::stage::Reject],
) -> Result<RecordBatch> {
    let n = rejects.len();
    let schema = rejects_schema().schema;
    RecordBatch::try_new(
        schema,
        vec![
            Arc::new(StringArray::from(vec![stage; n])),
            Arc::new(StringArray::from(vec![shard; n])),
            Arc::new(StringArray::from_iter_values(
                rejects.iter().map(|r| r.item.as_str()),
            )),
            Arc::new(StringArray::from_iter(
                rejects.iter().map(|r| r.file.as_deref()),
            )),
            Arc::new(StringArray::from_iter(
                rejects.iter().map(|r| r.field.as_deref()),
            )),
            Arc::new(StringArray::from_iter_values(
                rejects.iter().map(|r| r.reason.as_str()),
            )),
            Arc::new(StringArray::from_iter_values(
                rejects.iter().map(|r| r.detail.as_str()),
            )),
        ],
    )
    .map_err(|e| PipelineError::Encode {
        table: "rejects".into(),
        message: e.to_string(),
    })
}

/// Why a planned shard's key differs from its last committed version.
fn why_stale(old: &CommitEntry, new: &KeyInputs) -> Vec<String> {
    let mut r = Vec::new();
    if old.stage_version != new.stage_version {
        r.push(format!(
            "code version changed ({} v{} → v{})",
            new.stage, old.stage_version, new.stage_version
        ));
    }
    if old.schemas != new.schemas {
        for (t, v) in &new.schemas {
            match old.schemas.iter().find(|(ot, _)| ot == t) {
                Some((_, ov)) if ov != v => {
                    r.push(format!("schema version changed ({t} v{ov} → v{v})"))
                }
                None => r.push(format!("new table {t}")),
                _ => {}
            }
        }
    }
    let mut diffs = Vec::new();
    diff_json("", &old.params, &new.params, &mut diffs);
    for d in diffs {
        r.push(format!("parameter changed: {}.{d}", new.stage));
    }
    if old.seed != new.seed {
        r.push(format!("seed changed ({} → {})", old.seed, new.seed));
    }
    if old.fingerprint != new.fingerprint {
        let short = |f: &Option<String>| {
            f.as_deref()
                .map(|s| s[..s.len().min(12)].to_string())
                .unwrap_or("none".into())
        };
        r.push(format!(
            "input changed (fingerprint {} → {})",
            short(&old.fingerprint),
            short(&new.fingerprint)
        ));
    }
    if old.upstream != new.upstream {
        let olds: BTreeMap<(&str, &str), ShardKey> = old
            .upstream
            .iter()
            .map(|u| ((u.stage.as_str(), u.shard_id.as_str()), u.key))
            .collect();
        let mut changed = Vec::new();
        for u in &new.upstream {
            match olds.get(&(u.stage.as_str(), u.shard_id.as_str())) {
                Some(k) if *k == u.key => {}
                Some(_) => changed.push(format!("{}/{}", u.stage, u.shard_id)),
                None => changed.push(format!("{}/{} (newly read)", u.stage, u.shard_id)),
            }
        }
        let news: BTreeSet<(&str, &str)> = new
            .upstream
            .iter()
            .map(|u| (u.stage.as_str(), u.shard_id.as_str()))
            .collect();
        for k in olds.keys() {
            if !news.contains(k) {
                changed.push(format!("{}/{} (no longer read)", k.0, k.1));
            }
        }
        r.push(format!("upstream changed: {}", changed.join(", ")));
    }
    if r.is_empty() {
        r.push("key encoding changed".into());
    }
    r
}

fn diff_json(path: &str, a: &Value, b: &Value, out: &mut Vec<String>) {
    match (a, b) {
        (Value::Object(ma), Value::Object(mb)) => {
            let keys: BTreeSet<&String> = ma.keys().chain(mb.keys()).collect();
            for k in keys {
                let p = if path.is_empty() {
                    k.clone()
                } else {
                    format!("{path}.{k}")
                };
                match (ma.get(k), mb.get(k)) {
                    (Some(x), Some(y)) => diff_json(&p, x, y, out),
                    (Some(x), None) => out.push(format!("{p}: {x} → (removed)")),
                    (None, Some(y)) => out.push(format!("{p}: (absent) → {y}")),
                    (None, None) => {}
                }
            }
        }
        _ if a != b => out.push(format!("{path}: {a} → {b}")),
        _ => {}
    }
}

/// Interrupted uploads of a local store: object_store stages a put as `<name>#<digits>` and
/// hides such files from listings.
fn staged_uploads(root: &std::path::Path) -> Vec<(std::path::PathBuf, u64, i64)> {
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
