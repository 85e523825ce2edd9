//! Status: what is committed, planned and stale, and why.

use std::collections::{BTreeMap, BTreeSet};

use serde::Serialize;
use serde_json::Value;

use crate::error::{PipelineError, Result};
use crate::key::{KeyInputs, ShardKey};
use crate::log::{CommitEntry, Log};
use crate::recipe::{Recipe, RecipeRecord};

use super::*;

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
    /// The recipe was cut by `run --until` (the store's recorded one after such a run): the
    /// stages this report does not cover.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub cut: Option<crate::recipe::Cut>,
    pub log_entries: usize,
    /// Missing or undecodable entries no tombstone accounts for (see docs/storage.md).
    pub log_damage: Vec<crate::log::Damage>,
    /// Tombstones written by `repair`.
    pub tombstones: usize,
    pub stages: Vec<StageStatus>,
}

/// One stage of a recipe and what its planned shards cost (`Engine::shard_costs`).
#[derive(Debug, Clone, Serialize)]
pub struct StageCosts {
    pub stage: String,
    /// The ids of the shards the recipe plans for the stage.
    pub planned: Vec<String>,
    /// One per planned shard with a commit, current or stale.
    pub shards: Vec<ShardCost>,
}

/// What one committed shard cost, from its log entry.
#[derive(Debug, Clone, Serialize)]
pub struct ShardCost {
    pub stage: String,
    pub shard_id: String,
    /// Time spent computing and writing the shard, s.
    pub seconds: f64,
    pub committed_unix: u64,
    pub metrics: BTreeMap<String, f64>,
    /// The stage's own wall-clock figures (the commit's provenance `timings`).
    pub timings: BTreeMap<String, f64>,
    /// Empty for the shard's commit under its current key. Otherwise this is its latest commit
    /// under an earlier key, stale for these reasons (`status`'s, naming stages, not shards:
    /// `upstream changed: simulate`): its figures are another build's, recipe's or inputs'.
    pub stale_reasons: Vec<String>,
}

impl ShardCost {
    /// The commit under the shard's current key (not a stale one).
    pub fn is_current(&self) -> bool {
        self.stale_reasons.is_empty()
    }
}

/// How much a stale reason names (`why_stale`).
#[derive(Clone, Copy, PartialEq)]
pub(super) enum Naming {
    /// Each upstream shard and fingerprint, as `status` lists one stale shard.
    Shard,
    /// Only what a stage's shards share: the upstream stages (`upstream changed: simulate`),
    /// and `input changed` without the fingerprints, so one reason stands for many shards.
    Stage,
}

/// A planned shard's commit in the log: under its current key, or its latest one under an
/// earlier key, or none. `status` and `shard_costs` read every shard through it.
enum ShardCommit<'a> {
    Current(&'a CommitEntry),
    Stale(&'a CommitEntry),
    Missing,
}

fn shard_commit<'a>(log: &'a Log, stage: &str, s: &KeyedShard) -> ShardCommit<'a> {
    match log.get(&s.key) {
        Some(e) => ShardCommit::Current(e),
        None => match log.latest_for(stage, &s.plan.id) {
            Some(old) => ShardCommit::Stale(old),
            None => ShardCommit::Missing,
        },
    }
}

/// Why a planned shard's key differs from its last committed version.
pub(super) fn why_stale(old: &CommitEntry, new: &KeyInputs, naming: Naming) -> Vec<String> {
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
    if old.fingerprint != new.fingerprint && naming == Naming::Stage {
        r.push("input changed".into());
    } else if old.fingerprint != new.fingerprint {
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
        let mut note = |stage: &str, shard: &str, how: &str| {
            let c = match naming {
                Naming::Shard => format!("{stage}/{shard}{how}"),
                Naming::Stage => format!("{stage}{how}"),
            };
            if !changed.contains(&c) {
                changed.push(c);
            }
        };
        for u in &new.upstream {
            match olds.get(&(u.stage.as_str(), u.shard_id.as_str())) {
                Some(k) if *k == u.key => {}
                Some(_) => note(&u.stage, &u.shard_id, ""),
                None => note(&u.stage, &u.shard_id, " (newly read)"),
            }
        }
        let news: BTreeSet<(&str, &str)> = new
            .upstream
            .iter()
            .map(|u| (u.stage.as_str(), u.shard_id.as_str()))
            .collect();
        for k in olds.keys() {
            if !news.contains(k) {
                note(k.0, k.1, " (no longer read)");
            }
        }
        r.push(format!("upstream changed: {}", changed.join(", ")));
    }
    if r.is_empty() {
        r.push("key encoding changed".into());
    }
    r
}

pub(super) fn diff_json(path: &str, a: &Value, b: &Value, out: &mut Vec<String>) {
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

impl Engine {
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

    /// Per stage of `recipe`, in plan order, what its planned shards cost: each shard's commit
    /// under its current key, or else its latest commit under an earlier key (stale, with the
    /// reasons `status` gives, by stage), or nothing for a shard never committed.
    pub fn shard_costs(&self, recipe: &Recipe) -> Result<Vec<StageCosts>> {
        let plans = self.planned(recipe)?;
        let log = Log::load(&self.store)?;
        let cost = |stage: &str, id: &str, e: &CommitEntry, stale_reasons| ShardCost {
            stage: stage.to_string(),
            shard_id: id.to_string(),
            seconds: e.provenance.wall_seconds,
            committed_unix: e.provenance.committed_unix,
            metrics: e.metrics.clone(),
            timings: e.provenance.timings.clone(),
            stale_reasons,
        };
        let mut out = Vec::new();
        for sp in plans.iter() {
            let mut shards = Vec::new();
            for s in &sp.shards {
                match shard_commit(&log, sp.name(), s) {
                    ShardCommit::Current(e) => {
                        shards.push(cost(sp.name(), &s.plan.id, e, Vec::new()))
                    }
                    ShardCommit::Stale(old) => shards.push(cost(
                        sp.name(),
                        &s.plan.id,
                        old,
                        why_stale(old, &s.inputs, Naming::Stage),
                    )),
                    ShardCommit::Missing => {}
                }
            }
            out.push(StageCosts {
                stage: sp.name().to_string(),
                planned: sp.shards.iter().map(|s| s.plan.id.clone()).collect(),
                shards,
            });
        }
        Ok(out)
    }

    /// Per stage: planned, committed, stale (and why), missing, orphaned.
    pub fn status(&self, recipe: &Recipe) -> Result<StatusReport> {
        let plans = self.planned(recipe)?;
        let log = Log::load(&self.store)?;
        let mut stages = Vec::new();
        for sp in plans.iter() {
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
                match shard_commit(&log, sp.name(), s) {
                    ShardCommit::Current(e) => {
                        st.committed += 1;
                        for f in &e.files {
                            *st.rows.entry(f.table.clone()).or_default() += f.rows;
                        }
                        for (k, v) in &e.metrics {
                            *st.metrics.entry(k.clone()).or_default() += v;
                        }
                        st.shard_seconds += e.provenance.wall_seconds;
                    }
                    ShardCommit::Stale(old) => {
                        st.stale += 1;
                        st.stale_shards.push(StaleShard {
                            shard_id: s.plan.id.clone(),
                            reasons: why_stale(old, &s.inputs, Naming::Shard),
                        });
                    }
                    ShardCommit::Missing => st.missing += 1,
                }
            }
            let planned: BTreeSet<&str> = sp.shards.iter().map(|s| s.plan.id.as_str()).collect();
            let committed_ids: BTreeSet<&str> = log
                .live()
                .filter(|(_, e)| e.stage == sp.name())
                .map(|(_, e)| e.shard_id.as_str())
                .collect();
            st.orphaned = committed_ids.difference(&planned).count();
            stages.push(st);
        }
        Ok(StatusReport {
            store: self.store.description().to_string(),
            recipe: recipe.origin.clone(),
            cut: recipe.cut.clone(),
            log_entries: log.entries.len(),
            log_damage: log.damage(),
            tombstones: log.tombstones.len(),
            stages,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::key::UpstreamKey;

    fn key(i: u8) -> ShardKey {
        ShardKey([i; 32])
    }
    fn up(stage: &str, shard: &str, k: u8) -> UpstreamKey {
        UpstreamKey {
            stage: stage.into(),
            shard_id: shard.into(),
            key: key(k),
        }
    }

    /// By shard, a reason names each upstream shard and fingerprint; by stage, only what a
    /// stage's shards share, each once, with how it was read.
    #[test]
    fn a_stale_reason_names_shards_or_stages() {
        let old = CommitEntry {
            stage: "scores".into(),
            shard_id: "0000".into(),
            stage_version: 2,
            seed: 7,
            fingerprint: Some("0123456789abcdef".into()),
            upstream: vec![
                up("simulate", "0000", 1),
                up("simulate", "0001", 2),
                up("splits", "all", 3),
            ],
            ..crate::log::tests::entry(0)
        };
        let new = KeyInputs {
            stage: "scores".into(),
            stage_version: 2,
            schemas: vec![],
            params: Value::Null,
            seed: 7,
            shard_id: "0000".into(),
            fingerprint: Some("fedcba9876543210".into()),
            upstream: vec![
                up("simulate", "0000", 9),
                up("simulate", "0001", 9),
                up("simulate", "0002", 9),
                up("simulate", "0003", 9),
            ],
        };
        assert_eq!(
            why_stale(&old, &new, Naming::Shard),
            [
                "input changed (fingerprint 0123456789ab → fedcba987654)",
                "upstream changed: simulate/0000, simulate/0001, simulate/0002 (newly read), \
                 simulate/0003 (newly read), splits/all (no longer read)",
            ]
        );
        assert_eq!(
            why_stale(&old, &new, Naming::Stage),
            [
                "input changed",
                "upstream changed: simulate, simulate (newly read), splits (no longer read)",
            ]
        );
    }
}
