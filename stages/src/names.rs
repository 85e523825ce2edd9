//! Every stage's name, in one place: recipes, store paths (`stages/<name>/`), the DAG's
//! edges and the tools that read a stage's tables all use these.

pub const OBJECTS: &str = "objects";
pub const SPLITS: &str = "splits";
pub const SCENES: &str = "scenes";
pub const CLOUDS: &str = "clouds";
pub const CENTRES: &str = "centres";
pub const CANDIDATES: &str = "candidates";
pub const COLLISION: &str = "collision";
pub const SIMULATE: &str = "simulate";
pub const SCORES: &str = "scores";
pub const TRAIN: &str = "train";
pub const EVALUATE: &str = "evaluate";
pub const EVAL_SUMMARY: &str = "eval_summary";
