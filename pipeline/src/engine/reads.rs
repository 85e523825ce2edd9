//! Reads: committed tables and inputs, for exports, replays and audits.

use std::collections::HashMap;
use std::sync::{Arc, Mutex};

use arrow_array::RecordBatch;

use crate::error::{PipelineError, Result, StageError};
use crate::key::ShardKey;
use crate::log::{CommitEntry, Log};
use crate::parquet_io::{self};
use crate::recipe::Recipe;
use crate::stage::InputReader;
use crate::store::Store;

use super::*;

pub(super) fn read_committed(
    store: &Store,
    e: &CommitEntry,
    table: &str,
) -> Result<Vec<RecordBatch>> {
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

pub(super) struct StoreReader<'a> {
    pub(super) store: &'a Store,
    pub(super) log: Arc<Mutex<Log>>,
    pub(super) keys: &'a HashMap<(String, String), ShardKey>,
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

impl Engine {
    /// Call `f` with a reader of the shards committed under `recipe`'s current keys (what a
    /// shard of the recipe would read), e.g. to replay part of a stage's work for a person.
    pub fn with_inputs<R>(
        &self,
        recipe: &Recipe,
        f: impl FnOnce(&dyn InputReader) -> R,
    ) -> Result<R> {
        let plans = self.planned(recipe)?;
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

    /// One committed shard's batches of `table`, by key.
    pub fn read_key(&self, key: &ShardKey, table: &str) -> Result<Vec<RecordBatch>> {
        let log = Log::load(&self.store)?;
        let e = log
            .get(key)
            .ok_or_else(|| PipelineError::Usage(format!("shard {key} is not committed")))?;
        read_committed(&self.store, e, table)
    }

    /// The commits of a stage's planned shards under `recipe`'s current keys, in plan order
    /// (a shard not yet committed is left out).
    pub fn committed(&self, recipe: &Recipe, stage: &str) -> Result<Vec<CommitEntry>> {
        let plans = self.planned(recipe)?;
        let sp = plans
            .iter()
            .find(|p| p.name() == stage)
            .ok_or_else(|| PipelineError::Usage(format!("the recipe has no stage {stage}")))?;
        let log = Log::load(&self.store)?;
        Ok(sp
            .shards
            .iter()
            .filter_map(|s| log.get(&s.key).cloned())
            .collect())
    }

    /// Read a committed table of a stage: every shard's batches, in plan order.
    pub fn read_table(
        &self,
        recipe: &Recipe,
        stage: &str,
        table: &str,
    ) -> Result<Vec<RecordBatch>> {
        let mut out = Vec::new();
        for e in self.committed(recipe, stage)? {
            out.extend(read_committed(&self.store, &e, table)?);
        }
        Ok(out)
    }
}
