//! Stage `splits`: which objects are held out as novel, and the rule that puts scenes into
//! train / val / test. It runs before `scenes` (an optional input of it), because the split must
//! exist before a scene's objects are drawn:
//!
//! - an object is novel when u(seed, object id) < `novel_objects` (u uniform in [0, 1) from
//!   `derive_seed(recipe seed, "splits", object id)`): adding objects to a set never moves the
//!   others between seen and novel;
//! - a scene is test when u(seed, scene id) ≥ `train + val`, val when ≥ `train`, else train;
//!   a test scene is tagged `novel` when a second draw is < `novel_test`, else `similar`.
//!
//! `scenes` reads the rule from this stage's plan (so its keys cover it), draws train, val and
//! similar test scenes from the seen objects only and novel test scenes from the novel objects
//! only, and writes the `splits` table (scene → split, tag). This stage writes
//! `object_splits`.

use crate::names;
use std::sync::Arc;

use arrow_array::{BooleanArray, StringArray};
use graspforge_pipeline::{
    ParamProblem, PlanContext, ShardContext, ShardOutput, ShardPlan, Stage, StageError, StageInfo,
};
use graspforge_schemas::BatchBuilder;
use graspforge_schemas::splits as schema;

pub const NAME: &str = names::SPLITS;

graspforge_pipeline::params! {
    pub struct SplitsParams {
        /// Fractions of scenes in train and val (test gets the rest).
        pub train: f64 = 0.8, unit "1";
        /// Fraction of scenes in val (test gets the rest).
        pub val: f64 = 0.1, unit "1";
        /// Fraction of objects held out as novel.
        pub novel_objects: f64 = 0.1, unit "1";
        /// Fraction of test scenes tagged novel (made of novel objects only).
        pub novel_test: f64 = 0.5, unit "1";
    }
}

pub use crate::common::split_rule::{Rule, SplitsPlan, unit};

pub struct Splits;

impl Stage for Splits {
    type Params = SplitsParams;

    /// The stage's static facts, in one place.
    const INFO: StageInfo = StageInfo {
        name: NAME,
        version: 1,
        description: "held-out novel objects and the train/val/test rule for scenes (runs before scenes)",
        inputs: &[names::OBJECTS],
        optional_inputs: &[],
        tables: &[schema::object_splits],
        item_unit: None,
    };

    fn check(&self, p: &SplitsParams) -> Result<(), ParamProblem> {
        for (name, v) in [
            ("train", p.train),
            ("val", p.val),
            ("novel_objects", p.novel_objects),
            ("novel_test", p.novel_test),
        ] {
            if !(0.0..=1.0).contains(&v) {
                return Err(ParamProblem {
                    path: name.into(),
                    message: format!("a fraction in [0, 1], got {v}"),
                });
            }
        }
        if p.train + p.val > 1.0 + 1e-12 {
            return Err(ParamProblem {
                path: "val".into(),
                message: format!("train + val = {} exceeds 1", p.train + p.val),
            });
        }
        Ok(())
    }
    fn plan(&self, p: &SplitsParams, ctx: &PlanContext) -> Result<Vec<ShardPlan>, StageError> {
        let mut ids: Vec<&str> = ctx
            .upstream(crate::names::OBJECTS)?
            .iter()
            .map(|o| o.id.as_str())
            .collect();
        ids.sort();
        let novel: Vec<String> = ids
            .iter()
            .filter(|o| unit(ctx.recipe_seed, NAME, &format!("object/{o}")) < p.novel_objects)
            .map(|o| o.to_string())
            .collect();
        let rule = Rule {
            seed: ctx.recipe_seed,
            train: p.train,
            val: p.val,
            novel_test: p.novel_test,
            novel,
        };
        // The object list is the shard's only input: it enters the key as the fingerprint.
        let fingerprint = blake3::hash(ids.join("\n").as_bytes()).to_hex().to_string();
        Ok(vec![
            ShardPlan {
                id: "all".into(),
                fingerprint: Some(fingerprint),
                reads: Vec::new(),
                data: serde_json::Value::Null,
            }
            .with_data(&SplitsPlan {
                rule,
                objects: ids.iter().map(|s| s.to_string()).collect(),
            }),
        ])
    }
    fn run_shard(
        &self,
        _p: &SplitsParams,
        shard: &ShardPlan,
        _ctx: &ShardContext,
    ) -> Result<ShardOutput, StageError> {
        let SplitsPlan { rule, objects: ids } = shard.data()?;
        let mut out = ShardOutput::default();
        out.metrics
            .insert("novel_objects".into(), rule.novel.len() as f64);
        out.metrics
            .insert("seen_objects".into(), (ids.len() - rule.novel.len()) as f64);
        let b = BatchBuilder::new(&schema::object_splits())
            .array(
                "object_id",
                Arc::new(StringArray::from_iter_values(ids.iter())),
            )?
            .array(
                "novel",
                Arc::new(BooleanArray::from_iter(
                    ids.iter().map(|o| Some(rule.is_novel(o))),
                )),
            )?
            .finish()
            .map_err(StageError::caused_by)?;
        out.tables.insert(schema::OBJECT_SPLITS.into(), vec![b]);
        Ok(out)
    }
}
