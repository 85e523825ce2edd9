//! Stage `candidates`: approach-based grasp sampling at every centre. One shard per scene.
//!
//! For a centre p with normal n (facing out of the object):
//! - approach vectors V around the (outward) normal n: preset `released` draws 3 directions
//!   uniformly in an 8° cone; preset `paper` takes cone angles α = 0, π/6, … up to
//!   `cone_max_deg`, each at azimuths every `azimuth_step_deg` (α = 0 once). The paper gives
//!   the π/6 step only; the largest angle (60°) and the azimuth step (60°) are our choice
//!   (docs/reference.md);
//! - line of sight (length `los_length`, from `los_offset` out of the surface): preset
//!   `released` casts one ray from p + 0.015·n along n, and any hit — another object, the
//!   object itself, the table — drops the centre (a reject `line_of_sight`); preset `paper`
//!   casts a ray along each V ("casting rays along V") and drops only the blocked directions
//!   (one reject `line_of_sight_direction` each, item `instance/centre/direction`), and the
//!   centre (a reject `line_of_sight`) when none is left;
//! - gripper frame: z = V; y = normalize(V × (0,0,1)) (fallback (0,1,0)); x = y × z;
//!   R = [x y z]·Rz(A) with A = π·j/12, j < 12; origin = p − D·V with D = 0.01…0.07 (7 values).
//!
//! Convention: as in the released code, V points from the fingertips back towards the palm,
//! so the gripper moves along −V to grasp. Its origin is at the fingertips, D past the centre
//! into the object, and the reference gripper's boxes sit at z ≥ 0 (fingers 0–0.06, palm
//! 0.06–0.18): with V around the outward normal the palm stays outside the object. (An inward
//! V with the same origin rule would put the palm inside every object.)
//! - each V's class is its nearest direction of the 800-direction Fibonacci lattice.
//!
//! Candidate j of a centre is (direction j / 84, angle (j / 7) % 12, depth j % 7) for the
//! released grid, the released loader's order.

use crate::common::choices::Preset;
use crate::names;
use arrow_array::{RecordBatch, StringArray, UInt8Array, UInt16Array, UInt32Array};
use graspforge_pipeline::{
    ParamProblem, PlanContext, Reject, ShardContext, ShardOutput, ShardPlan, Stage, StageError,
    StageInfo,
};
use graspforge_schemas::{
    BatchBuilder, BatchError, candidates as schema, centres as kschema, lattice, scenes as sschema,
};
use parry3d::math::Vector as Vec3;
use parry3d::query::Ray;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rapier3d::glamx::Quat;

use crate::common::arrays::fixed_f32;
use crate::common::columns::Rows;
use crate::common::geometry::{SceneGeometry, scene_geometry};
use crate::common::gripper_frame::gripper_rotation;
use crate::common::inputs::scene_support;
use crate::common::inputs::{MeshCache, plan_per_scene};

pub const NAME: &str = names::CANDIDATES;

graspforge_pipeline::params! {
    pub struct CandidatesParams {
        /// `released` (3 random directions in an 8° cone) or `paper` (cone angles in π/6 steps).
        pub preset: Preset = Preset::Released, unit "choice";
        /// Line-of-sight ray starts this far out along the normal (released: 0.015).
        pub los_offset: f64 = 0.015, unit "m";
        /// Line-of-sight ray length; any hit drops the centre (released: 1).
        pub los_length: f64 = 1.0, unit "m";
        /// released: directions per centre and the cone's half angle.
        pub random_directions: u32 = 3, unit "count";
        /// Released: half angle of the cone around the inward normal (8).
        pub random_cone_deg: f64 = 8.0, unit "deg";
        /// paper: largest cone angle (multiples of 30° are taken up to it) and the azimuth step.
        pub cone_max_deg: f64 = 60.0, unit "deg";
        /// Paper: step between cone angles (π/6 = 30).
        pub cone_step_deg: f64 = 30.0, unit "deg";
        /// Paper: step between azimuths at each α > 0.
        pub azimuth_step_deg: f64 = 60.0, unit "deg";
        /// In-plane rotations A = π·j/angles (released: 12).
        pub angles: u32 = 12, unit "count";
        /// Smallest standoff D (released: 0.01).
        pub depth_min: f64 = 0.01, unit "m";
        /// Standoff step (released: 0.01).
        pub depth_step: f64 = 0.01, unit "m";
        /// Standoffs (released: 7, so 0.01..0.07).
        pub depths: u32 = 7, unit "count";
    }
}

/// Approach vectors at a centre with outward normal `n` (see the module's convention).
pub fn directions(p: &CandidatesParams, n: Vec3, rng: &mut ChaCha8Rng) -> Vec<Vec3> {
    let u = n.normalize();
    // An orthonormal basis (e1, e2) perpendicular to u.
    let helper = if u.z.abs() < 0.9 { Vec3::Z } else { Vec3::X };
    let e1 = u.cross(helper).normalize();
    let e2 = u.cross(e1);
    let around = |alpha: f64, phi: f64| {
        let (sa, ca) = (alpha.sin() as f32, alpha.cos() as f32);
        (u * ca + (e1 * phi.cos() as f32 + e2 * phi.sin() as f32) * sa).normalize()
    };
    if p.preset == Preset::Paper {
        let mut out = Vec::new();
        let mut alpha = 0.0f64;
        while alpha <= p.cone_max_deg + 1e-9 {
            if alpha == 0.0 {
                out.push(u);
            } else {
                let mut phi = 0.0f64;
                while phi < 360.0 - 1e-9 {
                    out.push(around(alpha.to_radians(), phi.to_radians()));
                    phi += p.azimuth_step_deg;
                }
            }
            alpha += p.cone_step_deg;
        }
        out
    } else {
        let cmin = p.random_cone_deg.to_radians().cos();
        (0..p.random_directions)
            .map(|_| {
                // Uniform on the spherical cap: cos α uniform in [cos θ, 1].
                let c: f64 = rng.random_range(cmin..=1.0);
                let phi: f64 = rng.random_range(0.0..std::f64::consts::TAU);
                around(c.acos(), phi)
            })
            .collect()
    }
}

/// Whether the line of sight from `p` along the outward normal `n` is clear.
pub fn line_of_sight(scene: &SceneGeometry, p: Vec3, n: Vec3, offset: f32, length: f32) -> bool {
    let n = n.normalize();
    let ray = Ray::new(p + n * offset, n);
    scene.cast(&ray).is_none_or(|h| h.depth > length)
}

/// The approach directions at centre `p` (outward normal `n`) that the preset's line-of-sight
/// rule keeps, in direction order, a blocked one as None. `released`: None if the ray along
/// the normal is blocked (the centre is dropped), else every direction. `paper`: one ray along
/// each direction, each decided alone.
pub fn sighted_directions(
    p: &CandidatesParams,
    scene: &SceneGeometry,
    pt: Vec3,
    n: Vec3,
    rng: &mut ChaCha8Rng,
) -> Option<Vec<Option<Vec3>>> {
    let los = |d: Vec3| line_of_sight(scene, pt, d, p.los_offset as f32, p.los_length as f32);
    let along_v = p.preset == Preset::Paper;
    if !along_v && !los(n) {
        return None;
    }
    Some(
        directions(p, n, rng)
            .into_iter()
            .map(|v| (!along_v || los(v)).then_some(v))
            .collect(),
    )
}

pub struct Candidates;

impl Stage for Candidates {
    type Params = CandidatesParams;

    /// The stage's static facts, in one place.
    const INFO: StageInfo = StageInfo {
        name: NAME,
        version: 2,
        description: "Approach-based grasp sampling: line of sight (along the normal, or along each approach for `paper`), approach vectors around the normal, in-plane angles × standoffs.",
        inputs: &[names::CENTRES, names::SCENES, names::OBJECTS],
        optional_inputs: &[],
        tables: &[schema::candidates],
        item_unit: None,
    };

    fn check(&self, p: &CandidatesParams) -> Result<(), ParamProblem> {
        if p.angles == 0 || p.depths == 0 || p.angles > 255 || p.depths > 255 {
            return ParamProblem::err("angles", "angles and depths must be in 1..=255");
        }
        if p.preset == Preset::Paper && (p.cone_step_deg <= 0.0 || p.azimuth_step_deg <= 0.0) {
            return ParamProblem::err(
                "cone_step_deg",
                "cone_step_deg and azimuth_step_deg must be positive",
            );
        }
        if !(0.0..90.0).contains(&p.random_cone_deg) || !(0.0..90.0).contains(&p.cone_max_deg) {
            return ParamProblem::err("random_cone_deg", "cone angles must be in [0, 90) degrees");
        }
        Ok(())
    }
    fn plan(&self, _p: &CandidatesParams, ctx: &PlanContext) -> Result<Vec<ShardPlan>, StageError> {
        plan_per_scene(ctx, names::CENTRES)
    }
    fn run_shard(
        &self,
        p: &CandidatesParams,
        shard: &ShardPlan,
        ctx: &ShardContext,
    ) -> Result<ShardOutput, StageError> {
        let mut out = ShardOutput::default();
        let placed = ctx
            .inputs
            .read(crate::names::SCENES, &shard.id, sschema::SCENE_OBJECTS)?;
        let centres = ctx
            .inputs
            .read(crate::names::CENTRES, &shard.id, kschema::CENTRES)?;
        let mut meshes = MeshCache::new(ctx, false);
        let Some(support) = scene_support(ctx, &shard.id)? else {
            // `scenes` rejected the scene: it has no centres to sample at.
            return Ok(out);
        };
        let geometry = scene_geometry(&placed, support.table_half as f32, |object, scale| {
            meshes.get_scaled(object, scale)
        })?;
        let mut cols = Columns::default();
        let (mut kept, mut dropped, mut dropped_directions) = (0u32, 0u32, 0u32);
        for b in &centres {
            let r = Rows::new(kschema::CENTRES, b);
            for i in 0..r.len() {
                let inst = r.u32("instance_id", i)?;
                let cid = r.u32("centre_id", i)?;
                let pos = r.f64s("position", i)?.unwrap_or_default();
                let nor = r.f64s("normal", i)?.unwrap_or_default();
                let pt = Vec3::new(pos[0] as f32, pos[1] as f32, pos[2] as f32);
                let n = Vec3::new(nor[0] as f32, nor[1] as f32, nor[2] as f32);
                let seed =
                    graspforge_pipeline::derive_seed(ctx.seed, NAME, &format!("{inst}/{cid}"));
                let mut rng = ChaCha8Rng::seed_from_u64(seed);
                // `line_of_sight`: the centre is dropped (one reject per dropped centre, under
                // either preset); `line_of_sight_direction`: one direction of a kept centre is.
                let blocked = |item: String, reason: &str, along: &str| Reject {
                    item,
                    file: None,
                    field: Some("line_of_sight".into()),
                    reason: reason.into(),
                    detail: format!(
                        "the ray from centre {cid} of instance {inst} along {along} hits the scene"
                    ),
                };
                let Some(dirs) = sighted_directions(p, &geometry, pt, n, &mut rng) else {
                    dropped += 1;
                    out.rejects.push(blocked(
                        format!("{inst}/{cid}"),
                        "line_of_sight",
                        "its normal",
                    ));
                    continue;
                };
                if dirs.iter().all(|v| v.is_none()) {
                    dropped += 1;
                    out.rejects.push(blocked(
                        format!("{inst}/{cid}"),
                        "line_of_sight",
                        "every approach direction",
                    ));
                    continue;
                }
                kept += 1;
                for (a, v) in dirs.into_iter().enumerate() {
                    let Some(v) = v else {
                        dropped_directions += 1;
                        out.rejects.push(blocked(
                            format!("{inst}/{cid}/{a}"),
                            "line_of_sight_direction",
                            &format!("approach direction {a}"),
                        ));
                        continue;
                    };
                    let class =
                        lattice::nearest([v.x as f64, v.y as f64, v.z as f64], lattice::CLASSES)
                            as u16;
                    for j in 0..p.angles {
                        let q =
                            gripper_rotation(v, std::f32::consts::PI * j as f32 / p.angles as f32);
                        for d in 0..p.depths {
                            let depth = (p.depth_min + p.depth_step * d as f64) as f32;
                            cols.push(
                                inst,
                                cid,
                                a as u8,
                                j as u8,
                                d as u8,
                                v,
                                class,
                                pt - v * depth,
                                q,
                            );
                        }
                    }
                }
            }
        }
        out.metrics.insert("centres_kept".into(), kept as f64);
        if p.preset == Preset::Paper {
            out.metrics.insert(
                "directions_dropped_line_of_sight".into(),
                dropped_directions as f64,
            );
        }
        out.metrics
            .insert("centres_dropped_line_of_sight".into(), dropped as f64);
        out.metrics
            .insert("candidates".into(), cols.inst.len() as f64);
        out.tables.insert(
            schema::CANDIDATES.into(),
            vec![cols.batch(&shard.id).map_err(StageError::caused_by)?],
        );
        Ok(out)
    }
}

#[derive(Default)]
struct Columns {
    inst: Vec<u32>,
    centre: Vec<u32>,
    dir: Vec<u8>,
    angle: Vec<u8>,
    depth: Vec<u8>,
    approach: Vec<[f32; 3]>,
    class: Vec<u16>,
    position: Vec<[f32; 3]>,
    orientation: Vec<[f32; 4]>,
}

impl Columns {
    #[allow(clippy::too_many_arguments)]
    fn push(
        &mut self,
        inst: u32,
        centre: u32,
        dir: u8,
        angle: u8,
        depth: u8,
        v: Vec3,
        class: u16,
        pos: Vec3,
        q: Quat,
    ) {
        self.inst.push(inst);
        self.centre.push(centre);
        self.dir.push(dir);
        self.angle.push(angle);
        self.depth.push(depth);
        self.approach.push(v.to_array());
        self.class.push(class);
        self.position.push(pos.to_array());
        self.orientation.push(q.to_array());
    }
    fn batch(self, scene: &str) -> Result<RecordBatch, BatchError> {
        let n = self.inst.len();
        let table = schema::candidates();
        BatchBuilder::new(&table)
            .col("scene_id", StringArray::from(vec![scene; n]))?
            .col("instance_id", UInt32Array::from(self.inst))?
            .col("centre_id", UInt32Array::from(self.centre))?
            .col("direction_index", UInt8Array::from(self.dir))?
            .col("angle_index", UInt8Array::from(self.angle))?
            .col("depth_index", UInt8Array::from(self.depth))?
            .array(
                "approach",
                fixed_f32(self.approach.iter().map(|v| &v[..]), 3),
            )?
            .col("approach_class", UInt16Array::from(self.class))?
            .array(
                "position",
                fixed_f32(self.position.iter().map(|v| &v[..]), 3),
            )?
            .array(
                "orientation",
                fixed_f32(self.orientation.iter().map(|v| &v[..]), 4),
            )?
            .finish()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::common::geometry::Instance;
    use parry3d::math::Pose;
    use std::sync::Arc;

    #[test]
    fn gripper_frame_follows_the_reference() {
        for v in [
            Vec3::new(0.0, 0.0, -1.0),
            Vec3::new(0.3, -0.2, -0.9),
            Vec3::new(1.0, 0.0, 0.0),
        ] {
            let v = v.normalize();
            for j in 0..12 {
                let a = std::f32::consts::PI * j as f32 / 12.0;
                let q = gripper_rotation(v, a);
                let (x, y, z) = (q * Vec3::X, q * Vec3::Y, q * Vec3::Z);
                assert!((z - v).length() < 1e-5, "z must be V");
                assert!(
                    x.dot(y).abs() < 1e-5 && (x.cross(y) - z).length() < 1e-5,
                    "right-handed orthonormal"
                );
                // j = 0: y = normalize(V × up), or (0,1,0) when V is vertical.
                if j == 0 {
                    let want = if v.cross(Vec3::Z).length() < 1e-6 {
                        Vec3::Y
                    } else {
                        v.cross(Vec3::Z).normalize()
                    };
                    assert!((y - want).length() < 1e-5);
                }
            }
        }
    }

    #[test]
    fn directions_follow_each_preset() {
        let n = Vec3::new(0.2, 0.1, 1.0).normalize();
        let mut r = ChaCha8Rng::seed_from_u64(1);
        let released = CandidatesParams::default();
        let d = directions(&released, n, &mut r);
        assert_eq!(d.len(), 3);
        for v in &d {
            let angle = v.dot(n).clamp(-1.0, 1.0).acos().to_degrees();
            assert!(angle <= 8.0 + 1e-3, "{angle}° outside the 8° cone");
        }
        let paper = CandidatesParams {
            preset: Preset::Paper,
            ..Default::default()
        };
        let d = directions(&paper, n, &mut r);
        assert_eq!(d.len(), 1 + 6 + 6);
        let mut angles: Vec<i32> = d
            .iter()
            .map(|v| v.dot(n).clamp(-1.0, 1.0).acos().to_degrees().round() as i32)
            .collect();
        angles.dedup();
        assert_eq!(angles, [0, 30, 60]);
    }

    /// Released: the normal's ray decides for the centre. Paper: each direction's own ray, so a
    /// slab right above the centre blocks only the direction along the normal.
    #[test]
    fn each_preset_casts_its_line_of_sight() {
        let m = graspforge_datasets::builtin::cuboid(0.05, 0.05, 0.01);
        let mesh = Arc::new(crate::common::inputs::trimesh(&m).unwrap());
        let scene = SceneGeometry {
            instances: vec![Instance::new(
                2,
                mesh,
                Pose::from_translation(Vec3::new(0.0, 0.0, 0.2)),
            )],
            table_half: 0.6,
        };
        let (pt, n) = (Vec3::new(0.0, 0.0, 0.05), Vec3::Z);
        let mut r = ChaCha8Rng::seed_from_u64(1);
        let released = CandidatesParams::default();
        assert_eq!(sighted_directions(&released, &scene, pt, n, &mut r), None);
        let paper = CandidatesParams {
            preset: Preset::Paper,
            ..Default::default()
        };
        let d = sighted_directions(&paper, &scene, pt, n, &mut r).expect("kept");
        assert_eq!(d.len(), 13);
        assert_eq!(d[0], None, "α = 0 looks straight into the slab");
        assert!(d[1..].iter().all(|v| v.is_some()), "{d:?}");
        // Beside the slab every direction is clear, and released keeps them all.
        let beside = Vec3::new(0.3, 0.0, 0.05);
        let d = sighted_directions(&released, &scene, beside, n, &mut r).expect("clear");
        assert!(d.len() == 3 && d.iter().all(|v| v.is_some()));
    }

    #[test]
    fn blocked_line_of_sight_drops_the_centre() {
        let m = graspforge_datasets::builtin::cuboid(0.05, 0.05, 0.01);
        let mesh = Arc::new(crate::fixtures::parry_mesh(&m));
        // A slab 0.2 m above a point on the table-level object.
        let scene = SceneGeometry {
            instances: vec![Instance::new(
                2,
                mesh,
                Pose::from_translation(Vec3::new(0.0, 0.0, 0.2)),
            )],
            table_half: 0.6,
        };
        assert!(
            !line_of_sight(&scene, Vec3::new(0.0, 0.0, 0.05), Vec3::Z, 0.015, 1.0),
            "the slab blocks it"
        );
        assert!(
            line_of_sight(&scene, Vec3::new(0.3, 0.0, 0.05), Vec3::Z, 0.015, 1.0),
            "clear beside the slab"
        );
        assert!(
            line_of_sight(&scene, Vec3::new(0.0, 0.0, 0.05), Vec3::Z, 0.015, 0.1),
            "too short to reach it"
        );
        assert!(
            !line_of_sight(&scene, Vec3::new(0.3, 0.0, 0.05), -Vec3::Z, 0.015, 1.0),
            "facing the table"
        );
    }
}
