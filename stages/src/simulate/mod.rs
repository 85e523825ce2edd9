//! Stage `simulate`: every candidate that passed `collision` is executed in physics, in its
//! cluttered scene, and labelled (`trial.rs` has the physics and both procedures). One shard
//! per scene; its key covers the scene, its objects, its candidates and their collision verdicts.
//!
//! Which candidates: all that passed, or at most `max_trials_per_object` per object, drawn
//! without replacement from the shard's seed (a uniform subset, not the first ones, so that the
//! subset spans the object's centres, directions, angles and depths). Trials run in candidate
//! order; each builds its own world, so a label never depends on which trials ran before it.

pub mod replay;
pub mod study;
pub mod trial;

use crate::names;
use std::collections::{BTreeMap, HashSet};
use std::sync::Arc;

use arrow_array::{Float32Array, RecordBatch, StringArray, UInt8Array, UInt32Array};
use graspforge_datasets::gripper::Gripper;
use graspforge_pipeline::{
    ParamDoc, ParamProblem, PlanContext, ShardContext, ShardOutput, ShardPlan, Stage, StageError,
    StageInfo,
};
use graspforge_schemas::{
    BatchBuilder, BatchError, candidates as cschema, collisions as colschema, scenes as sschema,
    simulations as schema,
};
use parry3d::math::Pose;
use rand::SeedableRng;
use rand::seq::SliceRandom;
use rand_chacha::ChaCha8Rng;
use rapier3d::glamx::Mat3;
use rapier3d::prelude::SharedShape;

use super::trial::{
    GripperModel, NoObserver, Outcome, Procedure, TrialBody, TrialParams, TrialResult, TrialScene,
};
use crate::common::bodies::{Body, load_body};
use crate::common::columns::Rows;
use crate::common::inputs::{CandidateKey, candidate_key, candidate_pose, plan_per_scene};

pub const NAME: &str = names::SIMULATE;

/// The stage's parameters are the trial's (`trial::TrialParams`).
pub type SimulateParams = TrialParams;

fn procedures(p: &SimulateParams) -> Vec<Procedure> {
    p.procedures
        .iter()
        .filter_map(|s| Procedure::parse(s))
        .collect()
}

/// An object's physics (convex hull shapes built once), not yet placed.
pub fn trial_body(b: &Body) -> TrialBody {
    TrialBody {
        instance: 0,
        shapes: b
            .hulls
            .iter()
            .filter_map(|h| SharedShape::convex_hull(h))
            .collect(),
        mass: b.mass as f32,
        // Row-major in the table; symmetric, so columns equal rows.
        inertia: Mat3::from_cols_array(&b.inertia.map(|x| x as f32)),
        friction: b.friction as f32,
        pose: Pose::IDENTITY,
    }
}

/// The scene's objects for physics, read from `scenes` and `objects`.
pub fn trial_scene(ctx: &ShardContext, scene: &str) -> Result<TrialScene, StageError> {
    let mut shapes: BTreeMap<(String, u32), Option<Arc<TrialBody>>> = BTreeMap::new();
    let mut bodies = Vec::new();
    let placed = ctx
        .inputs
        .read(crate::names::SCENES, scene, sschema::SCENE_OBJECTS)?;
    for o in crate::common::inputs::placed(&placed)? {
        let k = (o.object.clone(), o.scale.to_bits());
        if !shapes.contains_key(&k) {
            let body =
                load_body(ctx, &o.object)?.map(|b| Arc::new(trial_body(&b.scaled(o.scale as f64))));
            shapes.insert(k.clone(), body);
        }
        let Some(Some(proto)) = shapes.get(&k) else {
            continue;
        };
        let mut body = (**proto).clone();
        body.instance = o.instance;
        body.pose = o.pose;
        bodies.push(Arc::new(body));
    }
    Ok(TrialScene { bodies })
}

/// The candidates of `scene` that passed `collision`, in candidate order, with their poses.
pub fn passed_candidates(
    ctx: &ShardContext,
    scene: &str,
) -> Result<Vec<(CandidateKey, Pose)>, StageError> {
    let mut passed: HashSet<CandidateKey> = HashSet::new();
    for b in ctx
        .inputs
        .read(crate::names::COLLISION, scene, colschema::COLLISIONS)?
    {
        let r = Rows::new(colschema::COLLISIONS, &b);
        for i in 0..r.len() {
            if r.opt_bool("pass", i)? == Some(true) {
                passed.insert(candidate_key(&r, i)?);
            }
        }
    }
    let mut out = Vec::new();
    for b in ctx
        .inputs
        .read(crate::names::CANDIDATES, scene, cschema::CANDIDATES)?
    {
        let r = Rows::new(cschema::CANDIDATES, &b);
        for i in 0..r.len() {
            let k = candidate_key(&r, i)?;
            if passed.contains(&k) {
                out.push((k, candidate_pose(&r, i)?));
            }
        }
    }
    Ok(out)
}

/// At most `cap` per instance (0 = all), a seeded uniform subset, kept in candidate order.
fn choose(all: Vec<(CandidateKey, Pose)>, cap: u32, seed: u64) -> Vec<(CandidateKey, Pose)> {
    if cap == 0 {
        return all;
    }
    let mut by_instance: BTreeMap<u32, Vec<usize>> = BTreeMap::new();
    for (i, (k, _)) in all.iter().enumerate() {
        by_instance.entry(k.0).or_default().push(i);
    }
    let mut r = ChaCha8Rng::seed_from_u64(seed);
    let mut keep = vec![false; all.len()];
    for idx in by_instance.values_mut() {
        idx.shuffle(&mut r);
        for &i in idx.iter().take(cap as usize) {
            keep[i] = true;
        }
    }
    all.into_iter()
        .zip(keep)
        .filter_map(|(c, k)| k.then_some(c))
        .collect()
}

/// The stage's static facts, in one place.
pub const INFO: StageInfo = StageInfo {
    name: NAME,
    version: 2,
    description: "dynamic grasp trials (rapier3d) of the candidates that passed collision: tug and released procedures",
    inputs: &[
        names::OBJECTS,
        names::SCENES,
        names::CANDIDATES,
        names::COLLISION,
    ],
    optional_inputs: &[],
    tables: &[schema::simulations],
    item_unit: Some("trials"),
};

pub struct Simulate;

impl Stage for Simulate {
    type Params = SimulateParams;

    fn info(&self) -> StageInfo {
        INFO
    }

    fn param_docs(&self) -> Vec<ParamDoc> {
        let d = |name, unit, doc| ParamDoc { name, unit, doc };
        vec![
            d(
                "gripper",
                "",
                "the gripper `collision` checked: `fetch`, `franka_panda`, or a TOML path (needs a [dynamics] table)",
            ),
            d(
                "procedures",
                "",
                "labels to compute: `tug` (approach, close, lift, 5 tugs) and/or `released` (the authors' table-lowering test)",
            ),
            d(
                "max_trials_per_object",
                "",
                "at most this many trials per object, a seeded uniform subset of those that passed (0 = all)",
            ),
            d("dt", "s", "physics time step"),
            d("solver_iterations", "", "rapier solver iterations per step"),
            d(
                "contact_frequency",
                "Hz",
                "natural frequency of contact constraints (rapier's default 30 lets 60 N fingers sink centimetres into light objects)",
            ),
            d(
                "contact_damping",
                "",
                "damping ratio of contact constraints (rapier's default 10)",
            ),
            d(
                "pgs_iterations",
                "",
                "inner Gauss-Seidel iterations per solver iteration (rapier's default 1)",
            ),
            d(
                "contact_slop",
                "m",
                "penetration the contact solver leaves uncorrected (rapier's default 0.005)",
            ),
            d(
                "contact_recycling",
                "",
                "let rapier reuse the contact points of pairs that barely moved (rapier's default true)",
            ),
            d(
                "settle_time",
                "s",
                "before the approach the scene settles this long with the gripper at its start; displacements count from there (at least one step)",
            ),
            d(
                "contact_memory",
                "s",
                "a finger counts as touching the target if it touched it within this long (0 = this step only)",
            ),
            d(
                "coulomb_friction",
                "",
                "one Coulomb friction constraint per contact point instead of rapier's simplified model",
            ),
            d(
                "finger_coupling",
                "1/s",
                "a finger ahead of the other by x closes x × this slower, as linked parallel fingers do (0 = independent fingers)",
            ),
            d(
                "grip_force_per_weight",
                "",
                "the fingers close with at most this many times the target's weight (0 = the gripper's full force)",
            ),
            d(
                "force_ramp",
                "s",
                "the finger force rises linearly from 0 to the gripper's over this time once closing starts (0 = at once)",
            ),
            d(
                "contact_prediction",
                "m",
                "distance within which contacts are predicted (rapier's default 0.02 lets speculative contacts kick bodies a centimetre apart)",
            ),
            d(
                "penetration_tolerance",
                "m",
                "a gripper part deeper than this inside an object or the table, at the start or during the approach, makes the trial `collided`",
            ),
            d(
                "pregrasp_offset",
                "m",
                "`tug`: the palm starts this far back along the gripper's +z",
            ),
            d(
                "approach_speed",
                "m/s",
                "`tug`: palm speed on the way to the grasp pose",
            ),
            d(
                "approach_displacement",
                "m",
                "`tug`: an object pushed farther than this during the approach makes the trial `collided` (independent of mass)",
            ),
            d("close_timeout", "s", "longest closing phase"),
            d(
                "stall_speed",
                "m/s",
                "a finger slower than this for stall_time has stalled",
            ),
            d(
                "stall_time",
                "s",
                "how long both fingers must be stalled to end the closing",
            ),
            d("lift_height", "m", "`tug`: how far the palm lifts"),
            d("lift_speed", "m/s", "`tug`: lift speed"),
            d(
                "tug_duration",
                "s",
                "`tug`: duration of each of the 5 pulls",
            ),
            d(
                "tug_g",
                "g",
                "`tug`: pull force in multiples of the target's weight",
            ),
            d(
                "rise_tolerance",
                "m",
                "`tug`: the target must end within this of the palm's rise",
            ),
            d(
                "object_friction",
                "",
                "friction of every object; negative = each object's own",
            ),
            d("table_friction", "", "friction of the table"),
            d("table_half", "m", "half size of the table top"),
            d(
                "dynamic_radius",
                "m",
                "objects farther than this from the grasp point are fixed (0 = all dynamic)",
            ),
            d(
                "explode_speed",
                "m/s",
                "a body faster than this (or non-finite) makes the trial `unstable`",
            ),
            d(
                "released_table_speed",
                "m/s",
                "`released`: table speed downwards (0.002 m per 0.01 s step)",
            ),
            d(
                "released_duration",
                "s",
                "`released`: how long the table goes down",
            ),
            d(
                "released_threshold",
                "m",
                "`released`: success if the target's height changes by at least this",
            ),
        ]
    }
    fn check(&self, p: &SimulateParams) -> Result<(), ParamProblem> {
        let bad = |path: &str, message: String| ParamProblem {
            path: path.into(),
            message,
        };
        let g = Gripper::load(&p.gripper).map_err(|e| bad("gripper", e.to_string()))?;
        GripperModel::from_gripper(&g).map_err(|e| bad("gripper", e))?;
        if p.procedures.is_empty() {
            return Err(bad(
                "procedures",
                "name at least one of tug, released".into(),
            ));
        }
        if let Some(x) = p.procedures.iter().find(|s| Procedure::parse(s).is_none()) {
            return Err(bad(
                "procedures",
                format!("unknown procedure {x:?} (tug, released)"),
            ));
        }
        for (name, v) in [
            ("dt", p.dt),
            ("approach_speed", p.approach_speed),
            ("lift_speed", p.lift_speed),
            ("contact_frequency", p.contact_frequency),
            ("explode_speed", p.explode_speed),
            ("table_half", p.table_half),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(bad(name, format!("must be positive, got {v}")));
            }
        }
        if p.dt > 0.05 {
            return Err(bad(
                "dt",
                format!("{} s is too coarse for grasping (≤ 0.05)", p.dt),
            ));
        }
        for (name, v) in [
            ("contact_damping", p.contact_damping),
            ("contact_slop", p.contact_slop),
            ("force_ramp", p.force_ramp),
            ("grip_force_per_weight", p.grip_force_per_weight),
            ("finger_coupling", p.finger_coupling),
            ("contact_memory", p.contact_memory),
            ("settle_time", p.settle_time),
            ("approach_displacement", p.approach_displacement),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(bad(name, format!("must be a finite number ≥ 0, got {v}")));
            }
        }
        if p.pgs_iterations == 0 {
            return Err(bad("pgs_iterations", "must be at least 1".into()));
        }
        if p.solver_iterations == 0 {
            return Err(bad("solver_iterations", "must be at least 1".into()));
        }
        Ok(())
    }
    fn plan(&self, _p: &SimulateParams, ctx: &PlanContext) -> Result<Vec<ShardPlan>, StageError> {
        let mut plans = plan_per_scene(ctx, names::COLLISION)?;
        for p in &mut plans {
            p.reads.push((names::CANDIDATES.into(), p.id.clone()));
        }
        Ok(plans)
    }
    fn run_shard(
        &self,
        p: &SimulateParams,
        shard: &ShardPlan,
        ctx: &ShardContext,
    ) -> Result<ShardOutput, StageError> {
        let gripper = Gripper::load(&p.gripper).map_err(StageError::caused_by)?;
        let model = GripperModel::from_gripper(&gripper).map_err(StageError::new)?;
        let scene = trial_scene(ctx, &shard.id)?;
        let todo = choose(
            passed_candidates(ctx, &shard.id)?,
            p.max_trials_per_object,
            ctx.seed,
        );
        let procedures = procedures(p);
        ctx.progress.items(todo.len() as u64);
        let mut rows = Vec::with_capacity(todo.len());
        let mut out = ShardOutput::default();
        let mut steps = 0u64;
        for (key, pose) in &todo {
            let mut results: [Option<TrialResult>; 2] = [None, None];
            for &proc_ in &procedures {
                let r = super::trial::run(&scene, key.0, &model, pose, proc_, p, &mut NoObserver)
                    .ok_or_else(|| {
                    StageError::new(format!(
                        "scene {}: candidate of instance {} whose object is not in the scene",
                        shard.id, key.0
                    ))
                })?;
                steps += r.steps as u64;
                *out.metrics
                    .entry(format!(
                        "{}.{}",
                        if proc_ == Procedure::Tug {
                            "tug"
                        } else {
                            "released"
                        },
                        r.outcome.name()
                    ))
                    .or_default() += 1.0;
                results[proc_.slot()] = Some(r);
            }
            rows.push((*key, results));
            ctx.progress.done(1);
        }
        out.metrics.insert("trials".into(), todo.len() as f64);
        out.metrics.insert("steps".into(), steps as f64);
        out.tables.insert(
            schema::SIMULATIONS.into(),
            vec![batch(&shard.id, &rows).map_err(StageError::caused_by)?],
        );
        Ok(out)
    }
}

type Row = (CandidateKey, [Option<TrialResult>; 2]);

fn batch(scene: &str, rows: &[Row]) -> Result<RecordBatch, BatchError> {
    let n = rows.len();
    let key =
        |f: fn(&CandidateKey) -> u32| UInt32Array::from_iter_values(rows.iter().map(|r| f(&r.0)));
    let idx =
        |f: fn(&CandidateKey) -> u8| UInt8Array::from_iter_values(rows.iter().map(|r| f(&r.0)));
    let table = schema::simulations();
    let mut b = BatchBuilder::new(&table)
        .col("scene_id", StringArray::from(vec![scene; n]))?
        .col("instance_id", key(|k| k.0))?
        .col("centre_id", key(|k| k.1))?
        .col("direction_index", idx(|k| k.2))?
        .col("angle_index", idx(|k| k.3))?
        .col("depth_index", idx(|k| k.4))?;
    for proc_ in Procedure::ALL {
        let (slot, name) = (proc_.slot(), proc_.name());
        fn at(r: &Row, slot: usize) -> Option<&TrialResult> {
            r.1[slot].as_ref()
        }
        let trial = |r| at(r, slot);
        // NaN (e.g. no lift happened) is stored as null.
        let get = |f: fn(&TrialResult) -> f32| {
            Float32Array::from_iter(rows.iter().map(|r| trial(r).map(f).filter(|v| !v.is_nan())))
        };
        b = b
            .col(
                &format!("{name}_score"),
                UInt8Array::from_iter(rows.iter().map(|r| trial(r).map(|t| t.score()))),
            )?
            .col(
                &format!("{name}_outcome"),
                StringArray::from_iter(rows.iter().map(|r| trial(r).map(|t| t.outcome.name()))),
            )?
            .col(
                &format!("{name}_steps"),
                UInt32Array::from_iter(rows.iter().map(|r| trial(r).map(|t| t.steps))),
            )?
            .col(&format!("{name}_height_change"), get(|t| t.height_change))?
            .col(
                &format!("{name}_max_other_displacement"),
                get(|t| t.max_other_displacement),
            )?;
        if proc_ == Procedure::Tug {
            b = b
                .col("tug_decide_time", get(|t| t.decide_time))?
                .col("tug_closing_displacement", get(|t| t.closing_displacement))?
                .col("tug_slip_distance", get(|t| t.slip_distance))?;
        }
    }
    b.finish()
}

/// The outcome names, for reports (kept equal to the schema's list by a test).
pub fn outcome_names() -> Vec<&'static str> {
    Outcome::ALL.iter().map(|o| o.name()).collect()
}

#[cfg(test)]
mod tests {
    #[test]
    fn outcome_names_match_the_schema() {
        assert_eq!(
            super::outcome_names(),
            graspforge_schemas::simulations::OUTCOMES.to_vec()
        );
    }
}
