//! The held-out split rule that `splits` decides and `scenes` applies: which objects are
//! novel, and each scene's split and tag, both from the seed per item.

use graspforge_pipeline::derive_seed;
use serde::{Deserialize, Serialize};

use crate::names::SPLITS as NAME;

/// The rule, as `scenes` receives it through the plan.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Rule {
    pub seed: u64,
    pub train: f64,
    pub val: f64,
    pub novel_test: f64,
    /// Novel object ids, sorted.
    pub novel: Vec<String>,
}

/// A uniform draw in [0, 1) from (recipe seed, stage, item).
pub fn unit(seed: u64, stage: &str, item: &str) -> f64 {
    (derive_seed(seed, stage, item) >> 11) as f64 / (1u64 << 53) as f64
}

impl Rule {
    /// (split, tag) of a scene.
    pub fn scene(&self, scene: &str) -> (&'static str, &'static str) {
        let u = unit(self.seed, NAME, &format!("scene/{scene}"));
        if u < self.train {
            ("train", "similar")
        } else if u < self.train + self.val {
            ("val", "similar")
        } else if unit(self.seed, NAME, &format!("scene-tag/{scene}")) < self.novel_test {
            ("test", "novel")
        } else {
            ("test", "similar")
        }
    }
    pub fn is_novel(&self, object: &str) -> bool {
        self.novel
            .binary_search_by(|o| o.as_str().cmp(object))
            .is_ok()
    }
}

/// What `plan` hands `run_shard`: the rule and the object ids it was decided over.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct SplitsPlan {
    pub rule: Rule,
    pub objects: Vec<String>,
}
