//! The two baselines of the evaluation, each refined like the model's grasps (collision
//! check against the cloud, NMS) and executed the same way.
//!
//! - **GPD-like** (`gpd`): the classic geometric recipe. At points sampled on the clutter
//!   (above the table, inside the crop), the hand's approach is the local surface normal
//!   (the mean normal of the neighbours within `normal_radius`), the closing axis is swept
//!   over the in-plane angles and the standoff over the depths, and every hypothesis that
//!   does not collide with the cloud is scored by hand: the antipodal fraction of the points
//!   between the fingers (points whose normal faces one finger within the friction cone,
//!   the smaller side over all of them, ×2) blended with how full the closing region is.
//!   The best hypothesis per sampled point is kept.
//! - **Random** (`random`): points drawn from the same pool, an approach uniform on the
//!   hemisphere around the point's normal, a uniform angle and depth from the grid; kept
//!   when collision-free, with a random score (a random ranking).

use parry3d::math::Vector as Vec3;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::cloud::PointCloud;
use crate::grasp::{Grasp, GripperBoxes};
use crate::infer::{Crop, InferOptions};

/// The baselines' own knobs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BaselineOptions {
    /// Points sampled per cloud.
    pub samples: usize,
    /// Neighbourhood (m) whose mean normal is the approach (GPD's local frame).
    pub normal_radius: f32,
    /// Half angle (degrees) of the friction cone of the antipodal test.
    pub friction_deg: f32,
    /// Points between the fingers that count as a full closing region.
    pub full_region: usize,
    /// Fewest points between the fingers for a GPD hypothesis.
    pub min_points: usize,
}

impl Default for BaselineOptions {
    fn default() -> Self {
        BaselineOptions {
            samples: 60,
            normal_radius: 0.01,
            friction_deg: 30.0,
            full_region: 40,
            min_points: 5,
        }
    }
}

/// The points the baselines sample at: the clutter inside the crop (above the table).
fn pool(cloud: &PointCloud, crop: Crop) -> Vec<usize> {
    let table_z = match crop {
        Crop::AboveTable { table_z, .. } => table_z,
        Crop::None => f32::NEG_INFINITY,
    };
    (0..cloud.len())
        .filter(|&i| cloud.points[3 * i + 2] > table_z + crate::infer::ABOVE_TABLE)
        .collect()
}

/// The GPD-like hand score of `g` (None: not a grasp, too few points between the fingers).
pub fn gpd_score(
    boxes: &GripperBoxes,
    g: &Grasp,
    cloud: &PointCloud,
    o: &BaselineOptions,
) -> Option<f32> {
    let between = boxes.between_fingers(g, cloud);
    if between.len() < o.min_points {
        return None;
    }
    let x = g.rotation() * Vec3::X;
    let c = o.friction_deg.to_radians().cos();
    let (mut plus, mut minus) = (0usize, 0usize);
    for &i in &between {
        let d = Vec3::from(cloud.normal(i)).normalize().dot(x);
        if d > c {
            plus += 1;
        } else if d < -c {
            minus += 1;
        }
    }
    let antipodal = 2.0 * plus.min(minus) as f32 / between.len() as f32;
    let fill = (between.len() as f32 / o.full_region as f32).min(1.0);
    Some(0.5 * antipodal + 0.5 * fill)
}

/// A baseline's fixed inputs: the gripper, the policy's options (crop, collision tolerance,
/// depth grid), its own knobs and the grasp grid (angles × depths).
pub struct Baseline<'a> {
    pub boxes: &'a GripperBoxes,
    pub opts: &'a InferOptions,
    pub o: &'a BaselineOptions,
    pub angles: usize,
    pub depths: usize,
}

impl Baseline<'_> {
    /// The sample points' pool and the draws' generator (None: nothing to sample from).
    fn start(&self, cloud: &PointCloud, seed: u64) -> Option<(Vec<usize>, ChaCha8Rng)> {
        let pool = pool(cloud, self.opts.crop);
        (!pool.is_empty()).then(|| (pool, ChaCha8Rng::seed_from_u64(seed)))
    }

    /// The grasp at cloud point `i` with approach `v` and grid cell (a, d), score 0.
    fn at(&self, cloud: &PointCloud, i: usize, v: Vec3, a: usize, d: usize) -> Grasp {
        Grasp::new(
            i as u32,
            cloud.point(i),
            v.into(),
            std::f32::consts::PI * a as f32 / self.angles as f32,
            self.opts.depth_min + self.opts.depth_step * d as f32,
            0.0,
        )
    }

    /// GPD-like grasps of `cloud`, before refinement (one per sampled point at most).
    pub fn gpd(&self, cloud: &PointCloud, seed: u64) -> Vec<Grasp> {
        let Some((pool, mut rng)) = self.start(cloud, seed) else {
            return Vec::new();
        };
        let (o, opts) = (self.o, self.opts);
        let r2 = o.normal_radius * o.normal_radius;
        let mut out = Vec::new();
        for _ in 0..o.samples {
            let i = pool[rng.random_range(0..pool.len())];
            let p = Vec3::from(cloud.point(i));
            let mut n = Vec3::ZERO;
            for &j in &pool {
                if (Vec3::from(cloud.point(j)) - p).length_squared() <= r2 {
                    n += Vec3::from(cloud.normal(j)).normalize();
                }
            }
            if n.length() < 1e-6 {
                continue;
            }
            // Every hypothesis at this point stays within the gripper's reach of it (plus the
            // deepest standoff): check them against those points only.
            let local = cloud.near(
                p.into(),
                self.boxes.reach + opts.depth_min + opts.depth_step * self.depths as f32,
            );
            let mut best: Option<Grasp> = None;
            for a in 0..self.angles {
                for d in 0..self.depths {
                    let mut g = self.at(cloud, i, n.normalize(), a, d);
                    if self.boxes.collides(&g, &local, opts.collision_tolerance) {
                        continue;
                    }
                    if let Some(s) = gpd_score(self.boxes, &g, &local, o) {
                        g.score = s;
                        if best.is_none_or(|b| s > b.score) {
                            best = Some(g);
                        }
                    }
                }
            }
            out.extend(best);
        }
        out
    }

    /// Random collision-free grasps of `cloud`, before refinement.
    pub fn random(&self, cloud: &PointCloud, seed: u64) -> Vec<Grasp> {
        let Some((pool, mut rng)) = self.start(cloud, seed) else {
            return Vec::new();
        };
        let mut out = Vec::new();
        for _ in 0..self.o.samples {
            let i = pool[rng.random_range(0..pool.len())];
            let n = Vec3::from(cloud.normal(i)).normalize();
            // Uniform on the sphere, flipped into the normal's hemisphere.
            let z: f32 = rng.random_range(-1.0..=1.0);
            let phi: f32 = rng.random_range(0.0..std::f32::consts::TAU);
            let s = (1.0 - z * z).max(0.0).sqrt();
            let mut v = Vec3::new(s * phi.cos(), s * phi.sin(), z);
            if v.dot(n) < 0.0 {
                v = -v;
            }
            let a = rng.random_range(0..self.angles);
            let d = rng.random_range(0..self.depths);
            let mut g = self.at(cloud, i, v, a, d);
            g.score = rng.random();
            if !self
                .boxes
                .collides(&g, cloud, self.opts.collision_tolerance)
            {
                out.push(g);
            }
        }
        out
    }
}
