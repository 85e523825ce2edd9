//! graspforge's engine: stages as pure functions over logical shards, content-addressed
//! Parquet shards in an object store, a create-only commit log, resume, status, verify, gc and
//! tags. It knows nothing of grasps: stages plug in through [`stage::Stage`].

pub mod checkpoint;
pub mod dag;
pub mod engine;
pub mod error;
pub mod faults;
pub mod key;
pub mod log;
pub mod params;
pub mod parquet_io;
pub mod progress;
pub mod recipe;
pub mod stage;
pub mod store;

pub use engine::{Engine, RunOptions, RunReport};
pub use error::{PipelineError, Result, StageError, panic_message};
pub use key::{ShardKey, derive_seed};
pub use params::{ParamDoc, Params};
pub use recipe::{Cut, Recipe, RecipeFile};
pub use stage::{
    DynStage, InputReader, ItemProgress, NoProgress, NoScratch, ParamProblem, PlanContext,
    Registry, Reject, Scratch, ShardContext, ShardOutput, ShardPlan, Stage, StageInfo, boxed,
};
pub use store::Store;
#[cfg(test)]
mod tests;
