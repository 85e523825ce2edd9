//! What a camera or a ray can hit in a scene: its placed meshes and a square table top at
//! z = 0. `clouds` renders it, `candidates` casts its line-of-sight rays through it.

use std::sync::Arc;

use arrow_array::RecordBatch;
use graspforge_pipeline::StageError;
use parry3d::bounding_volume::Aabb;
use parry3d::math::{Pose, Vector as Vec3};
use parry3d::query::{Ray, RayCast};
use parry3d::shape::TriMesh;
use rayon::prelude::*;

use super::camera::Camera;

/// An object placed in a scene.
pub struct Instance {
    pub id: u32,
    pub mesh: Arc<TriMesh>,
    pub pose: Pose,
    aabb: Aabb,
}

impl Instance {
    pub fn new(id: u32, mesh: Arc<TriMesh>, pose: Pose) -> Self {
        let aabb = mesh.aabb(&pose);
        Instance {
            id,
            mesh,
            pose,
            aabb,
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

impl SceneGeometry {
    /// The nearest hit along `ray`.
    pub fn cast(&self, ray: &Ray) -> Option<Hit> {
        let mut best: Option<Hit> = None;
        if ray.dir.z < 0.0 {
            let t = -ray.origin.z / ray.dir.z;
            let p = ray.point_at(t);
            if t > 0.0 && p.x.abs() <= self.table_half && p.y.abs() <= self.table_half {
                best = Some(Hit {
                    point: p,
                    normal: Vec3::Z,
                    instance: 0,
                    depth: t,
                });
            }
        }
        for inst in &self.instances {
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

    /// Every pixel of `cam`, row-major; rows are cast in parallel.
    pub fn render(&self, cam: &Camera) -> Vec<Option<Hit>> {
        let mut out = Vec::new();
        self.render_into(cam, &mut out);
        out
    }

    /// `render` into `out`, reusing its allocation: a shard that renders a hundred views
    /// holds one image's pixels, not a hundred freed ones the allocator cannot give back.
    pub fn render_into(&self, cam: &Camera, out: &mut Vec<Option<Hit>>) {
        let w = cam.width as usize;
        out.clear();
        out.resize(w * cam.height as usize, None);
        out.par_chunks_mut(w).enumerate().for_each(|(v, row)| {
            for (u, px) in row.iter_mut().enumerate() {
                *px = self.cast(&cam.ray(u as u32, v as u32));
            }
        });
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
