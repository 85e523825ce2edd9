//! Running: the missing shards in parallel, their files written and committed.

use std::collections::BTreeMap;
use std::panic::AssertUnwindSafe;
use std::sync::{Arc, Mutex};
use std::time::Instant;

use arrow_array::{RecordBatch, StringArray};
use bytes::Bytes;
use graspforge_schemas::BatchBuilder;
use graspforge_schemas::engine::rejects as rejects_schema;
use rayon::prelude::*;
use serde::Serialize;

use crate::error::{PipelineError, Result};
use crate::faults;
use crate::key::derive_seed;
use crate::log::{CommitEntry, CommitOutcome, CommittedFile, ENTRY_FORMAT, Log, Provenance};
use crate::parquet_io::{self, FileMeta, Layout};
use crate::progress;
use crate::recipe::Recipe;
use crate::stage::ShardContext;

use super::*;

/// The first and the longest pause between two looks at the log while waiting for other
/// workers' shards.
const POLL_MIN: std::time::Duration = std::time::Duration::from_millis(250);
const POLL_MAX: std::time::Duration = std::time::Duration::from_secs(10);
/// Where a worker says a shard failed (`say_failed`), for the workers waiting on it.
pub const FAILED_PREFIX: &str = "_failed";
/// How often a waiting worker says so.
const SAY_EVERY: std::time::Duration = std::time::Duration::from_secs(30);

/// Where a shard's scratch files live: beside the dataset, under the shard's key.
pub(super) fn scratch_dir(stage: &str, key: &crate::key::ShardKey) -> String {
    format!("{SCRATCH_PREFIX}/{stage}/{}", key.hex())
}

/// `Scratch` in the engine's store (see `crate::stage::Scratch`).
struct StoreScratch<'a> {
    store: &'a Store,
    dir: String,
    /// Whether the stage found or saved a file: only then is there anything to clear (most
    /// shards never use scratch, and a listing per commit would cost a round trip on S3).
    used: std::sync::atomic::AtomicBool,
}

impl StoreScratch<'_> {
    fn path(&self, name: &str) -> Result<String, crate::StageError> {
        if name.is_empty() || name.contains('/') || name.starts_with('.') {
            return Err(crate::StageError::new(format!(
                "scratch file name `{name}` must be one plain path segment"
            )));
        }
        Ok(format!("{}/{name}", self.dir))
    }
    fn clear(&self) {
        if !self.used.load(std::sync::atomic::Ordering::Relaxed) {
            return;
        }
        if let Ok(files) = self.store.list(&self.dir) {
            for f in files {
                let _ = self.store.delete(&f.path);
            }
        }
    }
}

impl crate::stage::Scratch for StoreScratch<'_> {
    fn load(&self, name: &str) -> Result<Option<Vec<u8>>, crate::StageError> {
        let p = self.path(name)?;
        let got = self
            .store
            .get_opt(&p)
            .map_err(crate::StageError::caused_by)?;
        if got.is_some() {
            self.used.store(true, std::sync::atomic::Ordering::Relaxed);
        }
        Ok(got.map(|b| b.to_vec()))
    }
    fn save(&self, name: &str, bytes: &[u8]) -> Result<(), crate::StageError> {
        let p = self.path(name)?;
        self.used.store(true, std::sync::atomic::Ordering::Relaxed);
        // A put replaces the object in one step (the local store writes a temporary file and
        // renames it), so a kill mid-save leaves the previous checkpoint.
        self.store
            .put(&p, Bytes::copy_from_slice(bytes))
            .map_err(crate::StageError::caused_by)?;
        faults::point("scratch-saved");
        Ok(())
    }
}

/// How to run (none of this enters a key).
#[derive(Debug, Clone)]
pub struct RunOptions {
    /// Worker threads; 0 = one per core.
    pub threads: usize,
    pub quiet: bool,
    pub layout: Layout,
    /// Before reusing a committed shard, re-check its files' sizes and checksums; a shard
    /// with a missing or corrupt file gets a tombstone and is rebuilt (new files, the damaged
    /// ones are never overwritten).
    pub verify_inputs: bool,
    /// This process's share of every stage's shards (`run --worker I/N`).
    pub worker: Worker,
    /// How long to wait for upstream shards that are not committed yet (another worker is
    /// building them), polling the log; past it the shards that still wait count as
    /// blocked. Zero for a lone process, where a missing upstream shard has failed.
    pub wait: std::time::Duration,
}

impl Default for RunOptions {
    fn default() -> Self {
        RunOptions {
            threads: 0,
            quiet: true,
            layout: Layout::default(),
            verify_inputs: false,
            worker: Worker::ALONE,
            wait: std::time::Duration::ZERO,
        }
    }
}

/// Worker `index` of `count`: it builds the shards at positions `index`, `index + count`, …
/// of each stage's plan (the plan is the same in every worker, so N workers need no
/// coordinator and together cover every shard once). A shard another worker has committed
/// is skipped as cached either way, and two workers that build the same shard still commit
/// it once (the log is create-only), so the partition decides only who works, never what
/// is written.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub struct Worker {
    pub index: usize,
    pub count: usize,
}

impl Worker {
    pub const ALONE: Worker = Worker { index: 0, count: 1 };

    /// `I/N` with 0 ≤ I < N.
    pub fn parse(s: &str) -> Result<Worker> {
        let bad = || {
            PipelineError::Usage(format!(
                "--worker {s}: expected I/N with 0 <= I < N (e.g. 3/16)"
            ))
        };
        let (i, n) = s.split_once('/').ok_or_else(bad)?;
        let (index, count): (usize, usize) = (
            i.trim().parse().map_err(|_| bad())?,
            n.trim().parse().map_err(|_| bad())?,
        );
        if count == 0 || index >= count {
            return Err(bad());
        }
        Ok(Worker { index, count })
    }

    /// Whether the shard at `position` in its stage's plan is this worker's.
    pub fn owns(&self, position: usize) -> bool {
        position % self.count == self.index
    }
}

impl std::fmt::Display for Worker {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}/{}", self.index, self.count)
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
    /// Not run because an upstream shard they read is not committed (after `wait`).
    pub blocked: usize,
    /// Left to the other workers (`--worker I/N`), not committed when this one looked.
    pub other_workers: usize,
    /// Seconds spent waiting for upstream shards from other workers.
    pub waited_seconds: f64,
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
    /// With `verify_inputs`: committed files re-checked before reuse.
    pub verified_files: usize,
    /// With `verify_inputs`: shards whose files were bad, now tombstoned and rebuilt.
    pub rebuilt_damaged: Vec<super::Problem>,
    pub stages: Vec<StageRunReport>,
}

impl RunReport {
    pub fn failed(&self) -> bool {
        self.stages
            .iter()
            .any(|s| !s.failed.is_empty() || s.blocked > 0)
    }
}

pub(super) enum ShardResult {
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

pub(super) fn rejects_batch(
    stage: &str,
    shard: &str,
    rejects: &[crate::stage::Reject],
) -> Result<RecordBatch> {
    let n = rejects.len();
    BatchBuilder::new(&rejects_schema())
        .array("stage", Arc::new(StringArray::from(vec![stage; n])))?
        .array("shard_id", Arc::new(StringArray::from(vec![shard; n])))?
        .array(
            "item",
            Arc::new(StringArray::from_iter_values(
                rejects.iter().map(|r| r.item.as_str()),
            )),
        )?
        .array(
            "file",
            Arc::new(StringArray::from_iter(
                rejects.iter().map(|r| r.file.as_deref()),
            )),
        )?
        .array(
            "field",
            Arc::new(StringArray::from_iter(
                rejects.iter().map(|r| r.field.as_deref()),
            )),
        )?
        .array(
            "reason",
            Arc::new(StringArray::from_iter_values(
                rejects.iter().map(|r| r.reason.as_str()),
            )),
        )?
        .array(
            "detail",
            Arc::new(StringArray::from_iter_values(
                rejects.iter().map(|r| r.detail.as_str()),
            )),
        )?
        .finish()
        .map_err(|e| PipelineError::Encode {
            table: "rejects".into(),
            message: e.to_string(),
        })
}

impl Engine {
    /// Run `recipe`: every shard not yet committed is computed, written and committed.
    pub fn run(&self, recipe: &Recipe, opts: &RunOptions) -> Result<RunReport> {
        let plans = self.replan(recipe)?;
        // First, before anything slow (the log load, --verify-inputs): the window in which a
        // waiter can still read a report an earlier attempt of this worker left is this short.
        if opts.worker.count > 1 {
            self.withdraw_own_reports(&plans, opts.worker)?;
        }
        let record = serde_json::to_vec_pretty(&recipe.record()).expect("records serialise");
        // Written only when it changes, so a run with nothing to do writes nothing (and works
        // on a read-only store).
        if self.store.get_opt(RECIPE_RECORD)?.as_deref() != Some(&record[..]) {
            self.store.put(RECIPE_RECORD, Bytes::from(record))?;
        }
        let log = Arc::new(Mutex::new(Log::load(&self.store)?));
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(opts.threads)
            .build()
            .map_err(|e| {
                PipelineError::Usage(format!("cannot start {} threads: {e}", opts.threads))
            })?;
        let threads = pool.current_num_threads();
        let (verified_files, rebuilt_damaged) = if opts.verify_inputs {
            self.verify_reused(&plans, &log, &pool)?
        } else {
            (0, Vec::new())
        };
        let keys = shard_keys(&plans);
        let reader = StoreReader {
            store: &self.store,
            log: log.clone(),
            keys: &keys,
        };
        let mut reports = Vec::new();
        for sp in plans.iter() {
            let t0 = Instant::now();
            let mut rep = StageRunReport {
                stage: sp.name().to_string(),
                planned: sp.shards.len(),
                ..Default::default()
            };
            let (todo, others): (Vec<&KeyedShard>, usize) = {
                let l = log.lock().expect("log lock");
                let open: Vec<(usize, &KeyedShard)> = sp
                    .shards
                    .iter()
                    .enumerate()
                    .filter(|(_, s)| !l.contains(&s.key))
                    .collect();
                let mine: Vec<&KeyedShard> = open
                    .iter()
                    .filter(|(i, _)| opts.worker.owns(*i))
                    .map(|(_, s)| *s)
                    .collect();
                let others = open.len() - mine.len();
                (mine, others)
            };
            rep.cached = sp.shards.len() - todo.len() - others;
            rep.other_workers = others;
            let (bar, items) = progress::stage_bars(
                sp.name(),
                sp.shards.len() as u64,
                opts.quiet,
                sp.stage.item_unit(),
            );
            bar.set_position((rep.cached + others) as u64);
            let item_progress: &dyn crate::stage::ItemProgress = match &items {
                Some(b) => b,
                None => &crate::stage::NoProgress,
            };
            let results: Mutex<Vec<ShardResult>> = Mutex::new(Vec::new());
            // Shards whose upstream is all committed run now; the others wait for the
            // workers building it, polling the log, and run as it arrives.
            let mine = todo.len();
            let mut pending = todo;
            let mut waited = std::time::Duration::ZERO;
            let mut poll = POLL_MIN;
            let mut said = None::<Instant>;
            while !pending.is_empty() {
                let (ready, waiting): (Vec<&KeyedShard>, Vec<&KeyedShard>) = {
                    let mut l = log.lock().expect("log lock");
                    l.refresh(&self.store)?;
                    pending
                        .iter()
                        .partition(|s| s.inputs.upstream.iter().all(|u| l.contains(&u.key)))
                };
                // Upstream shards another worker has failed (and said so) will not arrive:
                // the shards waiting on them are blocked now. Only missing upstream counts:
                // a report left for a shard that has since been committed is stale.
                let (waiting, doomed): (Vec<&KeyedShard>, Vec<&KeyedShard>) =
                    if opts.worker.count > 1 && !waiting.is_empty() {
                        let failed = self.failed_reports()?;
                        let l = log.lock().expect("log lock");
                        waiting.into_iter().partition(|s| {
                            !s.inputs.upstream.iter().any(|u| {
                                !l.contains(&u.key)
                                    && failed.contains(&(u.stage.clone(), u.key.hex()))
                            })
                        })
                    } else {
                        (waiting, Vec::new())
                    };
                for s in &doomed {
                    let line = format!(
                        "{}: shard {} is blocked: an upstream shard it reads failed in another worker (see that worker's log and {FAILED_PREFIX}/)",
                        sp.name(),
                        s.plan.id
                    );
                    if opts.quiet {
                        eprintln!("{line}");
                    } else {
                        bar.println(line);
                    }
                    // Said like a failure, so the workers waiting on this shard stop too.
                    self.say_failed(
                        sp.name(),
                        s,
                        opts.worker,
                        "blocked: an upstream shard it reads failed in another worker",
                    );
                    results
                        .lock()
                        .expect("results lock")
                        .push(ShardResult::Blocked(s.plan.id.clone()));
                    bar.inc(1);
                }
                if ready.is_empty() && waiting.is_empty() {
                    break;
                }
                if ready.is_empty() && waited < opts.wait {
                    if said.is_none_or(|t| t.elapsed() >= SAY_EVERY) {
                        let missing: usize = {
                            let l = log.lock().expect("log lock");
                            let mut keys: Vec<_> = waiting
                                .iter()
                                .flat_map(|s| s.inputs.upstream.iter())
                                .filter(|u| !l.contains(&u.key))
                                .map(|u| u.key)
                                .collect();
                            keys.sort();
                            keys.dedup();
                            keys.len()
                        };
                        let line = format!(
                            "{}: worker {} waits for {missing} upstream shard{} that other workers are building ({} of its {} shards wait; {:.0}s of {:.0}s waited)",
                            sp.name(),
                            opts.worker,
                            if missing == 1 { "" } else { "s" },
                            waiting.len(),
                            mine,
                            waited.as_secs_f64(),
                            opts.wait.as_secs_f64(),
                        );
                        if opts.quiet {
                            eprintln!("{line}");
                        } else {
                            bar.println(line);
                        }
                        said = Some(Instant::now());
                    }
                    let nap = poll.min(opts.wait - waited);
                    std::thread::sleep(nap);
                    waited += nap;
                    poll = (poll * 2).min(POLL_MAX);
                    pending = waiting;
                    continue;
                }
                // Nothing can arrive any more (no wait left, or a lone process): what still
                // waits is blocked, and `run_one` reports it so.
                let batch = if ready.is_empty() {
                    waiting.clone()
                } else {
                    ready
                };
                pending = if batch.len() == pending.len() {
                    Vec::new()
                } else {
                    waiting
                };
                poll = POLL_MIN;
                pool.install(|| {
                    batch.par_iter().for_each(|s| {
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
                            if opts.worker.count > 1 {
                                self.say_failed(sp.name(), s, opts.worker, &f.error);
                            }
                        } else if let ShardResult::Blocked(_) = &r
                            && opts.worker.count > 1
                        {
                            self.say_failed(
                                sp.name(),
                                s,
                                opts.worker,
                                "blocked: its upstream shards did not arrive within --wait",
                            );
                        }
                        results.lock().expect("results lock").push(r);
                    })
                });
            }
            rep.waited_seconds = waited.as_secs_f64();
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
            verified_files,
            rebuilt_damaged,
            stages: reports,
        })
    }

    /// Tell the other workers that shard `s` failed here, so those waiting for it stop
    /// waiting: `_failed/<stage>/<key>.json`, with the error. Best effort: if even this
    /// write fails, they wait out their `--wait`.
    fn say_failed(&self, stage: &str, s: &KeyedShard, worker: Worker, error: &str) {
        let body = serde_json::json!({
            "stage": stage,
            "shard_id": s.plan.id,
            "worker": worker.to_string(),
            "error": error,
            "failed_unix": now_unix(),
        });
        let path = format!("{FAILED_PREFIX}/{stage}/{}.json", s.key.hex());
        if let Err(e) = self
            .store
            .put(&path, Bytes::from(body.to_string().into_bytes()))
        {
            eprintln!(
                "{stage}: could not record the failure of shard {}: {e}",
                s.plan.id
            );
        }
    }

    /// (stage, key) of the shards some worker has said failed or are blocked (one listing).
    /// Reports of an earlier attempt at a shard are withdrawn by its owner when it starts
    /// again (`withdraw_own_reports`), so what is listed is about the current attempt.
    fn failed_reports(&self) -> Result<std::collections::HashSet<(String, String)>> {
        Ok(self
            .store
            .list(FAILED_PREFIX)?
            .into_iter()
            .filter_map(|e| {
                let rest = e.path.strip_prefix(FAILED_PREFIX)?.strip_prefix('/')?;
                let (stage, file) = rest.split_once('/')?;
                Some((stage.to_string(), file.strip_suffix(".json")?.to_string()))
            })
            .collect())
    }

    /// A worker about to (re)try its shards first withdraws the failure reports earlier
    /// attempts left for them, so that waiters wait for this attempt instead of giving up on
    /// it. A worker started later than the failure (a replacement) still sees every report of
    /// the other workers' shards.
    fn withdraw_own_reports(&self, plans: &[StagePlan], worker: Worker) -> Result<()> {
        let reports = self.failed_reports()?;
        if reports.is_empty() {
            return Ok(());
        }
        for sp in plans {
            for (i, s) in sp.shards.iter().enumerate() {
                if worker.owns(i) && reports.contains(&(sp.name().to_string(), s.key.hex())) {
                    self.store.delete(&format!(
                        "{FAILED_PREFIX}/{}/{}.json",
                        sp.name(),
                        s.key.hex()
                    ))?;
                }
            }
        }
        Ok(())
    }

    /// `run --verify-inputs`: check the files of every committed shard this plan would
    /// reuse; tombstone each shard with a missing or corrupt file, so the run rebuilds it.
    fn verify_reused(
        &self,
        plans: &[StagePlan],
        log: &Arc<Mutex<Log>>,
        pool: &rayon::ThreadPool,
    ) -> Result<(usize, Vec<super::Problem>)> {
        let reused: Vec<(u64, CommitEntry)> = {
            let l = log.lock().expect("log lock");
            plans
                .iter()
                .flat_map(|sp| sp.shards.iter())
                .filter_map(|s| Some((l.entry_of(&s.key)?, l.get(&s.key)?.clone())))
                .collect()
        };
        let files = reused.iter().map(|(_, e)| e.files.len()).sum();
        let bad: Vec<(u64, &CommitEntry, String)> = pool.install(|| {
            reused
                .par_iter()
                .filter_map(|(n, e)| Some((*n, e, self.commit_problems(e)?)))
                .collect()
        });
        let mut out = Vec::new();
        let mut l = log.lock().expect("log lock");
        for (n, e, reason) in bad {
            l.tombstone(
                &self.store,
                super::maintenance::shard_tombstone(n, e, reason.clone()),
            )?;
            out.push(super::Problem {
                path: format!("{}/{}", e.stage, e.shard_id),
                problem: reason,
            });
        }
        Ok((files, out))
    }

    /// Where a shard file's bytes go. The name is content-addressed: unique per content, and
    /// identical bytes always get the same name, so a rerun after a crash rewrites its own
    /// orphan instead of adding one. A path that a commit or a tombstone names is never
    /// overwritten: if it already holds these bytes it is reused, if it is gone it is
    /// created again, and if it holds other (damaged) bytes the next `.<k>` name is used.
    fn place(
        &self,
        base: &str,
        bytes: &Bytes,
        hash: &str,
        log: &Arc<Mutex<Log>>,
    ) -> Result<String> {
        let mut k = 0;
        loop {
            let path = if k == 0 {
                format!("{base}.parquet")
            } else {
                format!("{base}.{k}.parquet")
            };
            if !log.lock().expect("log lock").names(&path) {
                self.store.put(&path, bytes.clone())?;
                return Ok(path);
            }
            match self.store.get_opt(&path)? {
                Some(b) if blake3::hash(&b).to_hex().as_str() == hash => return Ok(path),
                None => {
                    if self.store.put_if_absent(&path, bytes.clone())? {
                        return Ok(path);
                    }
                    // Created meanwhile by another writer: look at it again.
                }
                Some(_) => k += 1,
            }
        }
    }

    #[allow(clippy::too_many_arguments)]
    pub(super) fn run_one(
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
        let scratch = StoreScratch {
            store: &self.store,
            dir: scratch_dir(sp.name(), &s.key),
            used: Default::default(),
        };
        let ctx = ShardContext {
            recipe_seed,
            seed: derive_seed(recipe_seed, sp.name(), &s.plan.id),
            inputs: reader,
            progress,
            scratch: &scratch,
        };
        let out = match std::panic::catch_unwind(AssertUnwindSafe(|| {
            sp.stage.run_shard(&sp.params, &s.plan, &ctx)
        })) {
            Ok(Ok(o)) => o,
            Ok(Err(e)) => return fail(e.to_string()),
            Err(p) => {
                return fail(format!(
                    "stage panicked: {}",
                    crate::error::panic_message(p.as_ref())
                ));
            }
        };
        let committed = self.write_and_commit(sp, s, out, log, layout, threads, t0);
        if committed.is_ok() {
            // The shard is in the log: its working files have served their purpose. A failed
            // delete leaves files that only cost space (`gc` removes them after the grace).
            scratch.clear();
        }
        match committed {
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
    pub(super) fn write_and_commit(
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
            let path = self.place(
                &format!("{dir}/{}-{}", table.name, &hash[..16]),
                &bytes,
                &hash,
                log,
            )?;
            files.push(CommittedFile {
                table: table.name.to_string(),
                path,
                size: bytes.len() as u64,
                blake3: hash,
                rows,
            });
        }
        faults::point("after-files");
        // A metric that is not a number is unknown, and an unknown is absent, never a zero;
        // JSON has no NaN, so it would also make the entry unreadable.
        let mut metrics = std::mem::take(&mut out.metrics);
        metrics.retain(|_, v| v.is_finite());
        out.timings.retain(|_, v| v.is_finite());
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
                timings: std::mem::take(&mut out.timings),
            },
        };
        let outcome = log
            .lock()
            .expect("log lock")
            .commit(&self.store, entry.clone())?;
        Ok((entry, outcome))
    }
}
