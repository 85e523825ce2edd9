//! What a camera or a ray can hit in a scene: its placed meshes and a square table top at
//! z = 0. `clouds` renders it, `candidates` casts its line-of-sight rays through it.

use std::cell::RefCell;
use std::sync::Arc;

use arrow_array::RecordBatch;
use graspforge_pipeline::StageError;
use parry3d::bounding_volume::Aabb;
use parry3d::math::{Pose, Vector as Vec3};
use parry3d::query::Ray;
use parry3d::shape::TriMesh;
use rayon::prelude::*;

use super::bvh::{MeshBvh, NO_HIT, PACKET, Rays, TILE, entries, inverse};
use super::camera::Camera;

/// An object placed in a scene, with the hierarchy its rays are traced through.
pub struct Instance {
    pub id: u32,
    pub mesh: Arc<TriMesh>,
    pub pose: Pose,
    aabb: Aabb,
    bvh: MeshBvh,
}

impl Instance {
    pub fn new(id: u32, mesh: Arc<TriMesh>, pose: Pose) -> Self {
        let aabb = mesh.aabb(&pose);
        let bvh = MeshBvh::new(&mesh);
        Instance {
            id,
            mesh,
            pose,
            aabb,
            bvh,
        }
    }
}

/// What a camera can see: placed meshes and a square table top at z = 0.
pub struct SceneGeometry {
    pub instances: Vec<Instance>,
    pub table_half: f32,
}

/// One pixel's hit.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Hit {
    pub point: Vec3,
    /// Unit normal of the hit triangle, facing the camera.
    pub normal: Vec3,
    /// 0 = table.
    pub instance: u32,
    /// Distance along the ray.
    pub depth: f32,
}

const MAX_DEPTH: f32 = 100.0;

thread_local! {
    /// `cast`'s traversal stack, kept between calls.
    static STACK: RefCell<Vec<(u32, f32)>> = const { RefCell::new(Vec::new()) };
}

impl SceneGeometry {
    /// The nearest hit along `ray`.
    pub fn cast(&self, ray: &Ray) -> Option<Hit> {
        let order = 0..self.instances.len();
        STACK.with_borrow_mut(|stack| self.cast_packet(&[*ray], [true], order, stack)[0])
    }

    /// The nearest hit of each active ray of a packet, the instances tried in `order`. Each
    /// ray's answer is the one it would get alone: the table first, then each instance whose
    /// world box the ray enters before its nearest hit so far, through the instance's
    /// hierarchy (parry's triangle test, bit for bit: common/bvh.rs).
    #[inline(always)]
    fn cast_packet<const N: usize>(
        &self,
        rays: &[Ray; N],
        active: [bool; N],
        order: impl IntoIterator<Item = usize>,
        stack: &mut Vec<(u32, f32)>,
    ) -> [Option<Hit>; N] {
        let mut out = [None; N];
        let mut best = [f32::NEG_INFINITY; N];
        for i in 0..N {
            if !active[i] {
                continue;
            }
            best[i] = MAX_DEPTH;
            let ray = &rays[i];
            if ray.dir.z < 0.0 {
                let t = -ray.origin.z / ray.dir.z;
                let p = ray.point_at(t);
                if t > 0.0 && p.x.abs() <= self.table_half && p.y.abs() <= self.table_half {
                    out[i] = Some(Hit {
                        point: p,
                        normal: Vec3::Z,
                        instance: 0,
                        depth: t,
                    });
                    best[i] = t;
                }
            }
        }
        // (instance index, triangle) of each lane's nearest mesh hit.
        let mut on: [Option<(usize, u32)>; N] = [None; N];
        let world: [[f32; N]; 3] =
            std::array::from_fn(|a| std::array::from_fn(|i| rays[i].origin[a]));
        let inv = inverse(&std::array::from_fn(|a| {
            std::array::from_fn(|i| rays[i].dir[a])
        }));
        for k in order {
            let inst = &self.instances[k];
            // The lanes that enter the instance's world box before their nearest hit so far
            // (the inactive ones have -∞ and never do).
            let entry = entries(
                &inst.aabb.mins.into(),
                &inst.aabb.maxs.into(),
                &world,
                &inv,
                &best,
            );
            if entry.iter().all(|t| *t == f32::INFINITY) {
                continue;
            }
            let mut tmax: [f32; N] = std::array::from_fn(|i| {
                if entry[i] < f32::INFINITY {
                    best[i]
                } else {
                    f32::NEG_INFINITY
                }
            });
            let local: [Ray; N] = std::array::from_fn(|i| rays[i].inverse_transform_by(&inst.pose));
            let packed = Rays {
                origin: std::array::from_fn(|a| std::array::from_fn(|i| local[i].origin[a])),
                dir: std::array::from_fn(|a| std::array::from_fn(|i| local[i].dir[a])),
            };
            let mut tri = [NO_HIT; N];
            if inst.bvh.trace(&packed, &mut tmax, &mut tri, stack) {
                for i in 0..N {
                    if tri[i] != NO_HIT {
                        best[i] = tmax[i];
                        on[i] = Some((k, tri[i]));
                    }
                }
            }
        }
        for i in 0..N {
            let Some((k, tri)) = on[i] else { continue };
            let inst = &self.instances[k];
            let ray = &rays[i];
            // As parry reports it: the local normal turned into the world, then faced to the ray.
            let local = ray.inverse_transform_by(&inst.pose);
            let n = (inst.pose.rotation * inst.bvh.normal(tri, local.origin)).normalize_or_zero();
            let n = if n.dot(ray.dir) > 0.0 { -n } else { n };
            out[i] = Some(Hit {
                point: ray.point_at(best[i]),
                normal: n,
                instance: inst.id,
                depth: best[i],
            });
        }
        out
    }

    /// Every pixel of `cam`, row-major.
    pub fn render(&self, cam: &Camera) -> Vec<Option<Hit>> {
        let mut out = Vec::new();
        self.render_into(cam, &mut out);
        out
    }

    /// `render` into `out`, reusing its allocation: a shard that renders a hundred views
    /// holds one image's pixels, not a hundred freed ones the allocator cannot give back.
    /// Bands of `TILE` rows are cast in parallel, each as packets of `TILE` × `TILE` pixels;
    /// a pixel's hit is the one `cast` gives its ray, so the image is the same at any thread
    /// count and any packet size.
    pub fn render_into(&self, cam: &Camera, out: &mut Vec<Option<Hit>>) {
        let w = cam.width as usize;
        out.clear();
        out.resize(w * cam.height as usize, None);
        if w == 0 {
            return;
        }
        // Nearer instances first, so far ones meet shorter rays (ties keep scene order).
        let mut order: Vec<usize> = (0..self.instances.len()).collect();
        let dist = |k: usize| (self.instances[k].aabb.center() - cam.position).length();
        order.sort_by(|&a, &b| dist(a).total_cmp(&dist(b)).then(a.cmp(&b)));
        // AVX2 doubles the lanes of each SIMD step where the CPU has it; the arithmetic is
        // the same IEEE operations either way (no fused multiply-adds), so the image is too.
        #[cfg(target_arch = "x86_64")]
        let avx2 = std::arch::is_x86_feature_detected!("avx2");
        out.par_chunks_mut(w * TILE)
            .enumerate()
            .for_each_init(Vec::new, |stack, (band, rows)| {
                #[cfg(target_arch = "x86_64")]
                if avx2 {
                    // SAFETY: the CPU supports AVX2 (checked above).
                    unsafe { self.render_band_avx2(cam, &order, band, rows, stack) };
                    return;
                }
                self.render_band(cam, &order, band, rows, stack);
            });
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    fn render_band_avx2(
        &self,
        cam: &Camera,
        order: &[usize],
        band: usize,
        rows: &mut [Option<Hit>],
        stack: &mut Vec<(u32, f32)>,
    ) {
        self.render_band(cam, order, band, rows, stack);
    }

    /// Band `band` of `TILE` image rows (fewer at the bottom edge), tile by tile.
    #[inline(always)]
    fn render_band(
        &self,
        cam: &Camera,
        order: &[usize],
        band: usize,
        rows: &mut [Option<Hit>],
        stack: &mut Vec<(u32, f32)>,
    ) {
        let w = cam.width as usize;
        let nrows = rows.len() / w;
        for u0 in (0..w).step_by(TILE) {
            let lane = |i: usize| (u0 + i % TILE, i / TILE);
            let active: [bool; PACKET] = std::array::from_fn(|i| {
                let (u, dv) = lane(i);
                u < w && dv < nrows
            });
            let rays: [Ray; PACKET] = std::array::from_fn(|i| {
                let (u, dv) = lane(i);
                cam.ray(
                    u.min(w - 1) as u32,
                    (band * TILE + dv.min(nrows - 1)) as u32,
                )
            });
            let hits = self.cast_packet(&rays, active, order.iter().copied(), stack);
            for (i, h) in hits.into_iter().enumerate() {
                if active[i] {
                    let (u, dv) = lane(i);
                    rows[dv * w + u] = h;
                }
            }
        }
    }
}

/// The placed meshes of a scene from its `scene_objects` rows (kept instances only).
pub fn scene_geometry(
    placed: &[RecordBatch],
    table_half: f32,
    mut mesh: impl FnMut(&str, f32) -> Result<Arc<TriMesh>, StageError>,
) -> Result<SceneGeometry, StageError> {
    let instances = super::inputs::placed(placed)?
        .into_iter()
        .map(|p| Ok(Instance::new(p.instance, mesh(&p.object, p.scale)?, p.pose)))
        .collect::<Result<Vec<_>, StageError>>()?;
    Ok(SceneGeometry {
        instances,
        table_half,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::fixtures;
    use parry3d::query::RayCast;

    /// What `cast` did before the hierarchies: parry's ray cast through each instance whose
    /// world box the ray enters, in scene order.
    fn parry_cast(scene: &SceneGeometry, ray: &Ray) -> Option<Hit> {
        let mut best: Option<Hit> = None;
        if ray.dir.z < 0.0 {
            let t = -ray.origin.z / ray.dir.z;
            let p = ray.point_at(t);
            if t > 0.0 && p.x.abs() <= scene.table_half && p.y.abs() <= scene.table_half {
                best = Some(Hit {
                    point: p,
                    normal: Vec3::Z,
                    instance: 0,
                    depth: t,
                });
            }
        }
        for inst in &scene.instances {
            let limit = best.map_or(MAX_DEPTH, |b| b.depth);
            if !inst.aabb.intersects_local_ray(ray, limit) {
                continue;
            }
            if let Some(h) = inst
                .mesh
                .cast_ray_and_get_normal(&inst.pose, ray, limit, true)
                && h.time_of_impact < limit
            {
                let n = h.normal.normalize_or_zero();
                let n = if n.dot(ray.dir) > 0.0 { -n } else { n };
                best = Some(Hit {
                    point: ray.point_at(h.time_of_impact),
                    normal: n,
                    instance: inst.id,
                    depth: h.time_of_impact,
                });
            }
        }
        best
    }

    /// A clutter view rendered in packets is parry's, pixel for pixel (depth and instance to
    /// the bit; the normal too but where a ray meets an edge), and each pixel is what `cast`
    /// gives its ray alone. The image is 203×157, so the last band and column of tiles are
    /// partial.
    #[test]
    fn render_is_parrys_pixel_for_pixel() {
        let scene = fixtures::clutter().geometry();
        assert!(scene.instances.len() >= 10);
        let cam = Camera::look_at(
            Vec3::new(0.35, -0.25, 0.8),
            Vec3::new(0.0, 0.0, 0.05),
            (203, 157, 180.0, 180.0, 101.5, 78.5),
        );
        let got = scene.render(&cam);
        assert_eq!(got.len(), 203 * 157);
        let (mut on_objects, mut other_normal) = (0, 0);
        for v in 0..157u32 {
            for u in 0..203u32 {
                let ray = cam.ray(u, v);
                let px = got[(v * 203 + u) as usize];
                assert_eq!(
                    px,
                    scene.cast(&ray),
                    "pixel ({u}, {v}) against its ray alone"
                );
                let want = parry_cast(&scene, &ray);
                match (px, want) {
                    (Some(a), Some(b)) => {
                        assert_eq!(
                            (a.instance, a.depth.to_bits(), a.point),
                            (b.instance, b.depth.to_bits(), b.point),
                            "pixel ({u}, {v})"
                        );
                        if a.normal != b.normal {
                            other_normal += 1;
                        }
                        on_objects += (a.instance != 0) as usize;
                    }
                    (None, None) => {}
                    (a, b) => panic!("pixel ({u}, {v}): {a:?} against parry's {b:?}"),
                }
            }
        }
        assert!(on_objects > 2_000, "{on_objects} pixels on objects");
        assert!(
            other_normal * 1000 <= on_objects,
            "{other_normal} normals differ"
        );
    }
}
