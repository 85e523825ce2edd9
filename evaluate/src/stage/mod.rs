//! The `evaluate` stage (grasps of the trained model and of the two baselines, executed in
//! simulation: AP on the test scenes, clutter removal on fresh scenes of novel objects) and
//! `eval_summary` (the AP, GSR and DR table over all of them).

mod ap;
mod clutter;
mod evaluate;
mod rows;
mod summary;

pub use evaluate::{EvalPlan, Evaluate, EvaluateParams, Method, Setup, ShardKind, Upstream};
pub use rows::{CloudRow, GraspRow};
pub use summary::{EvalSummary, SummaryRow, summarise};
