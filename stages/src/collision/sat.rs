//! The separating-axis test the collision check and the occupancy grid are built on.

use parry3d::math::Vector as Vec3;

/// Exact triangle vs axis-aligned box (centred at the origin, half extents `h`) overlap by
/// the separating axis theorem: the box's 3 face normals, the triangle's normal and the 9 edge
/// cross products (Akenine-Möller's test).
pub fn triangle_meets_box(v0: Vec3, v1: Vec3, v2: Vec3, h: Vec3) -> bool {
    for k in 0..3 {
        let (lo, hi) = (v0[k].min(v1[k]).min(v2[k]), v0[k].max(v1[k]).max(v2[k]));
        if lo > h[k] || hi < -h[k] {
            return false;
        }
    }
    let (e0, e1, e2) = (v1 - v0, v2 - v1, v0 - v2);
    let n = e0.cross(e1);
    let radius = |a: Vec3| h.x * a.x.abs() + h.y * a.y.abs() + h.z * a.z.abs();
    if n.dot(v0).abs() > radius(n) {
        return false;
    }
    for e in [e0, e1, e2] {
        for u in [Vec3::X, Vec3::Y, Vec3::Z] {
            let a = u.cross(e);
            let (p0, p1, p2) = (a.dot(v0), a.dot(v1), a.dot(v2));
            let r = radius(a);
            if p0.min(p1).min(p2) > r || p0.max(p1).max(p2) < -r {
                return false;
            }
        }
    }
    true
}
