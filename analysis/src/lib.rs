//! graspforge's label analysis: the `scores` stage (plain Rust), and `audit` (polars), `diff`,
//! `export` and the HTML report. A crate of its own so that the engine's and the physics' tests
//! never compile polars.

use graspforge_pipeline::{Registry, boxed};

pub mod audit;
pub mod diff;
pub mod export;
pub mod report;
pub mod scores;

/// Every stage this build knows: the core stages plus those of this crate.
pub fn registry() -> Registry {
    let mut r = graspforge_stages::registry();
    r.register(boxed(scores::Scores));
    r
}
