//! Stage `eval_summary`: the evaluation's table over every `evaluate` shard. AP Top-1 and
//! Top-k% per (method, split, cloud kind): per cloud, successes ÷ executed among the top 1
//! or top k% of its kept grasps (at least one), averaged over clouds, a cloud where the
//! method kept nothing counting 0; clutter removal's grasp success rate (successes ÷
//! attempts) and declutter rate (objects removed ÷ objects) per (method, split).

use std::collections::BTreeMap;
use std::sync::Arc;

use arrow_array::{Float64Array, RecordBatch, StringArray, UInt32Array};
use graspforge_pipeline::{
    ParamProblem, PlanContext, ShardContext, ShardOutput, ShardPlan, Stage, StageError, StageInfo,
};
pub use graspforge_schemas::evaluations::SummaryRow;
use graspforge_schemas::{BatchBuilder, evaluations as schema};
use graspforge_stages::columns::Rows;
use graspforge_stages::names;

pub const NAME: &str = names::EVAL_SUMMARY;

graspforge_pipeline::params! {
    pub struct EvalSummaryParams {
        /// The fractions of AP Top-k% besides Top-1 (each at most the 10% `evaluate` executes).
        pub top_fractions: Vec<f64> = vec![0.01, 0.05, 0.10], unit "list";
    }
}

/// The metric name of Top-k% for a fraction (0.05 → `top5pct`).
pub fn metric_name(fraction: f64) -> String {
    let pct = fraction * 100.0;
    if pct.fract() == 0.0 {
        format!("top{}pct", pct as u32)
    } else {
        format!("top{pct}pct")
    }
}

type Group = (String, String, String, String); // task, method, split, kind

/// The summary of `evaluations` and `evaluation_clouds` batches (what the stage commits, and
/// what a test recomputes by hand).
pub fn summarise(
    grasps: &[RecordBatch],
    clouds: &[RecordBatch],
    fractions: &[f64],
) -> Result<Vec<SummaryRow>, StageError> {
    // (scene, task, method, cloud, round) → success per rank.
    let mut ranked: BTreeMap<(String, String, String, u32, u32), Vec<(u32, bool)>> =
        BTreeMap::new();
    for b in grasps {
        let r = Rows::new(schema::EVALUATIONS, b);
        for i in 0..r.len() {
            ranked
                .entry((
                    r.str("scene_id", i)?,
                    r.str("task", i)?,
                    r.str("method", i)?,
                    r.u32("cloud_id", i)?,
                    r.u32("round", i)?,
                ))
                .or_default()
                .push((r.u32("rank", i)?, r.bool("success", i)?));
        }
    }
    // Per group: per-cloud AP per k (ap), or per-scene sums (clutter).
    let mut ap: BTreeMap<Group, Vec<Vec<f64>>> = BTreeMap::new();
    let mut empty: BTreeMap<Group, u32> = BTreeMap::new();
    let mut executed: BTreeMap<Group, u32> = BTreeMap::new();
    let mut kept_sum: BTreeMap<Group, (f64, u32)> = BTreeMap::new();
    // clutter: (group, scene) → (objects at round 0, attempts, successes)
    let mut scenes: BTreeMap<(Group, String), (u32, u32, u32)> = BTreeMap::new();
    for b in clouds {
        let r = Rows::new(schema::EVALUATION_CLOUDS, b);
        for i in 0..r.len() {
            let (scene, task, method) = (
                r.str("scene_id", i)?,
                r.str("task", i)?,
                r.str("method", i)?,
            );
            let g: Group = (
                task.clone(),
                method.clone(),
                r.str("split", i)?,
                r.str("cloud_kind", i)?,
            );
            let (cloud, round) = (r.u32("cloud_id", i)?, r.u32("round", i)?);
            let (kept, n) = (r.u32("kept", i)?, r.u32("executed", i)?);
            *executed.entry(g.clone()).or_default() += n;
            let k = kept_sum.entry(g.clone()).or_default();
            k.0 += kept as f64;
            k.1 += 1;
            if task == "clutter" {
                let e = scenes.entry((g, scene)).or_default();
                if round == 0 {
                    e.0 = r.u32("objects", i)?;
                }
                e.1 += n;
                e.2 += r.u32("successes", i)?;
                continue;
            }
            let outcomes = ranked
                .get(&(scene, task, method, cloud, round))
                .cloned()
                .unwrap_or_default();
            let mut per_k = Vec::with_capacity(fractions.len() + 1);
            for k in std::iter::once(None).chain(fractions.iter().map(Some)) {
                if kept == 0 || n == 0 {
                    per_k.push(0.0);
                    continue;
                }
                let want = match k {
                    None => 1,
                    Some(f) => ((kept as f64 * f).ceil() as u32).max(1),
                }
                .min(n);
                let ok = outcomes
                    .iter()
                    .filter(|(rank, s)| *rank < want && *s)
                    .count();
                per_k.push(ok as f64 / want as f64);
            }
            if kept == 0 {
                *empty.entry(g.clone()).or_default() += 1;
            }
            ap.entry(g).or_default().push(per_k);
        }
    }
    let mut out = Vec::new();
    let mean_kept = |g: &Group| kept_sum.get(g).map_or(0.0, |(s, n)| s / (*n).max(1) as f64);
    let row =
        |g: &Group, metric: String, value: Option<f64>, clouds: u32, empty: u32, grasps: u32| {
            SummaryRow {
                task: g.0.clone(),
                method: g.1.clone(),
                split: g.2.clone(),
                cloud_kind: g.3.clone(),
                metric,
                value,
                clouds,
                empty_clouds: empty,
                grasps,
                mean_kept: mean_kept(g),
            }
        };
    for (g, per_cloud) in &ap {
        let names =
            std::iter::once("top1".to_string()).chain(fractions.iter().map(|f| metric_name(*f)));
        for (k, name) in names.enumerate() {
            let mean = per_cloud.iter().map(|v| v[k]).sum::<f64>() / per_cloud.len() as f64;
            out.push(row(
                g,
                name,
                Some(100.0 * mean),
                per_cloud.len() as u32,
                empty.get(g).copied().unwrap_or(0),
                executed[g],
            ));
        }
    }
    let mut by: BTreeMap<Group, (u32, u32, u32, u32)> = BTreeMap::new();
    for ((g, _), (objects, attempts, ok)) in &scenes {
        let e = by.entry(g.clone()).or_default();
        e.0 += 1;
        e.1 += objects;
        e.2 += attempts;
        e.3 += ok;
    }
    for (g, (n, objects, attempts, ok)) in &by {
        let pct = |a: u32, b: u32| (b > 0).then(|| 100.0 * a as f64 / b as f64);
        out.push(row(g, "gsr".into(), pct(*ok, *attempts), *n, 0, *attempts));
        out.push(row(g, "dr".into(), pct(*ok, *objects), *n, 0, *attempts));
    }
    Ok(out)
}

pub struct EvalSummary;

impl Stage for EvalSummary {
    type Params = EvalSummaryParams;

    const INFO: StageInfo = StageInfo {
        name: NAME,
        version: 1,
        description: "The evaluation's table: AP Top-1 and Top-k% per method, split and cloud kind; clutter removal's grasp success and declutter rates",
        inputs: &[names::EVALUATE],
        optional_inputs: &[],
        tables: &[schema::evaluation_summary],
        item_unit: None,
    };

    fn check(&self, p: &EvalSummaryParams) -> Result<(), ParamProblem> {
        if p.top_fractions.iter().any(|f| !(*f > 0.0 && *f <= 0.10)) {
            return ParamProblem::err(
                "top_fractions",
                "each must be in (0, 0.10]: `evaluate` executes the top 10% of each cloud's grasps",
            );
        }
        Ok(())
    }

    fn plan(
        &self,
        _p: &EvalSummaryParams,
        ctx: &PlanContext,
    ) -> Result<Vec<ShardPlan>, StageError> {
        let mut sh = ShardPlan::new("all");
        sh.reads = ctx
            .upstream(names::EVALUATE)?
            .iter()
            .map(|s| (names::EVALUATE.to_string(), s.id.clone()))
            .collect();
        Ok(vec![sh])
    }

    fn run_shard(
        &self,
        p: &EvalSummaryParams,
        shard: &ShardPlan,
        ctx: &ShardContext,
    ) -> Result<ShardOutput, StageError> {
        let (mut g, mut c) = (Vec::new(), Vec::new());
        for (_, id) in &shard.reads {
            g.extend(ctx.inputs.read(names::EVALUATE, id, schema::EVALUATIONS)?);
            c.extend(
                ctx.inputs
                    .read(names::EVALUATE, id, schema::EVALUATION_CLOUDS)?,
            );
        }
        let rows = summarise(&g, &c, &p.top_fractions)?;
        let mut out = ShardOutput::default();
        for r in rows.iter().filter(|r| r.method == "model") {
            if let Some(v) = r.value {
                out.metrics.insert(
                    format!("{}.{}.{}.{}", r.task, r.split, r.cloud_kind, r.metric),
                    v,
                );
            }
        }
        let s = |f: fn(&SummaryRow) -> &str| {
            Arc::new(StringArray::from_iter_values(rows.iter().map(f)))
        };
        let u =
            |f: fn(&SummaryRow) -> u32| Arc::new(UInt32Array::from_iter_values(rows.iter().map(f)));
        let err = StageError::caused_by;
        let b = BatchBuilder::new(&schema::evaluation_summary())
            .array("task", s(|r| &r.task))
            .and_then(|b| b.array("method", s(|r| &r.method)))
            .and_then(|b| b.array("split", s(|r| &r.split)))
            .and_then(|b| b.array("cloud_kind", s(|r| &r.cloud_kind)))
            .and_then(|b| b.array("metric", s(|r| &r.metric)))
            .and_then(|b| {
                b.array(
                    "value",
                    Arc::new(Float64Array::from_iter(rows.iter().map(|r| r.value))),
                )
            })
            .and_then(|b| b.array("clouds", u(|r| r.clouds)))
            .and_then(|b| b.array("empty_clouds", u(|r| r.empty_clouds)))
            .and_then(|b| b.array("grasps", u(|r| r.grasps)))
            .and_then(|b| {
                b.array(
                    "mean_kept",
                    Arc::new(Float64Array::from_iter_values(
                        rows.iter().map(|r| r.mean_kept),
                    )),
                )
            })
            .and_then(|b| b.finish())
            .map_err(err)?;
        out.tables
            .insert(schema::EVALUATION_SUMMARY.into(), vec![b]);
        Ok(out)
    }
}
