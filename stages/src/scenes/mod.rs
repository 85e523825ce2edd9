//! Stage `scenes`: cluttered scenes assembled by dropping objects onto a table (rapier3d).
//! One shard per scene; its key includes the keys of the object shards it uses.
//!
//! Presets (docs/reference.md, "Splits and scenes"): `released` draws the object count
//! from 1..19 with weights of a normal pdf (mean 10.5, sd 5); `paper` uniformly from 1..20.
//! Both drop one object every 30 steps at x∈U(−0.2,0.2), y∈U(−0.05,0.05), z∈U(0.4,0.8),
//! tilted up to ±5° about each axis, settle (dt 0.01, at most 10 s), then remove objects whose
//! centre is above 0.3 m or outside ±0.4 m in x or y (the released code's values).

use crate::common::choices::{Preset, Support};
use crate::names;
use std::collections::BTreeMap;
use std::sync::Arc;

use arrow_array::{BooleanArray, Float64Array, RecordBatch, StringArray, UInt32Array, UInt64Array};
use graspforge_pipeline::{
    ParamProblem, PlanContext, Reject, ShardContext, ShardOutput, ShardPlan, Stage, StageError,
    StageInfo,
};
use graspforge_schemas::{BatchBuilder, scenes as schema};
use parry3d::mass_properties::MassProperties;
use parry3d::math::{Pose, Vector as Vec3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rapier3d::glamx::{Mat3, Quat};
use rapier3d::prelude::{ColliderBuilder, PhysicsWorld, RigidBodyBuilder, RigidBodyHandle};
use serde::{Deserialize, Serialize};

use crate::common::arrays::fixed_f64;
use crate::common::bodies::{Body, load_body};
use crate::common::inputs::SceneSupport;
use crate::common::split_rule::{Rule, SplitsPlan};
use graspforge_pipeline::params::POSITIVE;

pub const NAME: &str = names::SCENES;

/// A body whose centre drops below this height has left the table: it is removed from the
/// simulation and marked `fell_off_table`.
const FELL_BELOW: f64 = -0.2;

graspforge_pipeline::params! {
    pub struct ScenesParams {
        /// `released` or `paper`: the default object-count distribution.
        pub preset: Preset = Preset::Released, unit "choice";
        /// Number of scenes (not in a scene's key: a larger count keeps the scenes built).
        pub count: u32 = 4, unit "count";
        /// Override the preset's count range / distribution (0 = the preset's).
        pub min_objects: u32 = 0, unit "count";
        /// Most objects per scene (0: the preset's).
        pub max_objects: u32 = 0, unit "count";
        /// Normal-pdf weights over the count range (sd 0 = uniform); negative = the preset's.
        pub count_mean: f64 = -1.0, unit "1";
        /// Sd of the normal-pdf count weights; 0 = uniform (negative: the preset's).
        pub count_sd: f64 = -1.0, unit "1";
        /// Object-id prefix → draw weight (objects matching no prefix weigh 1).
        pub source_weights: BTreeMap<String, f64> = BTreeMap::new(), unit "map";
        /// One object is dropped every this many steps (released: 30).
        pub drop_interval_steps: u32 = 30, unit "steps";
        /// Drop position range in x (released: −0.2..0.2).
        pub drop_x: [f64; 2] = [-0.2, 0.2], unit "m";
        /// Drop position range in y (released: −0.05..0.05).
        pub drop_y: [f64; 2] = [-0.05, 0.05], unit "m";
        /// Drop height range (released: 0.4..0.8).
        pub drop_z: [f64; 2] = [0.4, 0.8], unit "m";
        /// Random tilt about each axis at drop, ± this (released: 5).
        pub tilt_deg: f64 = 5.0, unit "deg";
        /// Physics time step (released: 0.01).
        pub dt: f64 = 0.01, unit "s";
        /// Rapier solver iterations per step (8: worst measured interpenetration 2.3 mm at dt 0.01; 4 gave 6.1 mm).
        pub solver_iterations: u32 = 8, unit "count";
        /// Settling cap after the last drop (released: 10 s = 1000 steps).
        pub settle_max_steps: u32 = 1000, unit "steps";
        /// Settled once the kinetic energy per kilogram of all bodies stays below this for settle_window steps.
        pub settle_energy: f64 = 1e-5, unit "J/kg";
        /// Steps the energy must stay below settle_energy.
        pub settle_window: u32 = 20, unit "steps";
        /// Any body faster than this rejects the scene (exploded).
        pub explode_speed: f64 = 20.0, unit "m/s";
        /// A kept body faster than this at the step cap rejects the scene (not_settled).
        pub moving_speed: f64 = 0.05, unit "m/s";
        /// Objects whose centre ends above this are removed (released: 0.3).
        pub keep_max_z: f64 = 0.3, unit "m";
        /// Objects whose centre ends outside ± this in x or y are removed (released: 0.4).
        pub keep_max_xy: f64 = 0.4, unit "m";
        /// `table` or `bin`.
        pub support: Support = Support::Table, unit "choice";
        /// Half size of the square table top.
        pub table_half: f64 = SceneSupport::default().table_half, unit "m", range POSITIVE;
        /// Friction of the table and bin.
        pub table_friction: f64 = SceneSupport::default().table_friction, unit "1", range 0.0..;
        /// Inner half size of the bin in x, y.
        pub bin_half: [f64; 2] = [0.25, 0.2], unit "m";
        /// Height of the bin walls.
        pub bin_wall_height: f64 = 0.15, unit "m";
        /// Similar-test scenes (a `splits` stage): each instance's mesh is scaled by a seeded
        /// factor uniform in this range, as the paper's similar objects "differ in scale".
        pub similar_scale: [f64; 2] = [0.8, 1.25], unit "1";
    }
}

impl ScenesParams {
    /// (min, max, mean, sd) after applying the preset.
    pub fn count_distribution(&self) -> (u32, u32, f64, f64) {
        let (lo, hi, mean, sd) = match self.preset {
            Preset::Paper => (1, 20, 10.5, 0.0),
            Preset::Released => (1, 19, 10.5, 5.0),
        };
        (
            if self.min_objects > 0 {
                self.min_objects
            } else {
                lo
            },
            if self.max_objects > 0 {
                self.max_objects
            } else {
                hi
            },
            if self.count_mean >= 0.0 {
                self.count_mean
            } else {
                mean
            },
            if self.count_sd >= 0.0 {
                self.count_sd
            } else {
                sd
            },
        )
    }
}

/// What `plan` hands `run_shard`: the objects to drop, in order, and the scene's split and
/// tag when the recipe has a `splits` stage.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct ScenePlan {
    pub instances: Vec<String>,
    pub split: Option<[String; 2]>,
}

pub struct Scenes;

impl Stage for Scenes {
    type Params = ScenesParams;

    /// The stage's static facts, in one place.
    const INFO: StageInfo = StageInfo {
        name: NAME,
        version: 2,
        description: "Assemble cluttered scenes: drop objects one by one onto a table (rapier3d), settle, keep those at rest in the workspace.",
        inputs: &[names::OBJECTS],
        optional_inputs: &[names::SPLITS],
        tables: &[schema::scenes, schema::scene_objects],
        item_unit: None,
    };

    fn check(&self, p: &ScenesParams) -> Result<(), ParamProblem> {
        let [lo, hi] = p.similar_scale;
        if !(lo.is_finite() && hi.is_finite() && lo > 0.0 && lo <= hi) {
            return ParamProblem::err(
                "similar_scale",
                format!(
                    "{:?}: expected [min, max] with 0 < min ≤ max",
                    p.similar_scale
                ),
            );
        }
        let (lo, hi, _, _) = p.count_distribution();
        if lo == 0 || lo > hi {
            return ParamProblem::err("min_objects", format!("object range {lo}..{hi} is empty"));
        }
        if !(p.dt.is_finite() && p.dt > 0.0 && p.dt <= 0.1) {
            return ParamProblem::err("dt", format!("{} must be in (0, 0.1] s", p.dt));
        }
        if p.solver_iterations == 0 || p.drop_interval_steps == 0 {
            return ParamProblem::err(
                "solver_iterations",
                "solver_iterations and drop_interval_steps must be ≥ 1",
            );
        }
        for (name, r) in [
            ("drop_x", p.drop_x),
            ("drop_y", p.drop_y),
            ("drop_z", p.drop_z),
        ] {
            if !(r[0].is_finite() && r[1].is_finite() && r[0] <= r[1]) {
                return ParamProblem::err(name, format!("{r:?} is not a range"));
            }
        }
        for (k, w) in &p.source_weights {
            if !(w.is_finite() && *w >= 0.0) {
                return ParamProblem::err(
                    &format!("source_weights.{k}"),
                    format!("{w} must be ≥ 0"),
                );
            }
        }
        Ok(())
    }
    /// `count` says how many scenes there are (the plan), not what one is: a scene is drawn
    /// from its own seed (recipe seed, stage, scene id). So a larger count adds scenes and
    /// keeps the ones already built, as `objects.builtin_count` does.
    const NOT_IN_KEY: &'static [&'static str] = &["count"];
    fn plan(&self, p: &ScenesParams, ctx: &PlanContext) -> Result<Vec<ShardPlan>, StageError> {
        let objects = &ctx.upstream(crate::names::OBJECTS)?;
        if objects.is_empty() {
            return Err(StageError::new("the objects stage plans no objects"));
        }
        let weights: Vec<f64> = objects
            .iter()
            .map(|o| {
                p.source_weights
                    .iter()
                    .filter(|(k, _)| o.id.starts_with(k.as_str()))
                    .map(|(_, w)| *w)
                    .next_back()
                    .unwrap_or(1.0)
            })
            .collect();
        if weights.iter().all(|w| *w == 0.0) {
            return Err(StageError::new("source_weights give every object weight 0"));
        }
        // With a `splits` stage: each scene's split and tag, and the objects it may draw.
        let rule: Option<Rule> = match ctx.upstream.get(names::SPLITS) {
            Some(s) => Some(s[0].data::<SplitsPlan>()?.rule),
            None => None,
        };
        Ok((0..p.count)
            .map(|i| {
                let id = format!("{i:04}");
                let seed = graspforge_pipeline::derive_seed(ctx.recipe_seed, NAME, &id);
                let (split, weights) = match &rule {
                    None => (None, weights.clone()),
                    Some(rule) => {
                        let (mut split, mut tag) = rule.scene(&id);
                        let pool = |novel: bool| -> Vec<f64> {
                            objects
                                .iter()
                                .zip(&weights)
                                .map(|(o, w)| {
                                    if rule.is_novel(&o.id) == novel {
                                        *w
                                    } else {
                                        0.0
                                    }
                                })
                                .collect()
                        };
                        let mut w = pool(tag == "novel");
                        if tag == "novel" && w.iter().all(|x| *x == 0.0) {
                            // No novel objects to draw from: the scene tests seen objects.
                            tag = "similar";
                            split = "test";
                            w = pool(false);
                        }
                        (Some((split, tag)), w)
                    }
                };
                let drawn = draw_objects(p, seed, &weights);
                let ids: Vec<String> = drawn.iter().map(|&k| objects[k].id.clone()).collect();
                let mut reads: Vec<(String, String)> = ids
                    .iter()
                    .map(|o| (crate::names::OBJECTS.to_string(), o.clone()))
                    .collect();
                if split.is_some() {
                    reads.push((names::SPLITS.to_string(), "all".to_string()));
                }
                reads.sort();
                reads.dedup();
                ShardPlan {
                    id,
                    fingerprint: None,
                    reads,
                    data: serde_json::Value::Null,
                }
                .with_data(&ScenePlan {
                    instances: ids,
                    split: split.map(|(s, t)| [s.to_string(), t.to_string()]),
                })
            })
            .collect())
    }
    fn run_shard(
        &self,
        p: &ScenesParams,
        shard: &ShardPlan,
        ctx: &ShardContext,
    ) -> Result<ShardOutput, StageError> {
        let ScenePlan {
            instances: ids,
            split,
        } = shard.data()?;
        let mut cache: BTreeMap<String, Option<Arc<Body>>> = BTreeMap::new();
        for id in &ids {
            if !cache.contains_key(id) {
                cache.insert(id.clone(), load_body(ctx, id)?.map(Arc::new));
            }
        }
        // Similar-test scenes: one seeded scale per instance (recipe seed, stage, scene/instance).
        let similar = split
            .as_ref()
            .is_some_and(|[s, t]| s == "test" && t == "similar");
        let scales: Vec<f64> = (1..=ids.len())
            .map(|k| {
                let [lo, hi] = p.similar_scale;
                if !similar || lo == hi {
                    return if similar { lo } else { 1.0 };
                }
                let seed = graspforge_pipeline::derive_seed(
                    ctx.recipe_seed,
                    NAME,
                    &format!("{}/{k}", shard.id),
                );
                ChaCha8Rng::seed_from_u64(seed).random_range(lo..=hi)
            })
            .collect();
        let instances: Vec<(String, Option<Arc<Body>>)> = ids
            .iter()
            .zip(&scales)
            .map(|(id, &s)| {
                let b = cache[id].clone();
                let b = if s == 1.0 {
                    b
                } else {
                    b.map(|b| Arc::new(b.scaled(s)))
                };
                (id.clone(), b)
            })
            .collect();
        let mut out = ShardOutput::default();
        match assemble(p, ctx.seed, &instances) {
            Ok(a) => {
                out.metrics.insert("steps".into(), a.steps as f64);
                out.metrics.insert("kept".into(), a.kept() as f64);
                let (s, o) = tables(
                    &shard.id,
                    ctx.seed,
                    p,
                    split.as_ref(),
                    &instances,
                    &scales,
                    &a,
                )?;
                out.tables.insert(schema::SCENES.into(), vec![s]);
                out.tables.insert(schema::SCENE_OBJECTS.into(), vec![o]);
            }
            Err(f) => out.rejects.push(Reject {
                item: shard.id.clone(),
                file: None,
                field: f.body.map(|b| format!("instance {}", b + 1)),
                reason: f.reason.into(),
                detail: f.detail,
            }),
        }
        Ok(out)
    }
}

/// Draw how many objects and which (indices into `weights`), from the scene's seed.
pub fn draw_objects(p: &ScenesParams, seed: u64, weights: &[f64]) -> Vec<usize> {
    let mut r = ChaCha8Rng::seed_from_u64(seed ^ 0x5CE7E);
    let (lo, hi, mean, sd) = p.count_distribution();
    let counts: Vec<u32> = (lo..=hi).collect();
    let cw: Vec<f64> = counts
        .iter()
        .map(|&k| {
            if sd > 0.0 {
                (-0.5 * ((k as f64 - mean) / sd).powi(2)).exp()
            } else {
                1.0
            }
        })
        .collect();
    let n = counts[pick(&mut r, &cw)] as usize;
    let mut w = weights.to_vec();
    let available = w.iter().filter(|x| **x > 0.0).count();
    (0..n)
        .map(|_| {
            let k = pick(&mut r, &w);
            if n <= available {
                w[k] = 0.0; // without replacement while the set allows it
            }
            k
        })
        .collect()
}

fn pick(r: &mut ChaCha8Rng, w: &[f64]) -> usize {
    let total: f64 = w.iter().sum();
    let mut x = r.random_range(0.0..total);
    for (i, wi) in w.iter().enumerate() {
        if x < *wi {
            return i;
        }
        x -= wi;
    }
    w.iter().rposition(|wi| *wi > 0.0).unwrap_or(0)
}

/// A settled scene.
#[derive(Debug, Clone, PartialEq)]
pub struct Assembly {
    /// Per instance: final pose (None if the object was rejected upstream), removal reason.
    pub poses: Vec<Option<([f64; 3], [f64; 4])>>,
    pub removed: Vec<Option<&'static str>>,
    pub steps: u32,
    pub settled: bool,
    pub max_linvel: f64,
    pub max_angvel: f64,
    pub kinetic_energy: f64,
}

impl Assembly {
    pub fn kept(&self) -> usize {
        self.removed.iter().filter(|r| r.is_none()).count()
    }
}

/// Why a drop failed.
#[derive(Debug, Clone, PartialEq)]
pub struct DropFailure {
    pub reason: &'static str,
    pub detail: String,
    /// 0-based instance at fault, if one.
    pub body: Option<usize>,
}

/// Drop `instances` one by one and settle. Pure: the same inputs give the same poses, bit for
/// bit (rapier is deterministic for the same operations on the same platform).
pub fn assemble(
    p: &ScenesParams,
    seed: u64,
    instances: &[(String, Option<Arc<Body>>)],
) -> Result<Assembly, DropFailure> {
    let mut r = ChaCha8Rng::seed_from_u64(seed);
    let mut w = PhysicsWorld::new();
    w.gravity = Vec3::new(0.0, 0.0, -9.81);
    w.integration_parameters.dt = p.dt as f32;
    w.integration_parameters.num_solver_iterations = p.solver_iterations as usize;
    let fr = p.table_friction as f32;
    let th = p.table_half as f32;
    w.insert_collider(
        ColliderBuilder::cuboid(th, th, 0.05)
            .translation(Vec3::new(0.0, 0.0, -0.05))
            .friction(fr)
            .build(),
        None,
    );
    if p.support == Support::Bin {
        let (bx, by, h) = (
            p.bin_half[0] as f32,
            p.bin_half[1] as f32,
            p.bin_wall_height as f32,
        );
        let t = 0.01;
        for (c, half) in [
            (
                Vec3::new(bx + t, 0.0, h / 2.0),
                Vec3::new(t, by + 2.0 * t, h / 2.0),
            ),
            (
                Vec3::new(-bx - t, 0.0, h / 2.0),
                Vec3::new(t, by + 2.0 * t, h / 2.0),
            ),
            (Vec3::new(0.0, by + t, h / 2.0), Vec3::new(bx, t, h / 2.0)),
            (Vec3::new(0.0, -by - t, h / 2.0), Vec3::new(bx, t, h / 2.0)),
        ] {
            w.insert_collider(
                ColliderBuilder::cuboid(half.x, half.y, half.z)
                    .translation(c)
                    .friction(fr)
                    .build(),
                None,
            );
        }
    }
    // Draw every drop pose up front so the draws do not depend on the physics.
    let tilt = p.tilt_deg.to_radians();
    let drops: Vec<(Vec3, Quat)> = instances
        .iter()
        .map(|_| {
            let pos = Vec3::new(
                r.random_range(p.drop_x[0]..=p.drop_x[1]) as f32,
                r.random_range(p.drop_y[0]..=p.drop_y[1]) as f32,
                r.random_range(p.drop_z[0]..=p.drop_z[1]) as f32,
            );
            let mut a = || r.random_range(-tilt..=tilt) as f32;
            let q = Quat::from_euler(rapier3d::glamx::EulerRot::XYZ, a(), a(), a());
            (pos, q)
        })
        .collect();
    let mut handles: Vec<Option<RigidBodyHandle>> = vec![None; instances.len()];
    let mut fallen: Vec<Option<([f64; 3], [f64; 4])>> = vec![None; instances.len()];
    let mut steps = 0u32;
    let mut quiet = 0u32;
    let mut settled = false;
    let last_drop = instances.len().saturating_sub(1) as u32 * p.drop_interval_steps;
    loop {
        if steps.is_multiple_of(p.drop_interval_steps) {
            let k = (steps / p.drop_interval_steps) as usize;
            if k < instances.len()
                && let Some(body) = &instances[k].1
            {
                handles[k] = Some(insert_body(&mut w, body, drops[k]));
            }
        }
        w.step();
        steps += 1;
        let mut energy = 0.0f64;
        let mut mass = 0.0f64;
        let mut all_asleep = true;
        for k in 0..handles.len() {
            let Some(h) = handles[k] else { continue };
            let b = &w.bodies[h];
            if (b.translation().z as f64) < FELL_BELOW {
                // Off the table: take it out of the simulation, so it does not fall forever.
                let t = b.translation();
                let q = *b.rotation();
                fallen[k] = Some((
                    [t.x as f64, t.y as f64, t.z as f64],
                    [q.x as f64, q.y as f64, q.z as f64, q.w as f64],
                ));
                w.remove_body_with_colliders(h, true);
                handles[k] = None;
                continue;
            }
            let b = &w.bodies[h];
            let v = b.linvel();
            let om = b.angvel();
            if !v.is_finite() || !om.is_finite() || !b.translation().is_finite() {
                return Err(DropFailure {
                    reason: "non_finite_velocity",
                    detail: format!(
                        "instance {} ({}) has a non-finite state at step {steps}",
                        k + 1,
                        instances[k].0
                    ),
                    body: Some(k),
                });
            }
            if v.length() as f64 > p.explode_speed {
                return Err(DropFailure {
                    reason: "exploded",
                    detail: format!(
                        "instance {} ({}) reached {:.1} m/s at step {steps} (limit {})",
                        k + 1,
                        instances[k].0,
                        v.length(),
                        p.explode_speed
                    ),
                    body: Some(k),
                });
            }
            energy += b.kinetic_energy() as f64;
            mass += b.mass() as f64;
            all_asleep &= b.is_sleeping();
        }
        // Kinetic energy per kilogram: the same threshold holds for light and heavy objects.
        let specific = if mass > 0.0 { energy / mass } else { 0.0 };
        if steps > last_drop {
            quiet = if specific < p.settle_energy {
                quiet + 1
            } else {
                0
            };
            if all_asleep || quiet >= p.settle_window {
                settled = true;
                break;
            }
            if steps - last_drop >= p.settle_max_steps {
                break;
            }
        }
    }
    let mut poses = Vec::new();
    let mut removed = Vec::new();
    let (mut max_v, mut max_w, mut energy) = (0.0f64, 0.0f64, 0.0f64);
    for (k, h) in handles.iter().enumerate() {
        let Some(h) = h else {
            poses.push(fallen[k]);
            removed.push(Some(if fallen[k].is_some() {
                "fell_off_table"
            } else {
                "object_rejected"
            }));
            continue;
        };
        let b = &w.bodies[*h];
        let t = b.translation();
        let q = *b.rotation();
        poses.push(Some((
            [t.x as f64, t.y as f64, t.z as f64],
            [q.x as f64, q.y as f64, q.z as f64, q.w as f64],
        )));
        let reason = if (t.z as f64) < -0.05 {
            Some("fell_off_table")
        } else if (t.z as f64) > p.keep_max_z {
            Some("above_keep_height")
        } else if (t.x as f64).abs() > p.keep_max_xy || (t.y as f64).abs() > p.keep_max_xy {
            Some("outside_workspace")
        } else {
            None
        };
        if !settled && (b.linvel().length() as f64) > p.moving_speed {
            return Err(DropFailure {
                reason: "not_settled",
                detail: format!(
                    "instance {} ({}) still moves at {:.3} m/s after {} settling steps",
                    k + 1,
                    instances[k].0,
                    b.linvel().length(),
                    p.settle_max_steps
                ),
                body: Some(k),
            });
        }
        if reason.is_none() {
            max_v = max_v.max(b.linvel().length() as f64);
            max_w = max_w.max(b.angvel().length() as f64);
            energy += b.kinetic_energy() as f64;
        }
        removed.push(reason);
    }
    Ok(Assembly {
        poses,
        removed,
        steps,
        settled,
        max_linvel: max_v,
        max_angvel: max_w,
        kinetic_energy: energy,
    })
}

fn insert_body(w: &mut PhysicsWorld, body: &Body, (pos, rot): (Vec3, Quat)) -> RigidBodyHandle {
    let i = body.inertia.map(|x| x as f32);
    // Row-major in the table; the tensor is symmetric, so columns equal rows.
    let inertia = Mat3::from_cols_array(&i);
    let mp = MassProperties::with_inertia_matrix(Vec3::ZERO, body.mass as f32, inertia);
    let rb = RigidBodyBuilder::dynamic()
        .pose(Pose::from_parts(pos, rot))
        .additional_mass_properties(mp)
        .ccd_enabled(true);
    let h = w.insert_body(rb);
    for hull in &body.hulls {
        if let Some(c) = ColliderBuilder::convex_hull(hull) {
            w.insert_collider(
                c.density(0.0).friction(body.friction as f32).build(),
                Some(h),
            );
        }
    }
    h
}

fn tables(
    scene: &str,
    seed: u64,
    p: &ScenesParams,
    split: Option<&[String; 2]>,
    instances: &[(String, Option<Arc<Body>>)],
    scales: &[f64],
    a: &Assembly,
) -> Result<(RecordBatch, RecordBatch), StageError> {
    let one_u = |v: u32| UInt32Array::from(vec![v]);
    let one_f = |v: f64| Float64Array::from(vec![v]);
    let scenes = BatchBuilder::new(&schema::scenes())
        .col("scene_id", StringArray::from(vec![scene]))?
        .col("seed", UInt64Array::from(vec![seed]))?
        .col("support", StringArray::from(vec![p.support.name()]))?
        .col("table_half", one_f(p.table_half))?
        .col("table_friction", one_f(p.table_friction))?
        .col(
            "split",
            StringArray::from(vec![split.map(|s| s[0].as_str())]),
        )?
        .col("tag", StringArray::from(vec![split.map(|s| s[1].as_str())]))?
        .col("objects_drawn", one_u(instances.len() as u32))?
        .col("objects_kept", one_u(a.kept() as u32))?
        .col("steps", one_u(a.steps))?
        .col("settled", BooleanArray::from(vec![a.settled]))?
        .col("max_linvel", one_f(a.max_linvel))?
        .col("max_angvel", one_f(a.max_angvel))?
        .col("kinetic_energy", one_f(a.kinetic_energy))?
        .finish()?;
    let n = instances.len();
    let objects = BatchBuilder::new(&schema::scene_objects())
        .col("scene_id", StringArray::from(vec![scene; n]))?
        .col("instance_id", UInt32Array::from_iter_values(1..=n as u32))?
        .col(
            "object_id",
            StringArray::from_iter_values(instances.iter().map(|i| i.0.as_str())),
        )?
        .array(
            "position",
            fixed_f64(a.poses.iter().map(|p| p.as_ref().map(|(t, _)| &t[..])), 3),
        )?
        .array(
            "orientation",
            fixed_f64(a.poses.iter().map(|p| p.as_ref().map(|(_, q)| &q[..])), 4),
        )?
        .col("scale", Float64Array::from(scales.to_vec()))?
        .col(
            "removed",
            BooleanArray::from_iter(a.removed.iter().map(|r| Some(r.is_some()))),
        )?
        .col(
            "removed_reason",
            StringArray::from_iter(a.removed.iter().copied()),
        )?
        .finish()?;
    Ok((scenes, objects))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Scaling at constant density: lengths × s, mass × s³, inertia × s⁵.
    #[test]
    fn a_scaled_body_keeps_its_density() {
        let b = Body {
            mass: 0.2,
            inertia: [1e-4, 0.0, 0.0, 0.0, 2e-4, 0.0, 0.0, 0.0, 3e-4],
            friction: 0.7,
            hulls: vec![vec![Vec3::new(0.01, -0.02, 0.03)]],
        };
        let s = b.scaled(1.2);
        assert!((s.mass - 0.2 * 1.2f64.powi(3)).abs() < 1e-12);
        assert!((s.inertia[4] - 2e-4 * 1.2f64.powi(5)).abs() < 1e-15);
        assert_eq!(s.friction, 0.7);
        assert!((s.hulls[0][0] - Vec3::new(0.012, -0.024, 0.036)).length() < 1e-7);
        assert_eq!(b.scaled(1.0).mass, b.mass);
    }
}
