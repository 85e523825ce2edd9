//! The object-agnostic policy: predict, decode every seed at its best approach classes,
//! then refine as the paper's grasp refinement does (the gripper's boxes against the cloud,
//! a score threshold, NMS), best first.

use graspforge_train::Trained;

use super::decode::{Grid, decode_cells};
use super::predict::{Crop, predict};
use crate::cloud::PointCloud;
use crate::grasp::{Grasp, GripperBoxes, nms};

/// How the policy turns predictions into grasps (`graspforge infer`'s flags, the `evaluate`
/// stage's parameters).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct InferOptions {
    pub crop: Crop,
    /// Seeds are drawn by FPS over this fraction of the sampled points, those with the
    /// highest predicted affordance.
    pub seed_fraction: f32,
    /// Approach classes decoded per seed (the best ones).
    pub approaches_per_seed: usize,
    /// Angle × depth cells decoded per (seed, class), the best ones (the paper: 1). More
    /// give the refinement collision-free alternatives to a seed's best cell.
    pub cells_per_seed: usize,
    /// A grasp with more than this many cloud points inside its fingers or base is dropped.
    pub collision_tolerance: usize,
    /// NMS: grasps closer than this (m) and this rotation (degrees) are duplicates.
    pub nms_translation: f32,
    pub nms_rotation_deg: f32,
    /// Grasps scoring below this are dropped (the paper keeps ≥ 0.2).
    pub min_score: f32,
    /// Standoff of depth index 0 and the step between depths (m): `candidates`' grid.
    pub depth_min: f32,
    pub depth_step: f32,
}

impl Default for InferOptions {
    fn default() -> Self {
        InferOptions {
            crop: Crop::AboveTable {
                table_z: 0.0,
                margin: 0.05,
            },
            seed_fraction: 0.5,
            approaches_per_seed: 1,
            cells_per_seed: 1,
            collision_tolerance: 0,
            nms_translation: 0.02,
            nms_rotation_deg: 30.0,
            min_score: 0.2,
            depth_min: 0.01,
            depth_step: 0.01,
        }
    }
}

/// Drop the grasps that collide with the cloud or score below `min_score`, then NMS; best
/// first. The baselines are refined the same way (with their own score floor).
pub fn refine(
    boxes: &GripperBoxes,
    cloud: &PointCloud,
    grasps: Vec<Grasp>,
    opts: &InferOptions,
    min_score: f32,
) -> Vec<Grasp> {
    let free: Vec<Grasp> = grasps
        .into_iter()
        .filter(|g| g.score >= min_score && !boxes.collides(g, cloud, opts.collision_tolerance))
        .collect();
    nms(
        free,
        opts.nms_translation,
        opts.nms_rotation_deg.to_radians(),
    )
}

/// A trained model with the gripper it grasps with.
pub struct Policy {
    pub model: Trained,
    pub boxes: GripperBoxes,
    pub opts: InferOptions,
}

impl Policy {
    pub fn grid(&self) -> Grid {
        Grid {
            classes: self.model.cfg.approach_classes,
            angles: self.model.cfg.angles,
            depths: self.model.cfg.depths,
            depth_min: self.opts.depth_min,
            depth_step: self.opts.depth_step,
        }
    }

    /// Every seed decoded at each of its best classes, before refinement.
    pub fn decoded(&self, cloud: &PointCloud, allowed: Option<&[bool]>, seed: u64) -> Vec<Grasp> {
        let p = predict(
            &self.model,
            cloud,
            self.opts.crop,
            self.opts.seed_fraction,
            self.opts.approaches_per_seed.max(1),
            allowed,
            seed,
        );
        let grid = self.grid();
        let mut out = Vec::new();
        for (s, heads) in p.seeds.iter().zip(&p.grasps) {
            let point = p.prepared.idx[*s as usize];
            if allowed.is_some_and(|a| !a[point as usize]) {
                continue;
            }
            for (class, logits) in heads {
                out.extend(decode_cells(
                    point,
                    cloud.point(point as usize),
                    *class,
                    logits,
                    &grid,
                    self.opts.cells_per_seed,
                ));
            }
        }
        out
    }

    /// The kept grasps, best first: decoded, then refined. `allowed` (a box prompt's points)
    /// restricts the seeds and the grasps to the target.
    pub fn grasps(&self, cloud: &PointCloud, allowed: Option<&[bool]>, seed: u64) -> Vec<Grasp> {
        let all = self.decoded(cloud, allowed, seed);
        refine(&self.boxes, cloud, all, &self.opts, self.opts.min_score)
    }
}
