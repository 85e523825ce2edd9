//! Stage `collision`: the four-box gripper check. For each candidate, in the gripper frame of
//! its pose: finger and base boxes must overlap no scene geometry (every object, the target
//! too, and the table); the closing region must overlap the target. Exact box-vs-TriMesh tests:
//! the mesh's parry3d BVH, pruned by a separating-axis test of each node against the oriented
//! box, then an exact triangle-vs-box separating-axis test (checked against parry3d's generic
//! intersection test), plus point containment for a box wholly inside a closed mesh. Containment
//! comes from each solid's occupancy grid (`occupancy.rs`), built once per scene: O(1) away
//! from the surface, a few segment-triangle tests near it, instead of a BVH ray cast.
//!
//! Overlap quality ("IoU" in the paper): for each box, the fraction of its volume inside the
//! target, estimated on a regular grid of `overlap_samples`³ cell centres tested for
//! containment in the target's oriented mesh. Each sample stands for one cell; the estimate is
//! exact when no cell is cut by the surface, and is off by at most the fraction of cells the
//! surface cuts (≤ 1 − (1 − 2/n)³ of the box for n samples per axis, in the worst case). A box
//! that does not touch the target has overlap 0. For a closed target the samples come first: a
//! box with one inside meets the target, so the triangles are tested only for boxes with none
//! (the same verdicts as testing them first; an open target's fill-based containment is exact
//! only to a cell, so there the triangles come first).
//!
//! Collision quality = checks passed / 4 (two fingers, base, closing region), as the released
//! code; the first failing check is the reason. An object stops being checked once
//! `object_cap` of its candidates pass (released: 500). The released code checks in candidate
//! order, so the cap falls on the object's last centres in FPS order; here an object with more
//! candidates than the cap is checked in a seeded random order over all its centres, so the
//! unchecked remainder (pass and quality null, reason `object_cap`: unknown, not a failure) is
//! spread evenly and the scores can estimate every centre from its checked share.

pub mod occupancy;
pub mod sat;

pub use sat::triangle_meets_box;

use crate::names;
use std::collections::BTreeMap;
use std::sync::Arc;

use arrow_array::types::Float32Type;
use arrow_array::{BooleanArray, Float32Array, RecordBatch, StringArray, UInt8Array, UInt32Array};
use graspforge_datasets::gripper::{Gripper, Role};
use graspforge_pipeline::{
    ParamProblem, PlanContext, ShardContext, ShardOutput, ShardPlan, Stage, StageError, StageInfo,
};
use graspforge_schemas::{
    BatchBuilder, BatchError, candidates as cschema, collisions as schema, scenes as sschema,
};
use parry3d::bounding_volume::{Aabb, BoundingVolume};
use parry3d::math::{Pose, Vector as Vec3};
use parry3d::shape::{Cuboid, TriMesh};
use rand::SeedableRng;
use rand::seq::SliceRandom;
use rand_chacha::ChaCha8Rng;

use crate::common::arrays::lists;
use crate::common::columns::Rows;
use crate::common::inputs::scene_support;
use crate::common::inputs::{MeshCache, candidate_key, candidate_pose, plan_per_scene};
use occupancy::Occupancy;

pub const NAME: &str = names::COLLISION;

graspforge_pipeline::params! {
    pub struct CollisionParams {
        /// `fetch`, `franka_panda`, or a path to a gripper TOML.
        pub gripper: String = "fetch".into(), unit "path";
        /// Stop checking an object once this many of its candidates pass (0 = no cap).
        pub object_cap: u32 = 500, unit "count";
        /// Samples per axis for the overlap fraction.
        pub overlap_samples: u32 = 4, unit "count";
    }
}

/// Occupancy grid cells: about 2 mm, at most 128 per axis. Containment answers do not depend
/// on it (only speed and memory do), so it is not a parameter.
const OCCUPANCY_CELL: f32 = 0.002;
const OCCUPANCY_MAX_CELLS: usize = 128;

/// A placed, closed mesh.
pub struct Solid {
    pub id: u32,
    pub mesh: Arc<TriMesh>,
    pub pose: Pose,
    aabb: Aabb,
    occupancy: Occupancy,
}

impl Solid {
    pub fn new(id: u32, mesh: Arc<TriMesh>, pose: Pose) -> Self {
        let aabb = mesh.aabb(&pose);
        let occupancy = Occupancy::new(&mesh, OCCUPANCY_CELL, OCCUPANCY_MAX_CELLS);
        Solid {
            id,
            mesh,
            pose,
            aabb,
            occupancy,
        }
    }
    fn touches(&self, pose: &Pose, b: &Cuboid) -> bool {
        let bb = b.aabb(pose);
        if !bb.intersects(&self.aabb) {
            return false;
        }
        // In the mesh's frame: BVH nodes that the oriented box may meet (separating axes of
        // the node's box and the oriented box's faces), then an exact separating-axis test of
        // each triangle against the box in the box's frame.
        let rel = self.pose.inv_mul(pose);
        let h = b.half_extents;
        let axes = rel.rotation;
        let (u0, u1, u2) = (axes * Vec3::X, axes * Vec3::Y, axes * Vec3::Z);
        let (a0, a1, a2) = (u0.abs(), u1.abs(), u2.abs());
        // Half extent of the oriented box along each mesh axis.
        let reach = a0 * h.x + a1 * h.y + a2 * h.z;
        let c = rel.translation;
        let meets_node = |node: &parry3d::partitioning::BvhNode| {
            let (lo, hi) = (node.mins(), node.maxs());
            let (nc, ne) = ((lo + hi) * 0.5, (hi - lo) * 0.5);
            let d = c - nc;
            if d.x.abs() > ne.x + reach.x
                || d.y.abs() > ne.y + reach.y
                || d.z.abs() > ne.z + reach.z
            {
                return false;
            }
            d.dot(u0).abs() <= h.x + ne.dot(a0)
                && d.dot(u1).abs() <= h.y + ne.dot(a1)
                && d.dot(u2).abs() <= h.z + ne.dot(a2)
        };
        self.mesh.bvh().leaves(meets_node).any(|i| {
            let t = self.mesh.triangle(i);
            let (a, bb, c) = (
                rel.inverse_transform_point(t.a),
                rel.inverse_transform_point(t.b),
                rel.inverse_transform_point(t.c),
            );
            triangle_meets_box(a, bb, c, h)
        }) || self.contains(pose.translation)
    }
    /// Point containment (the mesh is closed), from the solid's occupancy grid.
    pub fn contains(&self, world: Vec3) -> bool {
        if !self.aabb.contains_local_point(world) {
            return false;
        }
        self.occupancy
            .contains(&self.mesh, self.pose.inverse_transform_point(world))
    }
}

pub struct Scene {
    pub solids: Vec<Solid>,
    pub table_half: f32,
}

/// The verdict on one candidate.
#[derive(Debug, Clone, PartialEq)]
pub struct Verdict {
    pub pass: bool,
    /// Checks passed / number of boxes.
    pub quality: f32,
    /// First failing check, e.g. `finger_left_collision`, `closing_region_empty`.
    pub reason: Option<String>,
    /// Per gripper box, the fraction of its volume inside the target.
    pub overlap: Vec<f32>,
}

/// Check the gripper at `pose` (gripper frame → world) against `scene`, grasping `target`.
pub fn check(scene: &Scene, target: u32, gripper: &Gripper, pose: &Pose, samples: u32) -> Verdict {
    let mut passed = 0;
    let mut reason = None;
    let mut overlap = Vec::with_capacity(gripper.boxes.len());
    let tgt = scene.solids.iter().find(|s| s.id == target);
    for b in &gripper.boxes {
        let half = Vec3::new(
            b.size[0] as f32 / 2.0,
            b.size[1] as f32 / 2.0,
            b.size[2] as f32 / 2.0,
        );
        let cub = Cuboid::new(half);
        let bp = *pose
            * Pose::from_translation(Vec3::new(
                b.centre[0] as f32,
                b.centre[1] as f32,
                b.centre[2] as f32,
            ));
        // A box with a sample point inside a closed target meets it (it crosses the surface
        // or lies wholly inside), so the exact test is needed only for boxes with none: the
        // grid's answer first, the triangles after. A voxel fill's containment is exact only
        // to a cell, so an open target takes the triangles' answer first.
        let (touches_target, inside) = match tgt {
            None => (false, 0.0),
            Some(t) if t.occupancy.is_exact() => {
                let f = fraction_inside(t, &bp, half, samples);
                (f > 0.0 || t.touches(&bp, &cub), f)
            }
            Some(t) => match t.touches(&bp, &cub) {
                true => (true, fraction_inside(t, &bp, half, samples)),
                false => (false, 0.0),
            },
        };
        overlap.push(if touches_target { inside } else { 0.0 });
        let ok = match b.role {
            Role::Closing => touches_target,
            Role::Finger | Role::Base => {
                !touches_target
                    && !scene
                        .solids
                        .iter()
                        .any(|s| s.id != target && s.touches(&bp, &cub))
                    && !below_table(&bp, half, scene.table_half)
            }
        };
        if ok {
            passed += 1;
        } else if reason.is_none() {
            reason = Some(match b.role {
                Role::Closing => format!("{}_empty", b.name),
                _ => format!("{}_collision", b.name),
            });
        }
    }
    let n = gripper.boxes.len() as f32;
    Verdict {
        pass: reason.is_none(),
        quality: passed as f32 / n,
        reason,
        overlap,
    }
}

/// Any corner of the box below the table top, over the table.
fn below_table(pose: &Pose, half: Vec3, table_half: f32) -> bool {
    (0..8).any(|i| {
        let c = Vec3::new(
            if i & 1 == 0 { -half.x } else { half.x },
            if i & 2 == 0 { -half.y } else { half.y },
            if i & 4 == 0 { -half.z } else { half.z },
        );
        let w = *pose * c;
        w.z < 0.0 && w.x.abs() <= table_half && w.y.abs() <= table_half
    })
}

/// The fraction of the box's n³ cell centres that lie inside `t`. For a closed target the
/// centres are stepped in the mesh's frame (one pose composed per box, three additions per
/// point) and looked up in the occupancy grid directly, and a box whose reach misses the grid
/// has none inside. An open target's grid counts its padding's surface cells as inside, so
/// there each centre is carried to the world and tested against the solid's box first.
fn fraction_inside(t: &Solid, pose: &Pose, half: Vec3, n: u32) -> f32 {
    let n = n.max(1);
    if !t.occupancy.is_exact() {
        return fraction_in_world(t, pose, half, n);
    }
    let rel = t.pose.inv_mul(pose);
    let step = half * (2.0 / n as f32);
    let (dx, dy, dz) = (
        rel.rotation * Vec3::new(step.x, 0.0, 0.0),
        rel.rotation * Vec3::new(0.0, step.y, 0.0),
        rel.rotation * Vec3::new(0.0, 0.0, step.z),
    );
    // The centres lie within (n − 1)/2 steps of the box's centre along each of its axes: a
    // lattice whose box misses the grid (by more than a hundredth of a cell, far above the
    // rounding of a centre) has every centre off it, where `contains` is false.
    let grid = t.occupancy.bounds();
    let reach =
        (dx.abs() + dy.abs() + dz.abs()) * ((n - 1) as f32 * 0.5) + t.occupancy.cell_size() * 0.01;
    if (rel.translation - grid.center())
        .abs()
        .cmpgt(grid.half_extents() + reach)
        .any()
    {
        return 0.0;
    }
    let first = rel * (step * 0.5 - half);
    let mut inside = 0;
    for i in 0..n {
        let pi = first + dx * i as f32;
        for j in 0..n {
            let pj = pi + dy * j as f32;
            for k in 0..n {
                if t.occupancy.contains(&t.mesh, pj + dz * k as f32) {
                    inside += 1;
                }
            }
        }
    }
    inside as f32 / (n * n * n) as f32
}

/// The overlap fraction by its definition: each of the n³ cell centres carried to the world
/// and tested there.
fn fraction_in_world(t: &Solid, pose: &Pose, half: Vec3, n: u32) -> f32 {
    let f = |m: u32, h: f32| -h + (2.0 * m as f32 + 1.0) * h / n as f32;
    let mut inside = 0;
    for i in 0..n {
        for j in 0..n {
            for k in 0..n {
                let p = *pose * Vec3::new(f(i, half.x), f(j, half.y), f(k, half.z));
                inside += t.contains(p) as u32;
            }
        }
    }
    inside as f32 / (n * n * n) as f32
}

/// What `collision` hands on through its plan: the gripper it checked, which `simulate`
/// executes, so the two can never disagree.
pub use crate::common::inputs::GripperPlan;

pub struct Collision;

impl Stage for Collision {
    type Params = CollisionParams;

    /// The stage's static facts, in one place.
    const INFO: StageInfo = StageInfo {
        name: NAME,
        version: 3,
        description: "Four-box gripper check per candidate: fingers and base free of the scene and table, closing region on the target; overlap fractions and collision quality.",
        inputs: &[names::CANDIDATES, names::SCENES, names::OBJECTS],
        optional_inputs: &[],
        tables: &[schema::collisions],
        item_unit: None,
    };

    fn check(&self, p: &CollisionParams) -> Result<(), ParamProblem> {
        Gripper::load(&p.gripper)
            .map(|_| ())
            .map_err(|e| ParamProblem {
                path: "gripper".into(),
                message: e.to_string(),
            })?;
        if p.overlap_samples == 0 || p.overlap_samples > 16 {
            return Err(ParamProblem {
                path: "overlap_samples".into(),
                message: "must be in 1..=16".into(),
            });
        }
        Ok(())
    }
    fn plan(&self, p: &CollisionParams, ctx: &PlanContext) -> Result<Vec<ShardPlan>, StageError> {
        let gripper = GripperPlan {
            gripper: p.gripper.clone(),
        };
        Ok(plan_per_scene(ctx, names::CANDIDATES)?
            .into_iter()
            .map(|s| s.with_data(&gripper))
            .collect())
    }
    fn run_shard(
        &self,
        p: &CollisionParams,
        shard: &ShardPlan,
        ctx: &ShardContext,
    ) -> Result<ShardOutput, StageError> {
        let mut out = ShardOutput::default();
        let Some(support) = scene_support(ctx, &shard.id)? else {
            // `scenes` rejected the scene: it has no candidates to check.
            return Ok(out);
        };
        let gripper = Gripper::load(&p.gripper).map_err(StageError::caused_by)?;
        let placed = ctx
            .inputs
            .read(crate::names::SCENES, &shard.id, sschema::SCENE_OBJECTS)?;
        let mut meshes = MeshCache::new(ctx, true);
        let solids = crate::common::inputs::placed(&placed)?
            .into_iter()
            .map(|o| {
                Ok(Solid::new(
                    o.instance,
                    meshes.get_scaled(&o.object, o.scale)?,
                    o.pose,
                ))
            })
            .collect::<Result<Vec<_>, StageError>>()?;
        let scene = Scene {
            solids,
            table_half: support.table_half as f32,
        };
        let mut c = Cols::default();
        let mut by_reason: BTreeMap<String, f64> = BTreeMap::new();
        let mut poses = Vec::new();
        let mut of_instance: BTreeMap<u32, Vec<usize>> = BTreeMap::new();
        for b in ctx
            .inputs
            .read(crate::names::CANDIDATES, &shard.id, cschema::CANDIDATES)?
        {
            let r = Rows::new(cschema::CANDIDATES, &b);
            for i in 0..r.len() {
                of_instance
                    .entry(r.u32("instance_id", i)?)
                    .or_default()
                    .push(c.keys.len());
                c.keys.push(candidate_key(&r, i)?);
                poses.push(candidate_pose(&r, i)?);
            }
        }
        c.verdicts = vec![None; c.keys.len()];
        for (inst, mut order) in of_instance {
            // With a cap, an object's candidates are checked in a seeded random order (from
            // the recipe seed, the stage and scene/instance), so the candidates left unchecked
            // are spread over all its centres, not the last centres of the FPS order.
            if p.object_cap > 0 && order.len() > p.object_cap as usize {
                let seed = graspforge_pipeline::derive_seed(
                    ctx.recipe_seed,
                    NAME,
                    &format!("{}/{inst}", shard.id),
                );
                order.shuffle(&mut ChaCha8Rng::seed_from_u64(seed));
            }
            let mut passes = 0u32;
            for i in order {
                if p.object_cap > 0 && passes >= p.object_cap {
                    *by_reason.entry("object_cap".into()).or_default() += 1.0;
                    continue;
                }
                let v = check(&scene, inst, &gripper, &poses[i], p.overlap_samples);
                passes += v.pass as u32;
                *by_reason
                    .entry(v.reason.clone().unwrap_or_else(|| "pass".into()))
                    .or_default() += 1.0;
                c.verdicts[i] = Some(v);
            }
        }
        for (k, v) in by_reason {
            out.metrics.insert(format!("candidates.{k}"), v);
        }
        out.tables.insert(
            schema::COLLISIONS.into(),
            vec![c.batch(&shard.id).map_err(StageError::caused_by)?],
        );
        Ok(out)
    }
}

#[derive(Default)]
struct Cols {
    keys: Vec<(u32, u32, u8, u8, u8)>,
    verdicts: Vec<Option<Verdict>>,
}

impl Cols {
    fn batch(self, scene: &str) -> Result<RecordBatch, BatchError> {
        let n = self.keys.len();
        let empty: Vec<f32> = Vec::new();
        let u32s = |f: fn(&(u32, u32, u8, u8, u8)) -> u32| {
            UInt32Array::from_iter_values(self.keys.iter().map(f))
        };
        let u8s = |f: fn(&(u32, u32, u8, u8, u8)) -> u8| {
            UInt8Array::from_iter_values(self.keys.iter().map(f))
        };
        let table = schema::collisions();
        BatchBuilder::new(&table)
            .col("scene_id", StringArray::from(vec![scene; n]))?
            .col("instance_id", u32s(|k| k.0))?
            .col("centre_id", u32s(|k| k.1))?
            .col("direction_index", u8s(|k| k.2))?
            .col("angle_index", u8s(|k| k.3))?
            .col("depth_index", u8s(|k| k.4))?
            .col(
                "pass",
                BooleanArray::from_iter(self.verdicts.iter().map(|v| v.as_ref().map(|v| v.pass))),
            )?
            .col(
                "quality",
                Float32Array::from_iter(
                    self.verdicts.iter().map(|v| v.as_ref().map(|v| v.quality)),
                ),
            )?
            .col(
                "reason",
                StringArray::from_iter(self.verdicts.iter().map(|v| {
                    Some(
                        v.as_ref()
                            .map_or("object_cap", |v| v.reason.as_deref().unwrap_or("pass")),
                    )
                })),
            )?
            .array(
                "overlap",
                lists::<Float32Type>(self.verdicts.iter().map(|v| {
                    v.as_ref()
                        .map_or(empty.as_slice(), |v| v.overlap.as_slice())
                })),
            )?
            .finish()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::common::gripper_frame::gripper_rotation;

    fn solid_box(id: u32, h: [f64; 3], at: Vec3) -> Solid {
        let m = graspforge_datasets::builtin::cuboid(h[0], h[1], h[2]);
        let mesh = crate::common::inputs::trimesh(&m).unwrap();
        Solid::new(id, Arc::new(mesh), Pose::from_translation(at))
    }

    /// The candidate the released sampler makes at centre `p` with approach `v`, angle 0,
    /// standoff `d`: origin p − d·V.
    fn pose(p: Vec3, v: Vec3, d: f32) -> Pose {
        Pose::from_parts(p - v * d, gripper_rotation(v, 0.0))
    }

    fn fetch() -> Gripper {
        Gripper::load("fetch").unwrap()
    }

    #[test]
    fn the_separating_axis_test_agrees_with_parrys_generic_test() {
        use parry3d::query::intersection_test;
        use parry3d::shape::Triangle;
        use rand::{Rng, SeedableRng};
        let mut r = rand_chacha::ChaCha8Rng::seed_from_u64(4);
        let mut hits = 0;
        for _ in 0..20_000 {
            let mut v = || {
                Vec3::new(
                    r.random_range(-0.1..0.1),
                    r.random_range(-0.1..0.1),
                    r.random_range(-0.1..0.1),
                )
            };
            let (a, b, c) = (v(), v(), v());
            let h = Vec3::new(0.03, 0.02, 0.05);
            let want = intersection_test(
                &Pose::IDENTITY,
                &Cuboid::new(h),
                &Pose::IDENTITY,
                &Triangle::new(a, b, c),
            )
            .unwrap()
            .intersecting;
            assert_eq!(triangle_meets_box(a, b, c, h), want, "{a:?} {b:?} {c:?}");
            hits += want as u32;
        }
        assert!(hits > 2000 && hits < 18_000, "{hits}");
    }

    #[test]
    fn overlap_fractions_match_their_definition_on_the_torus() {
        use rand::{Rng, SeedableRng};
        let mesh = crate::common::inputs::trimesh(&crate::fixtures::torus_mesh()).unwrap();
        let torus = Solid::new(1, Arc::new(mesh), crate::fixtures::collision_torus_pose());
        let mut r = rand_chacha::ChaCha8Rng::seed_from_u64(11);
        let centre = torus.aabb.center();
        let reach = torus.aabb.half_extents() * 1.3;
        let (mut partial, mut differ) = (0, 0);
        for _ in 0..4_000 {
            let mut u = |h: f32| r.random_range(-h..h);
            let at = centre + Vec3::new(u(reach.x), u(reach.y), u(reach.z));
            let axis = Vec3::new(u(1.0), u(1.0), u(1.0)).normalize_or(Vec3::Z);
            let pose = Pose::from_parts(at, parry3d::math::Rotation::from_axis_angle(axis, u(3.0)));
            let half = Vec3::new(0.005 + u(0.004).abs(), 0.01 + u(0.01).abs(), 0.02);
            for n in [1, 4] {
                let (fast, want) = (
                    fraction_inside(&torus, &pose, half, n),
                    fraction_in_world(&torus, &pose, half, n),
                );
                partial += (n == 4 && want > 0.0 && want < 1.0) as u32;
                differ += (fast != want) as u32;
                assert!(
                    (fast - want).abs() <= 1.0 / 64.0,
                    "{fast} vs {want} at {pose:?}"
                );
            }
        }
        // The sample must cross the surface often, and stepping in the mesh's frame may move a
        // point by rounding only: at most a handful of the 4,000 boxes may differ by one point.
        assert!(partial > 400, "{partial} boxes cross the surface");
        assert!(differ <= 4, "{differ} of 8,000 fractions differ");
    }

    /// `check` on the benchmark's 1,000 poses around `mesh` (with a box beside it, so that
    /// other solids count too) against testing the triangles first for every box and sampling
    /// only the boxes that touch: the same verdict, quality, reason and overlaps. Returns
    /// (passes, boxes with a partial overlap, boxes that touch with no sample inside).
    fn same_as_triangles_first(mesh: graspforge_datasets::mesh::RawMesh) -> (u32, u32, u32) {
        let mesh = crate::common::inputs::trimesh(&mesh).unwrap();
        let torus = Solid::new(1, Arc::new(mesh), crate::fixtures::collision_torus_pose());
        let scene = Scene {
            solids: vec![
                torus,
                solid_box(2, [0.03, 0.03, 0.03], Vec3::new(0.1, 0.0, 0.03)),
            ],
            table_half: 0.6,
        };
        let gripper = fetch();
        let (mut passes, mut partial, mut grazing) = (0, 0, 0);
        for pose in crate::fixtures::collision_poses() {
            let got = check(&scene, 1, &gripper, &pose, 4);
            let t = &scene.solids[0];
            let (mut overlap, mut reason, mut passed) = (Vec::new(), None, 0);
            for b in &gripper.boxes {
                let half = Vec3::from_array(b.size.map(|x| x as f32 / 2.0));
                let cub = Cuboid::new(half);
                let centre = Vec3::from_array(b.centre.map(|x| x as f32));
                let bp = pose * Pose::from_translation(centre);
                let touches = t.touches(&bp, &cub);
                let f = if touches {
                    fraction_in_world(t, &bp, half, 4)
                } else {
                    0.0
                };
                partial += (f > 0.0 && f < 1.0) as u32;
                grazing += (touches && f == 0.0) as u32;
                overlap.push(f);
                let ok = match b.role {
                    Role::Closing => touches,
                    _ => {
                        !touches
                            && !scene.solids[1].touches(&bp, &cub)
                            && !below_table(&bp, half, scene.table_half)
                    }
                };
                passed += ok as u32;
                if !ok && reason.is_none() {
                    let what = if b.role == Role::Closing {
                        "empty"
                    } else {
                        "collision"
                    };
                    reason = Some(format!("{}_{what}", b.name));
                }
            }
            assert_eq!(got.overlap, overlap, "{pose:?}");
            assert_eq!(got.reason, reason, "{pose:?}");
            assert_eq!(got.pass, reason.is_none(), "{pose:?}");
            assert_eq!(got.quality, passed as f32 / 4.0, "{pose:?}");
            passes += got.pass as u32;
        }
        (passes, partial, grazing)
    }

    #[test]
    fn verdicts_match_the_exact_test_first_order() {
        // Closed: the grid is asked first, and the triangles only for boxes with no sample
        // inside, which must occur (boxes that graze the surface between samples).
        let (passes, partial, grazing) = same_as_triangles_first(crate::fixtures::torus_mesh());
        assert!(
            passes >= 5 && partial > 300 && grazing > 0,
            "{passes} {partial} {grazing}"
        );
        // Open (containment from a voxel fill): the triangles come first, as before.
        let (passes, partial, _) = same_as_triangles_first(crate::fixtures::holed_torus_mesh());
        assert!(passes >= 5 && partial > 300, "{passes} {partial}");
    }

    #[test]
    fn a_box_narrower_than_the_opening_grasped_from_above_passes() {
        // A 5 cm cube on the table; the opening is 7.83 cm.
        let scene = Scene {
            solids: vec![solid_box(1, [0.025; 3], Vec3::new(0.0, 0.0, 0.025))],
            table_half: 0.6,
        };
        let v = check(
            &scene,
            1,
            &fetch(),
            &pose(Vec3::new(0.0, 0.0, 0.05), Vec3::Z, 0.03),
            4,
        );
        assert!(v.pass, "{v:?}");
        assert_eq!(v.quality, 1.0);
        // Fingers and base clear of the target; the closing region partly inside it.
        assert_eq!(&v.overlap[..3], &[0.0, 0.0, 0.0]);
        assert!(v.overlap[3] > 0.2 && v.overlap[3] < 1.0, "{:?}", v.overlap);
    }

    #[test]
    fn the_same_box_wider_than_the_opening_fails_on_a_finger() {
        let scene = Scene {
            solids: vec![solid_box(
                1,
                [0.045, 0.025, 0.025],
                Vec3::new(0.0, 0.0, 0.025),
            )],
            table_half: 0.6,
        };
        let v = check(
            &scene,
            1,
            &fetch(),
            &pose(Vec3::new(0.0, 0.0, 0.05), Vec3::Z, 0.03),
            4,
        );
        assert!(!v.pass);
        assert_eq!(v.reason.as_deref(), Some("finger_left_collision"));
        assert_eq!(
            v.quality, 0.5,
            "both fingers fail, base and closing region pass"
        );
        assert!(v.overlap[0] > 0.0);
    }

    #[test]
    fn a_base_inside_the_table_fails_on_the_base() {
        // A small box held up in the air, grasped from above with the palm pointing down.
        let scene = Scene {
            solids: vec![solid_box(1, [0.01; 3], Vec3::new(0.0, 0.0, 0.15))],
            table_half: 0.6,
        };
        let v = check(
            &scene,
            1,
            &fetch(),
            &pose(Vec3::new(0.0, 0.0, 0.16), -Vec3::Z, 0.01),
            4,
        );
        assert_eq!(v.reason.as_deref(), Some("base_collision"), "{v:?}");
        assert_eq!(v.quality, 0.75);
    }

    #[test]
    fn a_closing_region_in_empty_air_fails_on_the_closing_rule() {
        let scene = Scene {
            solids: vec![solid_box(1, [0.025; 3], Vec3::new(0.0, 0.0, 0.025))],
            table_half: 0.6,
        };
        // Fingertips 5 cm above the cube.
        let v = check(
            &scene,
            1,
            &fetch(),
            &Pose::from_parts(Vec3::new(0.0, 0.0, 0.1), gripper_rotation(Vec3::Z, 0.0)),
            4,
        );
        assert_eq!(v.reason.as_deref(), Some("closing_region_empty"), "{v:?}");
        assert_eq!(v.quality, 0.75);
        assert!(v.overlap.iter().all(|o| *o == 0.0));
    }

    #[test]
    fn another_object_in_the_way_fails_and_a_box_wholly_inside_counts() {
        // A neighbour right where the left finger goes.
        let scene = Scene {
            solids: vec![
                solid_box(1, [0.02; 3], Vec3::new(0.0, 0.0, 0.02)),
                solid_box(2, [0.01; 3], Vec3::new(0.046, 0.0, 0.02)),
            ],
            table_half: 0.6,
        };
        let v = check(
            &scene,
            1,
            &fetch(),
            &pose(Vec3::new(0.0, 0.0, 0.04), Vec3::Z, 0.03),
            4,
        );
        assert_eq!(v.reason.as_deref(), Some("finger_left_collision"));
        // A huge object swallowing the whole gripper: no surface crossing, still a collision.
        let scene = Scene {
            solids: vec![solid_box(1, [0.5; 3], Vec3::new(0.0, 0.0, 0.5))],
            table_half: 0.6,
        };
        let v = check(
            &scene,
            1,
            &fetch(),
            &pose(Vec3::new(0.0, 0.0, 0.5), Vec3::Z, 0.0),
            4,
        );
        assert!(!v.pass && v.overlap.iter().all(|o| *o == 1.0), "{v:?}");
    }
}
