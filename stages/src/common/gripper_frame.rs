//! The gripper frame of a candidate: z along the approach, y the closing axis (the
//! convention of `candidates`, shared by `candidates`, `collision` and `simulate`).

use parry3d::math::Vector as Vec3;
use rapier3d::glamx::{Mat3, Quat};

/// The gripper frame for approach `v` and in-plane angle `a` (radians).
pub fn gripper_rotation(v: Vec3, a: f32) -> Quat {
    let z = v.normalize();
    let mut y = z.cross(Vec3::Z);
    if y.length() < 1e-6 {
        y = Vec3::Y;
    } else {
        y = y.normalize();
    }
    let x = y.cross(z);
    let base = Mat3::from_cols(x, y, z);
    Quat::from_mat3(&(base * Mat3::from_rotation_z(a))).normalize()
}
