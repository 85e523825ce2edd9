//! The engine: plans shards and their keys, runs the missing ones in parallel, writes their
//! Parquet files, commits them, and answers status / verify / gc / tag.

use std::sync::{Arc, Mutex};
use std::time::{SystemTime, UNIX_EPOCH};

use crate::key::ShardKey;
use crate::stage::Registry;
use crate::store::Store;

mod maintenance;
mod plan;
mod reads;
mod run;
mod status;
mod tags;

pub use maintenance::{GcReport, Problem, RepairReport, Repaired, VerifyReport};
pub use plan::{KeyedShard, StagePlan};
pub use run::{RunOptions, RunReport, ShardFailure, StageRunReport, Worker};
pub use status::{ShardCost, StageCosts, StageStatus, StaleShard, StatusReport};
pub use tags::{Snapshot, Tag, TagShard};

use plan::shard_keys;
use reads::StoreReader;

pub const STAGES_PREFIX: &str = "stages";
/// Shards' working files until they commit (see `Scratch`); never part of the dataset.
pub const SCRATCH_PREFIX: &str = "_scratch";
pub const RECIPE_RECORD: &str = "_meta/recipe.json";
pub const TAGS_PREFIX: &str = "_tags";

pub struct Engine {
    pub store: Store,
    pub registry: Registry,
    /// The last recipe planned by `planned` (by its identity), so that one command plans once.
    plans: Mutex<Option<(String, Arc<Vec<StagePlan>>)>>,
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
        Engine {
            store,
            registry,
            plans: Mutex::new(None),
        }
    }
}
