//! A grasp (a 6-DOF gripper pose with a score) and what the policy checks with the point
//! cloud alone: the gripper's boxes against the points (model-free collision), which object
//! lies between the fingers, and non-maximum suppression.

use graspforge_datasets::gripper::{Gripper, Role};
use graspforge_stages::common::gripper_frame::gripper_rotation;
use parry3d::math::{Pose, Vector as Vec3};
use rapier3d::glamx::Quat;
use serde::Serialize;

use crate::EvalError;
use crate::cloud::PointCloud;

/// A gripper pose in the `candidates` convention: z = V, the approach vector around the
/// outward normal (the gripper moves along −V to grasp), fingers closing along the frame's x,
/// origin at the fingertips D past the grasp point: position = point − D·V.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Grasp {
    /// Index of the cloud point the grasp was made at.
    pub point: u32,
    /// That point (world frame, m).
    pub centre: [f32; 3],
    /// V, unit.
    pub approach: [f32; 3],
    /// In-plane rotation A (rad) and standoff D (m).
    pub angle: f32,
    pub depth: f32,
    pub position: [f32; 3],
    /// Unit quaternion x, y, z, w.
    pub orientation: [f32; 4],
    pub score: f32,
}

impl Grasp {
    /// The grasp at `centre` with approach `v` (normalised here), angle `a` and depth `d`.
    pub fn new(point: u32, centre: [f32; 3], v: [f32; 3], a: f32, d: f32, score: f32) -> Grasp {
        let v = Vec3::from(v).normalize();
        let q = gripper_rotation(v, a);
        let c = Vec3::from(centre);
        Grasp {
            point,
            centre,
            approach: v.into(),
            angle: a,
            depth: d,
            position: (c - v * d).into(),
            orientation: [q.x, q.y, q.z, q.w],
            score,
        }
    }
    pub fn rotation(&self) -> Quat {
        let [x, y, z, w] = self.orientation;
        Quat::from_xyzw(x, y, z, w)
    }
    /// Gripper frame → world.
    pub fn pose(&self) -> Pose {
        Pose::from_parts(Vec3::from(self.position), self.rotation())
    }
}

/// An axis-aligned box of the gripper frame: centre and half extents.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GripperBox {
    pub centre: Vec3,
    pub half: Vec3,
}

impl GripperBox {
    fn contains(&self, local: Vec3) -> bool {
        let d = (local - self.centre).abs();
        d.x <= self.half.x && d.y <= self.half.y && d.z <= self.half.z
    }
}

/// The gripper's boxes as the point-cloud check uses them.
#[derive(Debug, Clone, PartialEq)]
pub struct GripperBoxes {
    pub name: String,
    /// The fingers and the base: a cloud point inside one is a collision.
    pub solid: Vec<GripperBox>,
    /// The space between the open fingers (their inner faces in x, their extent in y and z):
    /// the object there is the one the grasp would lift.
    pub between: GripperBox,
    /// The farthest any box reaches from the gripper origin (a cheap pre-filter).
    pub reach: f32,
}

impl GripperBoxes {
    /// From a gripper TOML (`datasets::gripper`): it needs two finger boxes, one on each side
    /// of x = 0.
    pub fn from_gripper(g: &Gripper) -> Result<Self, EvalError> {
        let v = |a: [f64; 3]| Vec3::new(a[0] as f32, a[1] as f32, a[2] as f32);
        let boxes = |role: Role| -> Vec<GripperBox> {
            g.boxes
                .iter()
                .filter(|b| b.role == role)
                .map(|b| GripperBox {
                    centre: v(b.centre),
                    half: v(b.size) * 0.5,
                })
                .collect()
        };
        let fingers = boxes(Role::Finger);
        let err = |m: &str| EvalError::Gripper {
            gripper: g.name.clone(),
            message: m.to_string(),
        };
        let [a, b] = fingers[..] else {
            return Err(err("the point-cloud check needs exactly two finger boxes"));
        };
        let (left, right) = if a.centre.x > b.centre.x {
            (a, b)
        } else {
            (b, a)
        };
        let (inner_l, inner_r) = (left.centre.x - left.half.x, right.centre.x + right.half.x);
        if inner_l <= inner_r {
            return Err(err("the finger boxes overlap in x: no space between them"));
        }
        let lo = left.centre - left.half;
        let hi = left.centre + left.half;
        let between = GripperBox {
            centre: Vec3::new(
                (inner_l + inner_r) / 2.0,
                (lo.y + hi.y) / 2.0,
                (lo.z + hi.z) / 2.0,
            ),
            half: Vec3::new((inner_l - inner_r) / 2.0, left.half.y, left.half.z),
        };
        let mut solid = fingers.clone();
        solid.extend(boxes(Role::Base));
        let reach = solid
            .iter()
            .map(|b| (b.centre.abs() + b.half).length())
            .fold(0.0, f32::max);
        Ok(GripperBoxes {
            name: g.name.clone(),
            solid,
            between,
            reach,
        })
    }

    /// The cloud's points in the gripper frame of `grasp` that lie within its reach.
    fn local_points<'a>(
        &self,
        grasp: &Grasp,
        cloud: &'a PointCloud,
    ) -> impl Iterator<Item = (usize, Vec3)> + 'a {
        let inv = grasp.pose().inverse();
        let origin = Vec3::from(grasp.position);
        let r2 = self.reach * self.reach;
        (0..cloud.len()).filter_map(move |i| {
            let p = Vec3::from(cloud.point(i));
            ((p - origin).length_squared() <= r2).then(|| (i, inv * p))
        })
    }

    /// Cloud points inside a finger or the base at `grasp`.
    pub fn points_in_gripper(&self, grasp: &Grasp, cloud: &PointCloud) -> usize {
        self.local_points(grasp, cloud)
            .filter(|(_, l)| self.solid.iter().any(|b| b.contains(*l)))
            .count()
    }

    /// Whether more than `tolerance` cloud points lie inside the fingers or the base.
    pub fn collides(&self, grasp: &Grasp, cloud: &PointCloud, tolerance: usize) -> bool {
        self.points_in_gripper(grasp, cloud) > tolerance
    }

    /// The indices of the cloud points between the open fingers at `grasp`.
    pub fn between_fingers(&self, grasp: &Grasp, cloud: &PointCloud) -> Vec<usize> {
        self.local_points(grasp, cloud)
            .filter(|(_, l)| self.between.contains(*l))
            .map(|(i, _)| i)
            .collect()
    }

    /// The object the grasp would lift: the instance with the most cloud points between the
    /// fingers (the table, instance 0, never counts); None when none lies there or the cloud
    /// has no instances.
    pub fn target(&self, grasp: &Grasp, cloud: &PointCloud) -> Option<u32> {
        let ids = cloud.instances.as_ref()?;
        let mut counts: std::collections::BTreeMap<u32, usize> = Default::default();
        for i in self.between_fingers(grasp, cloud) {
            if ids[i] != 0 {
                *counts.entry(ids[i]).or_default() += 1;
            }
        }
        // Most points; ties to the lower instance id (deterministic).
        counts
            .into_iter()
            .max_by(|a, b| a.1.cmp(&b.1).then(b.0.cmp(&a.0)))
            .map(|(id, _)| id)
    }
}

/// The rotation angle (rad) between two grasps, taking a parallel gripper's symmetry into
/// account: turned half a turn about its approach axis it is the same grasp.
pub fn rotation_distance(a: &Grasp, b: &Grasp) -> f32 {
    let rel = a.rotation().inverse() * b.rotation();
    let flipped = rel * Quat::from_rotation_z(std::f32::consts::PI);
    let angle = |q: Quat| 2.0 * q.w.abs().clamp(0.0, 1.0).acos();
    angle(rel).min(angle(flipped))
}

/// Non-maximum suppression: best score first (ties by cloud point, then input order), a grasp
/// is dropped when a kept one is within `translation` (m, between gripper origins) and
/// `rotation` (rad) of it.
pub fn nms(mut grasps: Vec<Grasp>, translation: f32, rotation: f32) -> Vec<Grasp> {
    grasps.sort_by(|a, b| b.score.total_cmp(&a.score).then(a.point.cmp(&b.point)));
    let mut kept: Vec<Grasp> = Vec::new();
    for g in grasps {
        let near = kept.iter().any(|k| {
            (Vec3::from(k.position) - Vec3::from(g.position)).length() < translation
                && rotation_distance(k, &g) < rotation
        });
        if !near {
            kept.push(g);
        }
    }
    kept
}

#[cfg(test)]
mod tests {
    use super::*;

    fn fetch() -> GripperBoxes {
        GripperBoxes::from_gripper(&Gripper::load("fetch").unwrap()).unwrap()
    }

    /// A grasp from above at the origin: V = +z (the gripper comes down along −z).
    fn top_down(score: f32) -> Grasp {
        Grasp::new(0, [0.0, 0.0, 0.0], [0.0, 0.0, 1.0], 0.0, 0.02, score)
    }

    /// A dense cube of points, side `s`, centred at `c`, normals up.
    fn cluster(c: [f32; 3], s: f32, n: usize) -> PointCloud {
        let mut pc = PointCloud::default();
        for i in 0..n {
            for j in 0..n {
                for k in 0..n {
                    let t = |x: usize| (x as f32 / (n - 1) as f32 - 0.5) * s;
                    pc.points.extend([c[0] + t(i), c[1] + t(j), c[2] + t(k)]);
                    pc.normals.extend([0.0, 0.0, 1.0]);
                }
            }
        }
        pc
    }

    #[test]
    fn the_between_box_spans_the_fetch_fingers_inner_gap() {
        let g = fetch();
        assert!(
            (g.between.half.x * 2.0 - 0.0783).abs() < 1e-5,
            "{:?}",
            g.between
        );
        assert_eq!(g.solid.len(), 3);
    }

    #[test]
    fn a_finger_in_a_dense_cluster_collides_and_free_space_does_not() {
        let g = fetch();
        let grasp = top_down(1.0);
        // Where the left finger is: the grasp frame at the origin with A = 0; find the
        // finger's world centre and pack points around it.
        let finger = g.solid[0].centre;
        let at = grasp.pose() * finger;
        let dense = cluster(at.into(), 0.01, 6);
        assert!(g.points_in_gripper(&grasp, &dense) > 100);
        assert!(g.collides(&grasp, &dense, 0));
        // The same cluster half a metre away is free space for this grasp.
        let far = cluster([0.5, 0.5, 0.0], 0.01, 6);
        assert_eq!(g.points_in_gripper(&grasp, &far), 0);
        assert!(!g.collides(&grasp, &far, 0));
        // A small object between the fingers is the target and collides with nothing.
        let mut obj = cluster([0.0, 0.0, -0.01], 0.02, 5);
        obj.instances = Some(vec![7; obj.len()]);
        assert!(!g.collides(&grasp, &obj, 0));
        assert_eq!(g.target(&grasp, &obj), Some(7));
        assert_eq!(
            g.target(&grasp, &{
                let mut f = far.clone();
                f.instances = Some(vec![7; f.len()]);
                f
            }),
            None
        );
    }

    #[test]
    fn nms_keeps_the_higher_scoring_of_two_near_duplicates() {
        let a = top_down(0.6);
        let b = Grasp::new(1, [0.004, 0.0, 0.0], [0.0, 0.0, 1.0], 0.05, 0.02, 0.9);
        let far = Grasp::new(2, [0.3, 0.0, 0.0], [0.0, 0.0, 1.0], 0.0, 0.02, 0.7);
        let kept = nms(vec![a, b, far], 0.02, 30f32.to_radians());
        assert_eq!(kept.len(), 2);
        assert_eq!(
            kept[0].point, 1,
            "the 0.9 duplicate is kept, the 0.6 one dropped"
        );
        assert_eq!(kept[1].point, 2);
        // Rotated by more than the threshold, the near one is a different grasp.
        let turned = Grasp::new(1, [0.004, 0.0, 0.0], [0.0, 0.0, 1.0], 1.2, 0.02, 0.5);
        assert_eq!(nms(vec![a, turned], 0.02, 30f32.to_radians()).len(), 2);
        // Half a turn about the approach is the same parallel-jaw grasp.
        let flipped = Grasp::new(
            1,
            [0.0, 0.0, 0.0],
            [0.0, 0.0, 1.0],
            std::f32::consts::PI,
            0.02,
            0.5,
        );
        assert!(rotation_distance(&a, &flipped) < 1e-3);
    }
}
