//! Planning: every stage's shards, key inputs and keys, before anything runs.

use std::collections::{BTreeMap, BTreeSet, HashMap};
use std::sync::Arc;

use graspforge_schemas::{TableSchema, engine::rejects as rejects_schema};

use crate::error::{PipelineError, Result};
use crate::key::{KeyInputs, ShardKey, UpstreamKey};
use crate::recipe::Recipe;
use crate::stage::{AnyParams, DynStage, PlanContext, PlannedShard, ShardPlan};

use super::*;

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

/// (stage, shard id) → the shard's current key.
pub(super) fn shard_keys(plans: &[StagePlan]) -> HashMap<(String, String), ShardKey> {
    plans
        .iter()
        .flat_map(|p| {
            p.shards
                .iter()
                .map(move |s| ((p.name().to_string(), s.plan.id.clone()), s.key))
        })
        .collect()
}

impl Engine {
    /// The plan of `recipe`, made once per engine and recipe: `status`, tags, snapshots, reads,
    /// `audit` and `export` share it (planning an object folder reads and hashes every mesh).
    /// `run` always plans afresh, since files may have changed since.
    pub fn planned(&self, recipe: &Recipe) -> Result<Arc<Vec<StagePlan>>> {
        let id = serde_json::to_string(&(
            recipe.seed,
            recipe
                .stages
                .iter()
                .map(|s| (&s.name, &s.params_json))
                .collect::<Vec<_>>(),
        ))
        .expect("parameters serialise");
        let mut cache = self.plans.lock().expect("plan cache");
        if let Some((k, p)) = &*cache
            && *k == id
        {
            return Ok(p.clone());
        }
        let p = Arc::new(self.plan(recipe)?);
        *cache = Some((id, p.clone()));
        Ok(p)
    }

    /// Plan `recipe` afresh and remember it for `planned` (what `run` does).
    pub(super) fn replan(&self, recipe: &Recipe) -> Result<Arc<Vec<StagePlan>>> {
        *self.plans.lock().expect("plan cache") = None;
        self.planned(recipe)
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
            let mut upstream_params: BTreeMap<String, serde_json::Value> = BTreeMap::new();
            let present: std::collections::BTreeSet<&str> =
                recipe.stages.iter().map(|s| s.name.as_str()).collect();
            for input in crate::dag::effective_inputs(&rs.name, &self.registry, &present) {
                let sp = out
                    .iter()
                    .find(|p| p.name() == input)
                    .expect("dag order puts inputs first");
                upstream_params.insert(input.to_string(), sp.stage.key_params(&sp.params));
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
                upstream_params: &upstream_params,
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
}
