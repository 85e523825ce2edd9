//! What a stage is: a pure function from (parameters, seed, upstream shards, external inputs)
//! to Arrow tables for one shard at a time. The engine alone stores, caches and commits.

use std::any::Any;
use std::collections::BTreeMap;
use std::sync::Arc;

use arrow_array::RecordBatch;
use graspforge_schemas::TableSchema;
use serde::Serialize;
use serde::de::DeserializeOwned;
use serde_json::Value;

use crate::error::{PipelineError, Result, StageError};
use crate::key::ShardKey;
use crate::params::{ParamDoc, Params};

/// One logical shard a stage will produce, decided by `plan` before anything runs.
#[derive(Debug, Clone)]
pub struct ShardPlan {
    /// Stable logical id (e.g. an object id, a scene number).
    pub id: String,
    /// Digest of external inputs (a mesh file's bytes); enters the key.
    pub fingerprint: Option<String>,
    /// Upstream shards this shard reads: (stage, shard id). Their keys enter this shard's key.
    pub reads: Vec<(String, String)>,
    /// Stage-private data for `run_shard` (a file path...). Not part of the key: whatever in it
    /// matters must be covered by `fingerprint` or the parameters.
    pub data: Value,
}

impl ShardPlan {
    /// A shard with no fingerprint, upstream reads or plan data.
    pub fn new(id: impl Into<String>) -> Self {
        ShardPlan {
            id: id.into(),
            fingerprint: None,
            reads: Vec::new(),
            data: Value::Null,
        }
    }
    /// The same shard carrying `data` (a stage's own plan type) for `run_shard`.
    pub fn with_data<T: Serialize>(mut self, data: &T) -> Self {
        self.data = serde_json::to_value(data).expect("plan data serialises");
        self
    }
    /// This shard's plan data as the type `plan` wrote.
    pub fn data<T: DeserializeOwned>(&self) -> Result<T, StageError> {
        plan_data(&self.id, &self.data)
    }
}

fn plan_data<T: DeserializeOwned>(id: &str, v: &Value) -> Result<T, StageError> {
    serde_json::from_value(v.clone()).map_err(|e| {
        StageError::new(format!(
            "shard {id}: plan data is not a {}: {e}",
            std::any::type_name::<T>()
        ))
    })
}

/// An upstream shard as planned, with its key and what it reads in turn (so a stage can read
/// its upstream's inputs too, e.g. `clouds` reads the object meshes a scene uses).
#[derive(Debug, Clone)]
pub struct PlannedShard {
    pub id: String,
    pub key: ShardKey,
    pub reads: Vec<(String, String)>,
    /// The upstream stage's plan-time data for this shard.
    pub data: Value,
}

impl PlannedShard {
    /// The upstream stage's plan data for this shard, as the type it wrote.
    pub fn data<T: DeserializeOwned>(&self) -> Result<T, StageError> {
        plan_data(&self.id, &self.data)
    }
}

/// What `plan` sees.
pub struct PlanContext<'a> {
    pub recipe_seed: u64,
    /// For every input stage, its planned shards in plan order.
    pub upstream: &'a BTreeMap<String, Vec<PlannedShard>>,
    /// For every input stage, its full parameters (defaults filled in) as its key holds them.
    /// A stage that uses them must make its shards' keys depend on them: read a shard of that
    /// stage (whose key covers its parameters), or put them in the shard's fingerprint.
    pub upstream_params: &'a BTreeMap<String, Value>,
}

impl PlanContext<'_> {
    /// The planned shards of input `stage`, or an error naming it if the recipe has none
    /// (an optional input the recipe left out, or a stage that forgot to declare an input).
    pub fn upstream(&self, stage: &str) -> Result<&[PlannedShard], StageError> {
        self.upstream
            .get(stage)
            .map(Vec::as_slice)
            .ok_or_else(|| StageError::new(format!("no planned shards of input stage `{stage}`")))
    }

    /// The parameters of input `stage`, typed (an evaluation runs its trials with the
    /// `simulate` stage's physics, for instance).
    pub fn upstream_params<T: DeserializeOwned>(&self, stage: &str) -> Result<T, StageError> {
        let v = self
            .upstream_params
            .get(stage)
            .ok_or_else(|| StageError::new(format!("no parameters of input stage `{stage}`")))?;
        serde_json::from_value(v.clone())
            .map_err(|e| StageError::new(format!("the parameters of input stage `{stage}`: {e}")))
    }
}

/// Reads committed upstream tables for `run_shard`.
pub trait InputReader: Sync {
    fn read(
        &self,
        stage: &str,
        shard_id: &str,
        table: &str,
    ) -> Result<Vec<RecordBatch>, StageError>;
}

/// What `run_shard` sees.
pub struct ShardContext<'a> {
    pub recipe_seed: u64,
    /// derive_seed(recipe seed, stage, shard id): the only source of this shard's randomness.
    pub seed: u64,
    pub inputs: &'a dyn InputReader,
    /// Item-level progress for long shards (trials, rays…); reporting is optional.
    pub progress: &'a dyn ItemProgress,
    /// Durable working files of this shard (a training run's epoch checkpoints).
    pub scratch: &'a dyn Scratch,
}

/// Durable working files of a long shard, such as a training run's epoch checkpoints. The
/// engine keeps them in the store under the shard's key (`_scratch/<stage>/<key>/`), so a
/// run killed mid-shard finds them again, and a changed key never sees another key's files.
/// They are not part of the dataset: no commit lists them, and the engine deletes them once
/// the shard is committed. A stage must produce the same output whether or not it resumed.
pub trait Scratch: Sync {
    /// The file saved under `name`, if any.
    fn load(&self, _name: &str) -> Result<Option<Vec<u8>>, StageError> {
        Ok(None)
    }
    /// Save `bytes` under `name`, replacing what was there in one step (never half-written).
    fn save(&self, _name: &str, _bytes: &[u8]) -> Result<(), StageError> {
        Ok(())
    }
}

/// Scratch space that keeps nothing: every shard starts from the beginning.
pub struct NoScratch;
impl Scratch for NoScratch {}

/// Progress within a shard, for stages whose shards are long: announce how many items a shard
/// has, then count them off. The engine turns it into a second bar with a rate and an ETA.
pub trait ItemProgress: Sync {
    fn items(&self, _total: u64) {}
    fn done(&self, _n: u64) {}
    /// A short live note beside the bar (a training run's loss and examples/s).
    fn message(&self, _msg: &str) {}
}

/// Progress that goes nowhere.
pub struct NoProgress;
impl ItemProgress for NoProgress {}

/// An item a stage refused, with the reason.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Reject {
    pub item: String,
    pub file: Option<String>,
    pub field: Option<String>,
    /// Stable snake_case code, one per kind of failure.
    pub reason: String,
    pub detail: String,
}

/// A shard's result.
#[derive(Debug, Default)]
pub struct ShardOutput {
    /// Batches per output table; every declared table is written, empty if absent here.
    pub tables: BTreeMap<String, Vec<RecordBatch>>,
    pub rejects: Vec<Reject>,
    pub metrics: BTreeMap<String, f64>,
    /// Wall-clock figures of the shard's work (seconds, say of each training epoch). They
    /// differ run to run, so no table or metric holds them: the engine records them in the
    /// commit's provenance, beside the shard's own wall time.
    pub timings: BTreeMap<String, f64>,
}

/// A parameter problem found by `Stage::check`, with the parameter's path inside the stage.
#[derive(Debug, Clone)]
pub struct ParamProblem {
    pub path: String,
    pub message: String,
}

impl ParamProblem {
    pub fn new(path: &str, message: impl Into<String>) -> Self {
        ParamProblem {
            path: path.to_string(),
            message: message.into(),
        }
    }
    /// `Err` of a problem at `path`, for `check`'s early returns.
    pub fn err<T>(path: &str, message: impl Into<String>) -> Result<T, ParamProblem> {
        Err(ParamProblem::new(path, message))
    }
}

/// A stage's static facts: what the engine, `stages --json` and the docs know of it without
/// running it. A stage declares them once, as `pub const INFO: StageInfo` beside its impl.
#[derive(Debug, Clone, Copy)]
pub struct StageInfo {
    pub name: &'static str,
    /// Bump whenever the stage's output for the same inputs changes.
    pub version: u32,
    pub description: &'static str,
    /// Stages this one reads.
    pub inputs: &'static [&'static str],
    /// Stages this one reads when the recipe has them (e.g. `scenes` reads `splits` if the
    /// recipe holds objects out).
    pub optional_inputs: &'static [&'static str],
    /// Output tables (the engine adds `rejects`), each built once by its schema function.
    pub tables: &'static [fn() -> TableSchema],
    /// If the stage reports item progress (`ShardContext::progress`), what its items are called.
    pub item_unit: Option<&'static str>,
}

/// A stage, with typed parameters.
pub trait Stage: Send + Sync + 'static {
    /// Declared with `params!`: docs, defaults, units and ranges in one place.
    type Params: Serialize + DeserializeOwned + Default + Params + Send + Sync + 'static;

    /// The stage's static facts, declared once.
    const INFO: StageInfo;
    /// The facts the engine sees: `INFO` (a stage whose facts depend on how it was built,
    /// as the engine's test stages do, overrides this).
    fn info(&self) -> StageInfo {
        Self::INFO
    }
    /// Semantic checks beyond types, declared ranges and finiteness (ranges, existence of a folder...).
    fn check(&self, _params: &Self::Params) -> Result<(), ParamProblem> {
        Ok(())
    }
    /// Parameters left out of the key: those whose effect is fully covered by each shard's
    /// fingerprint (a folder's path) or by the plan (how many shards there are), or that reach
    /// only the provenance (a speed probe's timing), not any shard's content. Default: none.
    const NOT_IN_KEY: &'static [&'static str] = &[];
    /// The parameters as they enter the key: all of them but `NOT_IN_KEY`.
    fn key_params(&self, params: &Self::Params) -> Value {
        let mut v = serde_json::to_value(params).expect("parameters serialise");
        if let Value::Object(m) = &mut v {
            for k in Self::NOT_IN_KEY {
                let removed = m.remove(*k);
                debug_assert!(
                    removed.is_some(),
                    "NOT_IN_KEY names {k}, which is no parameter"
                );
            }
        }
        v
    }
    fn plan(&self, params: &Self::Params, ctx: &PlanContext) -> Result<Vec<ShardPlan>, StageError>;
    fn run_shard(
        &self,
        params: &Self::Params,
        shard: &ShardPlan,
        ctx: &ShardContext,
    ) -> Result<ShardOutput, StageError>;
}

/// Parsed parameters of some stage.
pub type AnyParams = Arc<dyn Any + Send + Sync>;

/// The object-safe face of a stage the engine works with: its facts, then parse, plan and
/// run. The accessors below only read `info()`.
pub trait DynStage: Send + Sync {
    fn info(&self) -> StageInfo;
    fn name(&self) -> &'static str {
        self.info().name
    }
    fn version(&self) -> u32 {
        self.info().version
    }
    fn description(&self) -> &'static str {
        self.info().description
    }
    fn item_unit(&self) -> Option<&'static str> {
        self.info().item_unit
    }
    fn inputs(&self) -> Vec<&'static str> {
        self.info().inputs.to_vec()
    }
    fn optional_inputs(&self) -> Vec<&'static str> {
        self.info().optional_inputs.to_vec()
    }
    fn tables(&self) -> Vec<TableSchema> {
        self.info().tables.iter().map(|t| t()).collect()
    }
    /// Every parameter, as its `params!` declaration documents it.
    fn parameters(&self) -> Vec<ParamDoc>;
    /// Defaults as JSON.
    fn default_params(&self) -> Value;
    /// Parse a stage table from a recipe; errors name `origin` and the key path.
    fn parse_params(
        &self,
        table: toml::Table,
        origin: &str,
        prefix: &str,
    ) -> Result<(AnyParams, Value)>;
    fn key_params(&self, params: &AnyParams) -> Value;
    fn plan(&self, params: &AnyParams, ctx: &PlanContext) -> Result<Vec<ShardPlan>, StageError>;
    fn run_shard(
        &self,
        params: &AnyParams,
        shard: &ShardPlan,
        ctx: &ShardContext,
    ) -> Result<ShardOutput, StageError>;
}

struct Typed<S>(S);

impl<S: Stage> Typed<S> {
    fn params<'a>(&self, p: &'a AnyParams) -> &'a S::Params {
        p.downcast_ref::<S::Params>()
            .expect("parameters parsed by this stage")
    }
}

impl<S: Stage> DynStage for Typed<S> {
    fn info(&self) -> StageInfo {
        self.0.info()
    }
    fn parameters(&self) -> Vec<ParamDoc> {
        S::Params::docs()
    }
    fn default_params(&self) -> Value {
        serde_json::to_value(S::Params::default()).expect("parameters serialise")
    }
    fn parse_params(
        &self,
        table: toml::Table,
        origin: &str,
        prefix: &str,
    ) -> Result<(AnyParams, Value)> {
        let value = toml::Value::Table(table);
        let parsed: S::Params = serde_path_to_error::deserialize(value).map_err(|e| {
            let inner = e.path().to_string();
            let path = if inner == "." || inner.is_empty() {
                prefix.to_string()
            } else {
                format!("{prefix}.{inner}")
            };
            PipelineError::Recipe {
                origin: origin.to_string(),
                path,
                message: e.into_inner().to_string(),
            }
        })?;
        parsed
            .check_declared()
            .and_then(|()| self.0.check(&parsed))
            .map_err(|p| PipelineError::Recipe {
                origin: origin.to_string(),
                path: format!("{prefix}.{}", p.path),
                message: p.message,
            })?;
        let json = serde_json::to_value(&parsed).expect("parameters serialise");
        Ok((Arc::new(parsed), json))
    }
    fn key_params(&self, params: &AnyParams) -> Value {
        self.0.key_params(self.params(params))
    }
    fn plan(&self, params: &AnyParams, ctx: &PlanContext) -> Result<Vec<ShardPlan>, StageError> {
        self.0.plan(self.params(params), ctx)
    }
    fn run_shard(
        &self,
        params: &AnyParams,
        shard: &ShardPlan,
        ctx: &ShardContext,
    ) -> Result<ShardOutput, StageError> {
        self.0.run_shard(self.params(params), shard, ctx)
    }
}

/// Box a typed stage for the registry.
pub fn boxed<S: Stage>(s: S) -> Arc<dyn DynStage> {
    Arc::new(Typed(s))
}

/// The set of stages a binary knows, in registration order.
#[derive(Clone, Default)]
pub struct Registry {
    stages: Vec<Arc<dyn DynStage>>,
    /// Versions of the numeric crates, recorded in every commit's provenance.
    pub numerics: BTreeMap<String, String>,
}

impl Registry {
    pub fn new() -> Self {
        Self::default()
    }
    pub fn register(&mut self, s: Arc<dyn DynStage>) -> &mut Self {
        assert!(
            self.get(s.name()).is_none(),
            "stage {} registered twice",
            s.name()
        );
        self.stages.push(s);
        self
    }
    pub fn get(&self, name: &str) -> Option<&Arc<dyn DynStage>> {
        self.stages.iter().find(|s| s.name() == name)
    }
    pub fn all(&self) -> &[Arc<dyn DynStage>] {
        &self.stages
    }
    pub fn names(&self) -> Vec<&'static str> {
        self.stages.iter().map(|s| s.name()).collect()
    }
}
