//! Stage `clouds`: virtual depth cameras over each scene (parry3d ray casting). One shard per
//! scene; it reads the scene and the meshes of the objects the scene uses.
//!
//! Multi-view (MV): the released preset's five cameras at (0,0,2.2), (0,±3,1.5), (±3,0,1.5)
//! looking at the origin, merged in the world frame into one cloud. Single-view (SV): K random
//! views per scene (released 100, paper 200), radius U(1,4), at least 0.5 m above the table.
//! Intrinsics default to the released fx = fy = 1466, cx = 640, cy = 360 at 1280×720; a
//! resolution scale keeps the field of view.

use crate::common::choices::Preset;
use crate::names;
use std::sync::Arc;

use arrow_array::types::UInt32Type;
use arrow_array::{
    ArrayRef, BinaryArray, Float64Array, RecordBatch, StringArray, UInt32Array, UInt64Array,
};
use graspforge_pipeline::{
    ParamProblem, PlanContext, Reject, ShardContext, ShardOutput, ShardPlan, Stage, StageError,
    StageInfo,
};
use graspforge_schemas::BatchBuilder;
use graspforge_schemas::{clouds as schema, scenes as sschema};
use parry3d::math::Vector as Vec3;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr_free::normal;

use crate::common::arrays::{fixed_f64, lists};
use crate::common::camera::Camera;
use crate::common::geometry::{Hit, SceneGeometry, scene_geometry};

pub mod images;
pub mod read;

pub use images::ViewImages;
pub use read::{CloudMeta, CloudPoints, SceneClouds, Which, camera_from_view};

use crate::common::inputs::MeshCache;
use crate::common::inputs::scene_support;

pub const NAME: &str = names::CLOUDS;

/// The released code's multi-view rig.
pub const MV_CAMERAS: [[f64; 3]; 5] = [
    [0.0, 0.0, 2.2],
    [0.0, 3.0, 1.5],
    [0.0, -3.0, 1.5],
    [3.0, 0.0, 1.5],
    [-3.0, 0.0, 1.5],
];

graspforge_pipeline::params! {
    pub struct CloudsParams {
        /// `released` (100 single views) or `paper` (200).
        pub preset: Preset = Preset::Released, unit "choice";
        /// Single views per scene (negative: the preset's).
        pub sv_views: i64 = -1, unit "count";
        /// Render the multi-view rig and merge it into cloud 0.
        pub mv: bool = true, unit "flag";
        /// Multi-view camera positions, all looking at the origin (released: 5 cameras).
        pub mv_cameras: Vec<[f64; 3]> = MV_CAMERAS.to_vec(), unit "m";
        /// Image width before resolution_scale (released: 1280).
        pub width: u32 = 1280, unit "px";
        /// Image height before resolution_scale (released: 720).
        pub height: u32 = 720, unit "px";
        /// Focal length x (released: 1466).
        pub fx: f64 = 1466.0, unit "px";
        /// Focal length y (released: 1466).
        pub fy: f64 = 1466.0, unit "px";
        /// Principal point x (released: 640).
        pub cx: f64 = 640.0, unit "px";
        /// Principal point y (released: 360).
        pub cy: f64 = 360.0, unit "px";
        /// Scales width, height and intrinsics together (the field of view stays).
        pub resolution_scale: f64 = 1.0, unit "1";
        /// Single-view camera distance from the origin, uniform in this range (released: 1..4).
        pub sv_radius: [f64; 2] = [1.0, 4.0], unit "m";
        /// Single-view cameras are at least this high (released: 0.5).
        pub sv_min_height: f64 = 0.5, unit "m";
        /// Depth noise: σ = noise_k · depth² (m), along each ray; 0 = none.
        pub noise_k: f64 = 0.0, unit "1/m";
        /// Voxel-grid downsampling cell (m); 0 = none.
        pub voxel_size: f64 = 0.0, unit "m";
        /// Random (seeded) subsample to at most this many points per cloud; 0 = all.
        pub max_points: u32 = 0, unit "count";
        /// Depth step of the stored images: a rebuilt point is within half of it of the
        /// rendered one, along its ray (0.1 mm: below the 0.5 mm of a good depth sensor).
        pub depth_quantum: f64 = 0.0001, unit "m";
    }
}

impl CloudsParams {
    pub fn sv_count(&self) -> usize {
        if self.sv_views >= 0 {
            self.sv_views as usize
        } else if self.preset == Preset::Paper {
            200
        } else {
            100
        }
    }
    /// (width, height, fx, fy, cx, cy) after `resolution_scale`.
    pub fn intrinsics(&self) -> (u32, u32, f32, f32, f32, f32) {
        let s = self.resolution_scale;
        (
            ((self.width as f64 * s).round() as u32).max(1),
            ((self.height as f64 * s).round() as u32).max(1),
            (self.fx * s) as f32,
            (self.fy * s) as f32,
            (self.cx * s) as f32,
            (self.cy * s) as f32,
        )
    }
}

/// Remove all but one point per voxel (the first in scan order: deterministic).
pub fn voxel_downsample(hits: Vec<Hit>, size: f32) -> Vec<Hit> {
    let mut seen = std::collections::HashSet::new();
    hits.into_iter()
        .filter(|h| {
            seen.insert((
                (h.point.x / size).floor() as i64,
                (h.point.y / size).floor() as i64,
                (h.point.z / size).floor() as i64,
            ))
        })
        .collect()
}

pub struct Clouds;

impl Stage for Clouds {
    type Params = CloudsParams;

    /// The stage's static facts, in one place.
    const INFO: StageInfo = StageInfo {
        name: NAME,
        version: 2,
        description: "Render each scene with virtual depth cameras (ray casting): a merged multi-view cloud and random single views, with normals and instance ids.",
        inputs: &[names::SCENES, names::OBJECTS],
        optional_inputs: &[],
        tables: &[
            schema::views,
            schema::clouds,
            schema::mv_images,
            schema::sv_images,
        ],
        item_unit: None,
    };

    fn check(&self, p: &CloudsParams) -> Result<(), ParamProblem> {
        if !(p.resolution_scale.is_finite()
            && p.resolution_scale > 0.0
            && p.resolution_scale <= 4.0)
        {
            return ParamProblem::err(
                "resolution_scale",
                format!("{} must be in (0, 4]", p.resolution_scale),
            );
        }
        if p.fx <= 0.0 || p.fy <= 0.0 || p.width == 0 || p.height == 0 {
            return ParamProblem::err("fx", "intrinsics and image size must be positive");
        }
        if !(p.sv_radius[0] > 0.0 && p.sv_radius[0] <= p.sv_radius[1]) {
            return ParamProblem::err(
                "sv_radius",
                format!("{:?} is not a positive range", p.sv_radius),
            );
        }
        if p.sv_min_height >= p.sv_radius[1] {
            return ParamProblem::err("sv_min_height", "must be below the largest radius");
        }
        if !(p.depth_quantum > 0.0 && p.depth_quantum <= 0.01) {
            return ParamProblem::err(
                "depth_quantum",
                format!("{} must be in (0, 0.01] m", p.depth_quantum),
            );
        }
        if p.noise_k < 0.0 || p.voxel_size < 0.0 {
            return ParamProblem::err("noise_k", "noise_k and voxel_size must be ≥ 0");
        }
        Ok(())
    }
    fn plan(&self, _p: &CloudsParams, ctx: &PlanContext) -> Result<Vec<ShardPlan>, StageError> {
        Ok(ctx
            .upstream(crate::names::SCENES)?
            .iter()
            .map(|s| {
                let mut reads = vec![(crate::names::SCENES.to_string(), s.id.clone())];
                reads.extend(
                    s.reads
                        .iter()
                        .filter(|(st, _)| st == crate::names::OBJECTS)
                        .cloned(),
                );
                ShardPlan {
                    id: s.id.clone(),
                    fingerprint: None,
                    reads,
                    data: serde_json::Value::Null,
                }
            })
            .collect())
    }
    fn run_shard(
        &self,
        p: &CloudsParams,
        shard: &ShardPlan,
        ctx: &ShardContext,
    ) -> Result<ShardOutput, StageError> {
        let mut out = ShardOutput::default();
        let placed = ctx
            .inputs
            .read(crate::names::SCENES, &shard.id, sschema::SCENE_OBJECTS)?;
        if placed.iter().all(|b| b.num_rows() == 0) {
            out.rejects.push(Reject {
                item: shard.id.clone(),
                file: None,
                field: None,
                reason: "scene_rejected".into(),
                detail: format!(
                    "scene {} has no objects (rejected by `scenes`; see its rejects)",
                    shard.id
                ),
            });
            return Ok(out);
        }
        let mut meshes = MeshCache::new(ctx, false);
        let support = scene_support(ctx, &shard.id)?.ok_or_else(|| {
            StageError::new(format!("scenes/{}: objects but no scene row", shard.id))
        })?;
        let geometry = scene_geometry(&placed, support.table_half as f32, |object, scale| {
            meshes.get_scaled(object, scale)
        })?;
        let cams = cameras(p, ctx.seed);
        // Each view is compressed as soon as it is rendered and its hits are dropped, so a
        // shard holds one view's hits plus the compressed images of the views before it. The
        // MV cameras come first, so the merged cloud is cloud 0.
        let mut view_rows = Vec::new();
        let (mut mv_images, mut sv_images) = (Vec::new(), Vec::new());
        let mut clouds: Vec<CloudMeta> = Vec::new();
        let mut mv_ids = Vec::new();
        let mut stored = 0usize;
        let mut pixels = Vec::new();
        for (i, (kind, cam)) in cams.iter().enumerate() {
            let seed = ctx.seed ^ (0x9E37_79B9 + i as u64);
            let img = render_view(p, &geometry, cam, seed, &mut pixels);
            stored += img.stored_bytes();
            view_rows.push((i as u32, *kind, *cam));
            let k = clouds.len() as u32;
            let mut meta = CloudMeta {
                cloud_id: k,
                kind: kind.to_string(),
                view_ids: vec![i as u32],
                num_points: img.num_hits,
                voxel_size: p.voxel_size,
                max_points: p.max_points,
                thin_seed: ctx.seed ^ (0xC10D + k as u64),
            };
            if *kind == "mv" {
                mv_ids.push(i as u32);
                mv_images.push((i as u32, img));
                let last_mv = cams.get(i + 1).is_none_or(|c| c.0 != "mv");
                if !last_mv {
                    continue;
                }
                meta.view_ids = std::mem::take(&mut mv_ids);
                meta.num_points = mv_images.iter().map(|(_, m)| m.num_hits).sum();
            } else {
                sv_images.push((i as u32, img));
            }
            clouds.push(meta);
        }
        // The thinned size of each cloud is what a reader rebuilds: counted by rebuilding.
        if p.voxel_size > 0.0 || p.max_points > 0 {
            let cams_by_id: std::collections::BTreeMap<u32, Camera> =
                view_rows.iter().map(|v| (v.0, v.2)).collect();
            let imgs: std::collections::BTreeMap<u32, &ViewImages> = mv_images
                .iter()
                .chain(&sv_images)
                .map(|(v, m)| (*v, m))
                .collect();
            for c in &mut clouds {
                let mut hits = Vec::new();
                for v in &c.view_ids {
                    hits.extend(
                        images::decode(&cams_by_id[v], imgs[v]).map_err(StageError::caused_by)?,
                    );
                }
                c.num_points = thin(c.voxel_size, c.max_points, hits, c.thin_seed).len() as u32;
            }
        }
        let points: usize = clouds.iter().map(|c| c.num_points as usize).sum();
        out.metrics.insert("views".into(), view_rows.len() as f64);
        out.metrics.insert("points".into(), points as f64);
        out.metrics.insert("image_bytes".into(), stored as f64);
        let v = views_batch(&shard.id, &view_rows).map_err(StageError::caused_by)?;
        out.tables.insert(schema::VIEWS.into(), vec![v]);
        let c = clouds_batch(&shard.id, &clouds).map_err(StageError::caused_by)?;
        out.tables.insert(schema::CLOUDS.into(), vec![c]);
        for (table, imgs) in [
            (schema::MV_IMAGES, mv_images),
            (schema::SV_IMAGES, sv_images),
        ] {
            let b = images_batch(table, &shard.id, &imgs).map_err(StageError::caused_by)?;
            out.tables.insert(table.into(), vec![b]);
        }
        Ok(out)
    }
}

/// Render one view into `pixels` (a buffer reused across views), add its depth noise (drawn
/// from `noise_seed`) and compress it: what `clouds` stores for every view, and what clutter
/// removal sees.
pub fn render_view(
    p: &CloudsParams,
    geometry: &SceneGeometry,
    cam: &Camera,
    noise_seed: u64,
    pixels: &mut Vec<Option<Hit>>,
) -> ViewImages {
    geometry.render_into(cam, pixels);
    add_noise(p, cam, pixels, noise_seed);
    images::encode(cam, pixels, p.depth_quantum)
}

/// The cameras of a scene: the MV rig (if on), then the seeded single views.
pub fn cameras(p: &CloudsParams, seed: u64) -> Vec<(&'static str, Camera)> {
    let intr = p.intrinsics();
    let mut out = Vec::new();
    if p.mv {
        for c in &p.mv_cameras {
            out.push((
                "mv",
                Camera::look_at(
                    Vec3::new(c[0] as f32, c[1] as f32, c[2] as f32),
                    Vec3::ZERO,
                    intr,
                ),
            ));
        }
    }
    let mut r = ChaCha8Rng::seed_from_u64(seed);
    for _ in 0..p.sv_count() {
        let radius = r.random_range(p.sv_radius[0]..=p.sv_radius[1]);
        let min_el = (p.sv_min_height / radius).clamp(0.0, 1.0).asin();
        let el = r.random_range(min_el..=(std::f64::consts::FRAC_PI_2 - 0.05).max(min_el));
        let az = r.random_range(0.0..std::f64::consts::TAU);
        let pos = Vec3::new(
            (radius * el.cos() * az.cos()) as f32,
            (radius * el.cos() * az.sin()) as f32,
            (radius * el.sin()) as f32,
        );
        out.push(("sv", Camera::look_at(pos, Vec3::ZERO, intr)));
    }
    out
}

/// Depth noise along each ray (σ = noise_k · depth²), drawn from `seed`; none at noise_k 0.
pub fn add_noise(p: &CloudsParams, cam: &Camera, pixels: &mut [Option<Hit>], seed: u64) {
    if p.noise_k > 0.0 {
        let mut r = ChaCha8Rng::seed_from_u64(seed);
        for h in pixels.iter_mut().flatten() {
            let sigma = p.noise_k as f32 * h.depth * h.depth;
            let dir = (h.point - cam.position).normalize();
            h.point += dir * sigma * normal(&mut r) as f32;
        }
    }
}

/// A cloud's hits thinned: the voxel grid (`voxel_size` > 0), then a subsample to
/// `max_points` (> 0) drawn from `seed`.
pub fn thin(voxel_size: f64, max_points: u32, mut hits: Vec<Hit>, seed: u64) -> Vec<Hit> {
    if voxel_size > 0.0 {
        hits = voxel_downsample(hits, voxel_size as f32);
    }
    if max_points > 0 && hits.len() > max_points as usize {
        let mut r = ChaCha8Rng::seed_from_u64(seed);
        hits = subsample(hits, max_points as usize, &mut r);
    }
    hits
}

fn subsample(hits: Vec<Hit>, n: usize, r: &mut ChaCha8Rng) -> Vec<Hit> {
    // Partial Fisher-Yates on indices, then keep scan order.
    let mut idx: Vec<usize> = (0..hits.len()).collect();
    for i in 0..n {
        let j = r.random_range(i..idx.len());
        idx.swap(i, j);
    }
    let mut keep = idx[..n].to_vec();
    keep.sort_unstable();
    keep.into_iter().map(|i| hits[i]).collect()
}

fn views_batch(
    scene: &str,
    views: &[(u32, &str, Camera)],
) -> Result<RecordBatch, graspforge_schemas::BatchError> {
    let n = views.len();
    let f = |g: &dyn Fn(&Camera) -> f32| {
        Arc::new(Float64Array::from_iter_values(
            views.iter().map(|v| g(&v.2) as f64),
        )) as ArrayRef
    };
    let pos: Vec<[f64; 3]> = views
        .iter()
        .map(|v| v.2.position.to_array().map(|x| x as f64))
        .collect();
    let rot: Vec<[f64; 4]> = views
        .iter()
        .map(|v| v.2.rotation.to_array().map(|x| x as f64))
        .collect();
    BatchBuilder::new(&schema::views())
        .array("scene_id", Arc::new(StringArray::from(vec![scene; n])))?
        .array(
            "view_id",
            Arc::new(UInt32Array::from_iter_values(views.iter().map(|v| v.0))),
        )?
        .array(
            "kind",
            Arc::new(StringArray::from_iter_values(views.iter().map(|v| v.1))),
        )?
        .array("position", fixed_f64(pos.iter().map(|p| Some(&p[..])), 3))?
        .array(
            "orientation",
            fixed_f64(rot.iter().map(|q| Some(&q[..])), 4),
        )?
        .array(
            "width",
            Arc::new(UInt32Array::from_iter_values(
                views.iter().map(|v| v.2.width),
            )),
        )?
        .array(
            "height",
            Arc::new(UInt32Array::from_iter_values(
                views.iter().map(|v| v.2.height),
            )),
        )?
        .array("fx", f(&|c| c.fx))?
        .array("fy", f(&|c| c.fy))?
        .array("cx", f(&|c| c.cx))?
        .array("cy", f(&|c| c.cy))?
        .finish()
}

/// The `clouds` rows of a scene.
fn clouds_batch(
    scene: &str,
    clouds: &[CloudMeta],
) -> Result<RecordBatch, graspforge_schemas::BatchError> {
    let u32s = |f: &dyn Fn(&CloudMeta) -> u32| {
        Arc::new(UInt32Array::from_iter_values(clouds.iter().map(f))) as ArrayRef
    };
    BatchBuilder::new(&schema::clouds())
        .array(
            "scene_id",
            Arc::new(StringArray::from(vec![scene; clouds.len()])),
        )?
        .array("cloud_id", u32s(&|c| c.cloud_id))?
        .array(
            "kind",
            Arc::new(StringArray::from_iter_values(
                clouds.iter().map(|c| c.kind.as_str()),
            )),
        )?
        .array(
            "view_ids",
            lists::<UInt32Type>(clouds.iter().map(|c| c.view_ids.as_slice())),
        )?
        .array("num_points", u32s(&|c| c.num_points))?
        .array(
            "voxel_size",
            Arc::new(Float64Array::from_iter_values(
                clouds.iter().map(|c| c.voxel_size),
            )),
        )?
        .array("max_points", u32s(&|c| c.max_points))?
        .array(
            "thin_seed",
            Arc::new(UInt64Array::from_iter_values(
                clouds.iter().map(|c| c.thin_seed),
            )),
        )?
        .finish()
}

/// The `mv_images` or `sv_images` rows of a scene.
fn images_batch(
    table: &str,
    scene: &str,
    imgs: &[(u32, ViewImages)],
) -> Result<RecordBatch, graspforge_schemas::BatchError> {
    let schema = if table == schema::MV_IMAGES {
        schema::mv_images()
    } else {
        schema::sv_images()
    };
    let n = imgs.len();
    let bin = |f: &dyn Fn(&ViewImages) -> &[u8]| {
        Arc::new(BinaryArray::from_iter_values(
            imgs.iter().map(|(_, m)| f(m)),
        )) as ArrayRef
    };
    BatchBuilder::new(&schema)
        .array("scene_id", Arc::new(StringArray::from(vec![scene; n])))?
        .array(
            "view_id",
            Arc::new(UInt32Array::from_iter_values(imgs.iter().map(|v| v.0))),
        )?
        .array(
            "encoding",
            Arc::new(StringArray::from(vec![images::ENCODING; n])),
        )?
        .array(
            "num_hits",
            Arc::new(UInt32Array::from_iter_values(
                imgs.iter().map(|v| v.1.num_hits),
            )),
        )?
        .array(
            "depth_quantum",
            Arc::new(Float64Array::from_iter_values(
                imgs.iter().map(|v| v.1.depth_quantum),
            )),
        )?
        .array("depth", bin(&|m| &m.depth))?
        .array("normals", bin(&|m| &m.normals))?
        .array("instances", bin(&|m| &m.instances))?
        .finish()
}

/// A standard normal draw (Box–Muller), so no distribution crate is needed for one function.
mod rand_distr_free {
    use rand::Rng;
    pub fn normal(r: &mut impl Rng) -> f64 {
        let u1: f64 = r.random_range(f64::EPSILON..1.0);
        let u2: f64 = r.random_range(0.0..1.0);
        (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::common::geometry::{Instance, SceneGeometry};
    use parry3d::math::Pose;
    use parry3d::shape::TriMesh;

    fn box_mesh(h: [f32; 3]) -> Arc<TriMesh> {
        let m = graspforge_datasets::builtin::cuboid(h[0] as f64, h[1] as f64, h[2] as f64);
        Arc::new(crate::fixtures::parry_mesh(&m))
    }

    fn intr(w: u32, h: u32) -> (u32, u32, f32, f32, f32, f32) {
        (
            w,
            h,
            1466.0 * w as f32 / 1280.0,
            1466.0 * w as f32 / 1280.0,
            w as f32 / 2.0,
            h as f32 / 2.0,
        )
    }

    #[test]
    fn a_box_renders_on_its_visible_faces_with_their_normals() {
        let h = [0.05f32, 0.04, 0.03];
        let centre = Vec3::new(0.0, 0.0, 0.03);
        let scene = SceneGeometry {
            instances: vec![Instance::new(
                1,
                box_mesh(h),
                Pose::from_translation(centre),
            )],
            table_half: 0.6,
        };
        let cam_pos = Vec3::new(0.5, 0.35, 0.6);
        let cam = Camera::look_at(cam_pos, Vec3::ZERO, intr(320, 180));
        let hits: Vec<Hit> = scene.render(&cam).into_iter().flatten().collect();
        let on_box: Vec<&Hit> = hits.iter().filter(|x| x.instance == 1).collect();
        assert!(on_box.len() > 500, "{} box points", on_box.len());
        let mut faces = std::collections::BTreeSet::new();
        for x in &on_box {
            let p = x.point - centre;
            // On the surface: the largest normalised coordinate is 1 (within 1e-4 m).
            let gaps = [p.x.abs() - h[0], p.y.abs() - h[1], p.z.abs() - h[2]];
            let (axis, gap) = gaps
                .iter()
                .enumerate()
                .map(|(i, g)| (i, *g))
                .max_by(|a, b| a.1.total_cmp(&b.1))
                .unwrap();
            assert!(gap.abs() < 1e-4, "point {p:?} is {gap} m off the box");
            let mut n = Vec3::ZERO;
            n[axis] = p[axis].signum();
            assert!(
                (x.normal - n).length() < 1e-4,
                "normal {:?} on face {n:?}",
                x.normal
            );
            assert!(
                x.normal.dot(cam_pos - x.point) > 0.0,
                "normal faces away from the camera"
            );
            faces.insert((axis, p[axis] > 0.0));
        }
        // The camera (at +x, +y, +z) sees exactly the +x, +y and +z faces; the others are occluded.
        assert_eq!(
            faces.into_iter().collect::<Vec<_>>(),
            vec![(0, true), (1, true), (2, true)]
        );
        // Everything else is table, at z = 0 facing up.
        for x in hits.iter().filter(|x| x.instance == 0) {
            assert!(x.point.z.abs() < 1e-5 && (x.normal - Vec3::Z).length() < 1e-6);
        }
    }

    /// A view stored and rebuilt: the same pixels hit the same instances, every point lies
    /// within half a depth quantum of the rendered one along its ray, normals within 0.006°,
    /// and a damaged stream is an error, not a wrong cloud.
    #[test]
    fn stored_views_rebuild_within_the_quantum() {
        let scene = SceneGeometry {
            instances: vec![
                Instance::new(
                    3,
                    box_mesh([0.05, 0.04, 0.03]),
                    Pose::from_translation(Vec3::new(0.0, 0.0, 0.03)),
                ),
                Instance::new(
                    9,
                    box_mesh([0.02, 0.06, 0.02]),
                    Pose::new(Vec3::new(0.12, -0.05, 0.02), Vec3::new(0.0, 0.0, 0.6)),
                ),
            ],
            table_half: 0.3,
        };
        let cam = Camera::look_at(Vec3::new(0.6, 0.4, 0.7), Vec3::ZERO, intr(320, 180));
        let mut pixels = scene.render(&cam);
        let p = CloudsParams {
            noise_k: 0.002,
            ..Default::default()
        };
        add_noise(&p, &cam, &mut pixels, 5);
        let hits: Vec<Hit> = pixels.iter().flatten().copied().collect();
        for q in [0.0001, 0.001] {
            let img = images::encode(&cam, &pixels, q);
            assert_eq!(img.num_hits as usize, hits.len());
            let back = images::decode(&cam, &img).unwrap();
            assert_eq!(back.len(), hits.len());
            let mut worst = 0.0f32;
            for (a, b) in hits.iter().zip(&back) {
                assert_eq!(a.instance, b.instance);
                worst = worst.max((a.point - b.point).length());
                let angle = images::tests::angle_deg(a.normal, b.normal);
                assert!(angle < 0.006, "normal {angle}° off");
            }
            assert!(
                worst <= q as f32 / 2.0 + 2e-6,
                "{worst} m off at quantum {q}"
            );
            // The bound is met by quantising, not by storing more: the error reaches it.
            assert!(
                worst > q as f32 / 4.0,
                "{worst} m: the depth is not quantised?"
            );
        }
        let img = images::encode(&cam, &pixels, 0.0001);
        // Under 4 bytes a hit: 28 as f32 points, normals and ids.
        let per_hit = img.stored_bytes() as f64 / hits.len() as f64;
        assert!(per_hit < 4.0, "{per_hit} B per hit");
        let mut bad = img.clone();
        bad.depth.truncate(bad.depth.len() / 2);
        assert!(images::decode(&cam, &bad).is_err());
        let mut bad = img.clone();
        bad.num_hits += 1;
        assert!(images::decode(&cam, &bad).is_err());
        let small = Camera { width: 160, ..cam };
        assert!(images::decode(&small, &img).is_err(), "wrong camera size");
    }

    #[test]
    fn occluded_objects_render_nothing_and_ids_match_the_object_hit() {
        // A small box hidden behind a large one, seen from +x.
        let big = Instance::new(
            1,
            box_mesh([0.05, 0.1, 0.1]),
            Pose::from_translation(Vec3::new(0.0, 0.0, 0.1)),
        );
        let small = Instance::new(
            7,
            box_mesh([0.02, 0.02, 0.02]),
            Pose::from_translation(Vec3::new(-0.15, 0.0, 0.02)),
        );
        let scene = SceneGeometry {
            instances: vec![big, small],
            table_half: 0.6,
        };
        let side = Camera::look_at(
            Vec3::new(1.0, 0.0, 0.1),
            Vec3::new(0.0, 0.0, 0.1),
            intr(320, 180),
        );
        let hits: Vec<Hit> = scene.render(&side).into_iter().flatten().collect();
        assert!(hits.iter().any(|x| x.instance == 1));
        assert!(
            !hits.iter().any(|x| x.instance == 7),
            "the hidden box rendered points"
        );
        // From above, both show, and every point carries the id of the box it lies in.
        let top = Camera::look_at(Vec3::new(0.0, 0.0, 1.5), Vec3::ZERO, intr(320, 180));
        let hits: Vec<Hit> = scene.render(&top).into_iter().flatten().collect();
        for x in hits.iter().filter(|x| x.instance != 0) {
            let inside_small = (x.point.x + 0.15).abs() <= 0.0201 && x.point.y.abs() <= 0.0201;
            assert_eq!(
                x.instance == 7,
                inside_small,
                "point {:?} has id {}",
                x.point,
                x.instance
            );
        }
        assert!(hits.iter().any(|x| x.instance == 7));
    }

    #[test]
    fn cameras_follow_the_preset_and_stay_above_the_table() {
        let p = CloudsParams {
            sv_views: 50,
            ..Default::default()
        };
        let cams = cameras(&p, 9);
        assert_eq!(cams.len(), 55);
        assert_eq!(cams.iter().filter(|c| c.0 == "mv").count(), 5);
        for (_, c) in &cams[5..] {
            let r = c.position.length();
            assert!(
                (0.999..=4.001).contains(&r) && c.position.z >= 0.5 - 1e-5,
                "{:?}",
                c.position
            );
            // The optical axis points at the origin.
            let axis = c.rotation * Vec3::Z;
            assert!((axis - (-c.position).normalize()).length() < 1e-4);
        }
        assert_eq!(cams, cameras(&p, 9));
        assert_eq!(CloudsParams::default().sv_count(), 100);
        assert_eq!(
            CloudsParams {
                preset: Preset::Paper,
                ..Default::default()
            }
            .sv_count(),
            200
        );
    }
}
