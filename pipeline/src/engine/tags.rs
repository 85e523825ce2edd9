//! Tags: named dataset versions, and snapshots of a tag or of the current shards.

use std::collections::BTreeMap;

use bytes::Bytes;
use serde::{Deserialize, Serialize};

use crate::error::{PipelineError, Result};
use crate::key::ShardKey;
use crate::log::Log;
use crate::recipe::{Recipe, RecipeRecord};

use super::*;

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

impl Engine {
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
        let plans = self.planned(recipe)?;
        let log = Log::load(&self.store)?;
        let mut complete = true;
        let mut stages = BTreeMap::new();
        for sp in plans.iter() {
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
            // A tag that already records this very dataset (the same recipe and shards; only
            // its creation time, and whether its recipe was a cut one, may differ) is left as
            // it is: tagging is idempotent.
            let existing = self.store.get(&path)?;
            let same = |b: &[u8]| -> Option<serde_json::Value> {
                let mut v: serde_json::Value = serde_json::from_slice(b).ok()?;
                let o = v.as_object_mut()?;
                o.remove("created_unix");
                o.get_mut("recipe")?.as_object_mut()?.remove("cut");
                Some(v)
            };
            let mine = serde_json::to_vec(&tag).expect("tags serialise");
            match (same(&existing), same(&mine)) {
                (Some(a), Some(b)) if a == b => {
                    return serde_json::from_slice(&existing).map_err(|e| PipelineError::Corrupt {
                        path,
                        message: e.to_string(),
                    });
                }
                _ => {
                    return Err(PipelineError::Usage(format!(
                        "tag {name} already exists and records another dataset (use --force \
                         to move it)"
                    )));
                }
            }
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
        for sp in self.planned(recipe)?.iter() {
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
}
