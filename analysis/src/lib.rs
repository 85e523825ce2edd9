//! graspforge's label analysis: `audit` (polars), `diff`, `export` and the HTML report. A
//! crate of its own so that the engine's and the physics' tests never compile polars; the
//! `scores` stage is plain Rust and lives with the other stages.

use graspforge_pipeline::Registry;

pub mod audit;
pub mod diff;
pub mod evaluation;
pub mod export;
pub mod report;
pub mod timing;
pub mod training;

/// Every stage this build knows (this crate adds none).
pub fn registry() -> Registry {
    graspforge_stages::registry()
}
