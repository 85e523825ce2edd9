//! A pinhole camera, shared by `clouds` (which renders every view) and the replay frames.

use parry3d::math::Vector as Vec3;
use parry3d::query::Ray;
use rapier3d::glamx::{Mat3, Quat};

/// A pinhole camera; axes x right, y down, z forward (OpenCV).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Camera {
    pub position: Vec3,
    /// Camera-to-world rotation.
    pub rotation: Quat,
    pub width: u32,
    pub height: u32,
    pub fx: f32,
    pub fy: f32,
    pub cx: f32,
    pub cy: f32,
}

impl Camera {
    /// A camera at `position` looking at `target`, world z up.
    pub fn look_at(position: Vec3, target: Vec3, intr: (u32, u32, f32, f32, f32, f32)) -> Camera {
        let f = (target - position).normalize();
        let mut right = f.cross(Vec3::Z);
        if right.length() < 1e-6 {
            right = f.cross(Vec3::Y);
        }
        let right = right.normalize();
        let down = f.cross(right);
        let rotation = Quat::from_mat3(&Mat3::from_cols(right, down, f));
        let (width, height, fx, fy, cx, cy) = intr;
        Camera {
            position,
            rotation,
            width,
            height,
            fx,
            fy,
            cx,
            cy,
        }
    }
    /// The world-frame ray through pixel (u, v)'s centre.
    pub fn ray(&self, u: u32, v: u32) -> Ray {
        let d = Vec3::new(
            (u as f32 + 0.5 - self.cx) / self.fx,
            (v as f32 + 0.5 - self.cy) / self.fy,
            1.0,
        );
        Ray::new(self.position, self.rotation * d.normalize())
    }
}
