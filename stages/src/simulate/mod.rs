//! Stage `simulate`: every candidate that passed `collision` is executed in physics, in its
//! cluttered scene, and labelled (`trial.rs` has the physics and both procedures). One shard
//! per scene; its key covers the scene, its objects, its candidates and their collision verdicts.
//!
//! Which candidates: all that passed, or at most `max_trials_per_object` per object, drawn
//! without replacement from the shard's seed (a uniform subset, not the first ones, so that the
//! subset spans the object's centres, directions, angles and depths). Trials run in candidate
//! order; each builds its own world, so a label never depends on which trials ran before it.

#[cfg(any(test, feature = "cases"))]
pub mod cases;
pub mod outcome;
pub mod probe;
pub mod replay;
pub mod study;
pub mod trial;

use crate::names;
use std::collections::{BTreeMap, HashSet};
use std::sync::Arc;

use arrow_array::{Float32Array, RecordBatch, StringArray, UInt8Array, UInt32Array};
use graspforge_datasets::gripper::Gripper;
use graspforge_pipeline::params::{POSITIVE, up_to};
use graspforge_pipeline::{
    ParamProblem, PlanContext, ShardContext, ShardOutput, ShardPlan, Stage, StageError, StageInfo,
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
    GripperModel, NoObserver, Outcome, Procedure, TrialBody, TrialResult, TrialScene,
};
use crate::common::bodies::{Body, load_body};
use crate::common::columns::Rows;
use crate::common::inputs::{CandidateKey, candidate_key, candidate_pose, plan_per_scene};
use crate::common::inputs::{GripperPlan, scene_support};

pub const NAME: &str = names::SIMULATE;

graspforge_pipeline::params! {
    /// The `simulate` stage's parameters: which trials to run (the first two), the physics of
    /// each trial (all that `run` reads), and whether to time the speed probe (the last).
    pub struct SimulateParams {
        /// Procedures to label with: `tug`, `released`, or both.
        pub procedures: Vec<Procedure> = vec![Procedure::Tug, Procedure::Released], unit "list";
        /// At most this many trials per object (0 = every candidate that passed).
        pub max_trials_per_object: u32 = 0, unit "count";
        /// Physics time step.
        pub dt: f64 = 1.0 / 120.0, unit "s", range up_to(0.05);
        /// Rapier solver iterations per step.
        pub solver_iterations: u32 = 8, unit "count", range 1..;
        /// Natural frequency of contact constraints (Hz; rapier's default is 30, soft enough that
        /// a finger pressing 60 N sinks centimetres into a light object).
        pub contact_frequency: f64 = 300.0, unit "Hz", range POSITIVE;
        /// Damping ratio of contact constraints (rapier's default 10).
        pub contact_damping: f64 = 10.0, unit "1", range 0.0..;
        /// Inner Gauss-Seidel iterations per solver iteration (rapier's default 1).
        pub pgs_iterations: u32 = 1, unit "count", range 1..;
        /// Penetration (m) the contact solver leaves uncorrected (rapier's default 0.005, a fifth
        /// of a small object).
        pub contact_slop: f64 = 0.005, unit "m", range 0.0..;
        /// Whether rapier may reuse the contact points of a pair that moved less than 10 slops
        /// since they were computed (rapier's default: yes).
        pub contact_recycling: bool = true, unit "flag";
        /// Before the approach, the scene settles this long (s) with the gripper at its start, so
        /// that displacements are measured from rest in this integrator (at least one step).
        pub settle_time: f64 = 0.1, unit "s", range 0.0..;
        /// A finger counts as touching the target if it touched it within this long (s): one
        /// step without a contact point (a contact flickering at the prediction distance) is not a
        /// lost grip (0 = this step only).
        pub contact_memory: f64 = 0.0, unit "s", range 0.0..;
        /// One Coulomb friction constraint per contact point (true) instead of rapier's default
        /// simplified model (one per group of four contacts plus a twist constraint).
        pub coulomb_friction: bool = true, unit "flag";
        /// Coupling of the two fingers while each closes on its own (before the shared-travel
        /// hold, `grip_compliance`, or throughout without it), 1/s: a finger ahead of the other
        /// by x closes `x` × this slower. It acts through the motors' target speeds, so it
        /// cannot hold two fingers that are both at their force limit (0 = none).
        pub finger_coupling: f64 = 0.0, unit "1/s", range 0.0..;
        /// Once both fingers touch something, hold them to one shared travel, as a parallel
        /// gripper's controller holds one width (0 = independent fingers throughout, each a
        /// force-limited velocity motor). Both motors then target the same travel, at most this
        /// far (m) past the fingers' mean travel, with a stiffness of the squeeze ÷ this: each
        /// finger squeezes with the set force, and a motion of the pair along the closing axis
        /// meets twice that stiffness. See docs/reference.md, "the close's end".
        pub grip_compliance: f64 = 0.001, unit "m", range 0.0..;
        /// Damping ratio of the shared-travel hold, on a finger's mass (`grip_compliance`).
        pub grip_damping_ratio: f64 = 1.0, unit "1", range 0.0..;
        /// Force limit of each finger under the shared-travel hold, × the squeeze
        /// (`grip_compliance`).
        pub grip_force_cap: f64 = 3.0, unit "1", range POSITIVE;
        /// The fingers close with at most this many times the target's weight (0 = the gripper's
        /// full force). A rigid Coulomb grip holds whatever the squeeze above its threshold
        /// (μ · 2F ≥ the load), while 60 N on a gram-scale object is beyond what the contact
        /// solver resolves; see docs/reference.md.
        pub grip_force_per_weight: f64 = 100.0, unit "1", range 0.0..;
        /// The finger force rises linearly from 0 to the gripper's over this time (s) once the
        /// fingers start closing (0 = the full force at once).
        pub force_ramp: f64 = 0.0, unit "s", range 0.0..;
        /// Distance (m) within which contacts are predicted (rapier's default 0.02 lets
        /// speculative contacts kick bodies that are a centimetre apart).
        pub contact_prediction: f64 = 0.002, unit "m";
        /// A gripper part deeper than this (m) inside an object or the table, at the start or
        /// during the approach, makes the trial `collided`.
        pub penetration_tolerance: f64 = 0.005, unit "m";
        /// `tug`: the palm starts this far back along the gripper's +z.
        pub pregrasp_offset: f64 = 0.05, unit "m";
        /// `tug`: palm speed on the way to the grasp pose.
        pub approach_speed: f64 = 0.2, unit "m/s", range POSITIVE;
        /// An object that a gripper part touches during the approach and that has moved farther
        /// than this (m) makes the trial `collided` (a displacement, so the test does not depend on
        /// the object's mass).
        pub approach_displacement: f64 = 0.005, unit "m", range 0.0..;
        /// Longest closing phase.
        pub close_timeout: f64 = 1.5, unit "s";
        /// A finger closing slower than this (m/s) for `stall_time` has stalled.
        pub stall_speed: f64 = 0.002, unit "m/s";
        /// How long both fingers must be stalled to end the closing.
        pub stall_time: f64 = 0.05, unit "s";
        /// `tug`: how far the palm lifts.
        pub lift_height: f64 = 0.10, unit "m";
        /// `tug`: lift speed.
        pub lift_speed: f64 = 0.2, unit "m/s", range POSITIVE;
        /// `tug`: duration of each of the 5 pulls.
        pub tug_duration: f64 = 0.5, unit "s";
        /// `tug`: pull force in multiples of the target's weight.
        pub tug_g: f64 = 1.0, unit "g";
        /// `tug`: the target must end within this of the palm's rise.
        pub rise_tolerance: f64 = 0.03, unit "m";
        /// Friction of every object; negative = each object's own (from `objects`).
        pub object_friction: f64 = -1.0, unit "1";
        /// With `influence_margin` = 0 only: objects farther than this (m, AABB to grasp point)
        /// from the grasp point are fixed; 0 = every object is dynamic.
        pub dynamic_radius: f64 = 0.0, unit "m";
        /// Simulate only the objects the trial can reach (0 = all, or `dynamic_radius`): the
        /// target, every object whose box meets the gripper's swept box (the open gripper at
        /// its start, grasp and lifted poses, and the target's box raised by `lift_height`)
        /// grown by this margin (m), and every object whose box touches one of those (what
        /// they rest on or lean against). The rest are fixed where they stand. On the demo,
        /// 0.02 keeps 99.8% of `tug` and 98.1% of `released` scores of all-dynamic at 1.4× the
        /// speed (docs/reference.md, "Physics").
        pub influence_margin: f64 = 0.02, unit "m", range 0.0..;
        /// Rapier's continuous collision detection: each step, every dynamic body whose farthest
        /// point moves more than half its CCD thickness (about a quarter of its thinnest part's
        /// width) is swept against the fixed bodies and moved back to its first impact. Off by
        /// default: the sweep integrates every convex part's mass properties anew each step
        /// (18% of a step in clutter), and without it 99.7% of `tug` and 99.8% of `released`
        /// scores stay the same on real-object scenes (docs/reference.md, "Physics").
        pub ccd: bool = false, unit "flag";
        /// How far (m) rapier's broad phase fattens each collider's box to keep its pairs
        /// between steps (rapier: 4% of its length unit, 0.04 at the unit of 1 m). Every pair
        /// of fattened boxes that overlap is a narrow-phase pair, looked at each step whether
        /// it touches or not: at 4 cm a step in clutter has about 550 pairs for 95 solver
        /// contacts. Set through rapier's length unit, with every length rapier scales by that
        /// unit (slop, prediction, recycle distance, corrective and top speeds, sleep speed)
        /// set back to its value at the unit of 1 m. At 1.5 cm trials are 1.45× faster and the
        /// labels agree with the fine reference as well as rapier's 4 cm; at 5 mm 1.75× faster
        /// but about 2 points fewer `tug` scores agree (docs/reference.md, "Physics").
        pub broad_phase_skin: f64 = 0.015, unit "m", range POSITIVE;
        /// A dynamic body whose points all move slower than about `sleep_speed` for this long
        /// (s) sleeps, with its island: rapier leaves it out of the solver and the narrow and
        /// broad phases until something wakes it. The fingers never sleep, and before every
        /// step the trial wakes each sleeping body the gripper could touch in that step
        /// (`trial::World::wake_near_gripper`), so the gripper never meets a sleeping body,
        /// which rapier would solve a step late and whose palm contact it could leave out of
        /// the solver while the pair is recycled.
        /// A bystander that rests through the settle and that nothing moving nears sleeps
        /// from the approach on. Rapier's default is 0.5 s, at which bystanders slept only
        /// late in a `tug` trial. Must be above zero (at zero every body would sleep at once)
        /// (docs/reference.md, "Physics", `sleep_time`).
        pub sleep_time: f64 = 0.05, unit "s", range POSITIVE;
        /// The speed (m/s) under which a body can sleep (`sleep_time`). Rapier compares half
        /// a step's drift of a body's farthest point with this speed times the step, so a body
        /// slower than twice it sleeps: 2 cm/s at 0.01. Rapier's default is 0.05 at its unit
        /// of 1 m; 0 keeps every body awake.
        pub sleep_speed: f64 = 0.01, unit "m/s", range 0.0..;
        /// A body faster than this (or non-finite) makes the trial `unstable`.
        pub explode_speed: f64 = 20.0, unit "m/s", range POSITIVE;
        /// `released`: table speed (m/s, 0.002 m per 0.01 s step), duration (s), height threshold.
        pub released_table_speed: f64 = 0.2, unit "m/s";
        /// `released`: how long the table goes down.
        pub released_duration: f64 = 1.0, unit "s";
        /// `released`: success if the target's height changes by at least this.
        pub released_threshold: f64 = -0.10, unit "m";
        /// `released`: the trial fails as soon as the target is this far below the threshold
        /// and no finger touches it, instead of lowering the table for the whole
        /// `released_duration` (0 = never decide early). Measured to change no outcome
        /// (docs/reference.md, "Physics").
        pub released_decided_margin: f64 = 0.01, unit "m", range 0.0..;
        /// A phase that only holds its loads (`tug`'s lift and each pull, `released`'s
        /// descent) ends at once when the target has been steady for `steady_time`: held, it
        /// and both fingers move rigidly with the palm, no point faster than this relative to
        /// it, and nothing but the gripper touches them; or, in `released`, it rests among
        /// resting bodies with the gripper wholly above it. That is an equilibrium of the
        /// phase's constant loads, so the palm, the fingers and a held target are carried to
        /// where the palm ends the phase, and the rest of the scene is frozen for the skipped
        /// time (0 = always simulate). Measured, not proven: docs/reference.md ("Physics").
        pub steady_speed: f64 = 0.003, unit "m/s", range 0.0..;
        /// How long a state must stay steady (`steady_speed`) before its phase is skipped.
        pub steady_time: f64 = 0.05, unit "s", range 0.0..;
        /// Time the speed probe (`probe.rs`: the trial benchmark's fixed 14 clutter trials)
        /// before each shard's trials, and again after them when they ran over
        /// `PROBE_AGAIN_AFTER_S`, into the commit's provenance, so that `timing-report` can read
        /// the run at the machine's speed. About 0.2% of a Sim-Grasp shard; it changes no
        /// output, so it is not part of the key.
        pub speed_probe: bool = true, unit "flag";
    }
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

/// A gripper (`fetch`, `franka_panda` or a TOML path) for physics: it needs a [dynamics] table.
pub fn gripper_model(name: &str) -> Result<GripperModel, StageError> {
    let g = Gripper::load(name).map_err(StageError::caused_by)?;
    GripperModel::from_gripper(&g).map_err(StageError::new)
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
    Ok(TrialScene {
        bodies,
        support: scene_support(ctx, scene)?
            .ok_or_else(|| StageError::new(format!("scene {scene} was rejected by `scenes`")))?,
    })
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

/// A shard whose trials ran longer than this (s) times the speed probe again after them, so
/// that its figure spans the shard; a short shard's one probe before them is close enough.
pub const PROBE_AGAIN_AFTER_S: f64 = 20.0;

pub struct Simulate;

impl Stage for Simulate {
    type Params = SimulateParams;

    /// The stage's static facts, in one place.
    const INFO: StageInfo = StageInfo {
        name: NAME,
        // 3: touches and penetrations read from the poses now (`trial::World::gaps`), which
        // changes labels without changing a parameter, so stored trials are rebuilt.
        // 4 (5f928d1, reverted in 88afe63): bystanders slept from the approach on.
        // 5: bystanders sleep from the approach on (`sleep_time`, `sleep_speed`), and the
        // gripper wakes a sleeping body before it can touch it; past 4 so that a store
        // written by the reverted 4 is rebuilt.
        // 6: an `unstable` trial's score is null (unknown), no longer 0 (a failure).
        version: 6,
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
    const NOT_IN_KEY: &'static [&'static str] = &["speed_probe"];

    fn check(&self, p: &SimulateParams) -> Result<(), ParamProblem> {
        if p.procedures.is_empty() {
            return Err(ParamProblem::new(
                "procedures",
                "name at least one of tug, released",
            ));
        }
        Ok(())
    }
    fn plan(&self, _p: &SimulateParams, ctx: &PlanContext) -> Result<Vec<ShardPlan>, StageError> {
        // The gripper is the one `collision` checked (its plan data), loaded here once so that
        // a gripper without a [dynamics] table fails the plan, not every shard.
        let collision = ctx.upstream(names::COLLISION)?;
        let mut plans = plan_per_scene(ctx, names::COLLISION)?;
        for (p, c) in plans.iter_mut().zip(collision) {
            let g: GripperPlan = c.data()?;
            gripper_model(&g.gripper)?;
            p.reads.push((names::CANDIDATES.into(), p.id.clone()));
            p.data = serde_json::to_value(&g).expect("plan data serialises");
        }
        Ok(plans)
    }
    fn run_shard(
        &self,
        p: &SimulateParams,
        shard: &ShardPlan,
        ctx: &ShardContext,
    ) -> Result<ShardOutput, StageError> {
        let model = gripper_model(&shard.data::<GripperPlan>()?.gripper)?;
        let todo = choose(
            passed_candidates(ctx, &shard.id)?,
            p.max_trials_per_object,
            ctx.seed,
        );
        if todo.is_empty() {
            // Nothing passed (or `scenes` rejected the scene): no world to build.
            return Ok(ShardOutput::default());
        }
        let scene = trial_scene(ctx, &shard.id)?;
        let procedures = &p.procedures;
        let mut probes = Vec::new();
        if p.speed_probe {
            probes.push(probe::time_workload());
        }
        let t0 = std::time::Instant::now();
        ctx.progress.items(todo.len() as u64);
        let mut rows = Vec::with_capacity(todo.len());
        let mut out = ShardOutput::default();
        let mut steps = 0u64;
        for (key, pose) in &todo {
            let mut results: [Option<TrialResult>; 2] = [None, None];
            for &proc_ in procedures {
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
        if p.speed_probe && t0.elapsed().as_secs_f64() > PROBE_AGAIN_AFTER_S {
            probes.push(probe::time_workload());
        }
        if !probes.is_empty() {
            // Wall-clock figures are not content: provenance, not metrics `diff` compares.
            out.timings.insert(
                schema::PROBE_MS_PER_TRIAL.into(),
                probes.iter().sum::<f64>() / probes.len() as f64,
            );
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
                UInt8Array::from_iter(rows.iter().map(|r| trial(r).and_then(|t| t.score()))),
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
