//! A bounding-volume hierarchy over one mesh's triangles, and rays traced through it in
//! packets. `SceneGeometry` (geometry.rs) keeps one per placed instance and traces each 4×4
//! tile of a camera's pixels as one packet: the 16 rays visit a node together, so its bounds
//! are loaded once for all of them and the slab and triangle tests run lane by lane, which
//! the compiler turns into SIMD.
//!
//! The triangle test is parry's (`local_ray_intersection_with_triangle`), operation for
//! operation, so a ray's time of impact is the one parry's `TriMesh` ray cast gives, to the
//! bit: the hierarchy changes which triangles are tested, never what a test returns.
//!
//! The build is binned SAH (16 bins on each axis, leaves of at most 4 triangles where a split
//! pays, 16 where none does) and deterministic: the same mesh gives the same tree.

use parry3d::math::Vector as Vec3;
use parry3d::shape::TriMesh;

use super::bounds::Bounds;

/// Rays traced together by `SceneGeometry::render_into`: a tile of `TILE` × `TILE` pixels.
pub const TILE: usize = 4;
pub const PACKET: usize = TILE * TILE;
/// Leaves this small or smaller are not split.
const LEAF_MIN: usize = 4;
/// Leaves larger than this are split even where the SAH says a leaf is cheaper.
const LEAF_MAX: usize = 16;
const BINS: usize = 16;
/// A box's exit distance is widened by this factor, so rounding in the slab test never culls
/// a ray that grazes a triangle lying on the box's face (Ize, "Robust BVH ray traversal").
const ROBUST: f32 = 1.0 + 2.0 * 3.0 * f32::EPSILON;
/// No lane hit: the value `trace` leaves in `hit`.
pub const NO_HIT: u32 = u32::MAX;

#[derive(Debug, Clone, Copy)]
struct Node {
    min: [f32; 3],
    /// A leaf's first triangle, or an inner node's left child (its right child is next).
    first: u32,
    max: [f32; 3],
    /// A leaf's triangle count; 0 for an inner node.
    count: u32,
}

/// A node no ray enters (the root of an empty mesh, or a child before it is built).
const EMPTY_NODE: Node = Node {
    min: [f32::INFINITY; 3],
    first: 0,
    max: [f32::NEG_INFINITY; 3],
    count: 0,
};

/// One triangle, with what parry's test computes from its corners before it looks at a ray.
#[derive(Debug, Clone, Copy)]
struct Tri {
    a: Vec3,
    ab: Vec3,
    ac: Vec3,
    /// ab × ac, not normalised.
    n: Vec3,
}

/// The hierarchy over one mesh, in the mesh's own frame.
#[derive(Debug, Clone)]
pub struct MeshBvh {
    nodes: Vec<Node>,
    /// In leaf order.
    tris: Vec<Tri>,
}

/// Rays in structure-of-arrays form (one array per coordinate), in a mesh's frame.
#[derive(Debug, Clone, Copy)]
pub struct Rays<const N: usize> {
    pub origin: [[f32; N]; 3],
    pub dir: [[f32; N]; 3],
}

impl MeshBvh {
    pub fn new(mesh: &TriMesh) -> MeshBvh {
        let vs = mesh.vertices();
        let corners: Vec<[Vec3; 3]> = mesh
            .indices()
            .iter()
            .map(|t| t.map(|i| vs[i as usize]))
            .collect();
        Self::from_triangles(&corners)
    }

    /// The hierarchy over `corners` (each triangle's a, b, c, in the order parry reads them).
    pub fn from_triangles(corners: &[[Vec3; 3]]) -> MeshBvh {
        let n = corners.len();
        let boxes: Vec<Bounds> = corners
            .iter()
            .map(|c| Bounds {
                min: [
                    c[0].x.min(c[1].x).min(c[2].x),
                    c[0].y.min(c[1].y).min(c[2].y),
                    c[0].z.min(c[1].z).min(c[2].z),
                ],
                max: [
                    c[0].x.max(c[1].x).max(c[2].x),
                    c[0].y.max(c[1].y).max(c[2].y),
                    c[0].z.max(c[1].z).max(c[2].z),
                ],
            })
            .collect();
        let centre: Vec<[f32; 3]> = boxes
            .iter()
            .map(|b| std::array::from_fn(|a| 0.5 * (b.min[a] + b.max[a])))
            .collect();
        let mut ids: Vec<u32> = (0..n as u32).collect();
        let mut nodes = vec![EMPTY_NODE];
        if n > 0 {
            let mut todo = vec![(0usize, 0usize, n)];
            while let Some((ni, s, e)) = todo.pop() {
                let mut b = Bounds::EMPTY;
                let mut cb = Bounds::EMPTY;
                for &i in &ids[s..e] {
                    b.grow(&boxes[i as usize]);
                    let c = centre[i as usize];
                    cb.grow(&Bounds::point(c));
                }
                nodes[ni].min = b.min;
                nodes[ni].max = b.max;
                let count = e - s;
                let mid = if count <= LEAF_MIN {
                    None
                } else {
                    split(&mut ids[s..e], &boxes, &centre, &b, &cb).map(|m| s + m)
                };
                match mid {
                    Some(mid) => {
                        let left = nodes.len();
                        nodes[ni].first = left as u32;
                        nodes[ni].count = 0;
                        nodes.push(EMPTY_NODE);
                        nodes.push(EMPTY_NODE);
                        todo.push((left + 1, mid, e));
                        todo.push((left, s, mid));
                    }
                    None => {
                        nodes[ni].first = s as u32;
                        nodes[ni].count = count as u32;
                    }
                }
            }
        }
        let tris = ids
            .iter()
            .map(|&i| {
                let [a, b, c] = corners[i as usize];
                let (ab, ac) = (b - a, c - a);
                Tri {
                    a,
                    ab,
                    ac,
                    n: ab.cross(ac),
                }
            })
            .collect();
        MeshBvh { nodes, tris }
    }

    pub fn triangles(&self) -> usize {
        self.tris.len()
    }

    /// The nearest hit of each lane strictly closer than its `tmax`: for each lane that hits,
    /// `tmax` becomes the time of impact and `hit` the triangle (an index for `normal`).
    /// Lanes with `tmax` = -∞ take no part. Returns whether any lane hit. `stack` is scratch
    /// space, reused across calls.
    #[inline(always)]
    pub fn trace<const N: usize>(
        &self,
        rays: &Rays<N>,
        tmax: &mut [f32; N],
        hit: &mut [u32; N],
        stack: &mut Vec<(u32, f32)>,
    ) -> bool {
        if self.tris.is_empty() {
            return false;
        }
        let o = &rays.origin;
        let inv = inverse(&rays.dir);
        let mut found = false;
        stack.clear();
        let (root_hit, _) = slab(&self.nodes[0], o, &inv, tmax);
        if !root_hit {
            return false;
        }
        let mut node = 0usize;
        loop {
            let nd = self.nodes[node];
            let mut next = None;
            if nd.count > 0 {
                let (s, e) = (nd.first as usize, (nd.first + nd.count) as usize);
                for (k, t) in self.tris[s..e].iter().enumerate() {
                    found |= intersect(t, (s + k) as u32, rays, tmax, hit);
                }
            } else {
                let (l, r) = (nd.first as usize, nd.first as usize + 1);
                let (hl, nl) = slab(&self.nodes[l], o, &inv, tmax);
                let (hr, nr) = slab(&self.nodes[r], o, &inv, tmax);
                next = match (hl, hr) {
                    (true, true) => {
                        let (near, far, tfar) = if nl <= nr { (l, r, nr) } else { (r, l, nl) };
                        stack.push((far as u32, tfar));
                        Some(near)
                    }
                    (true, false) => Some(l),
                    (false, true) => Some(r),
                    (false, false) => None,
                };
            }
            node = match next {
                Some(n) => n,
                None => {
                    // A pushed node whose nearest entry is past every lane's current hit holds
                    // nothing nearer.
                    let reach = tmax.iter().fold(f32::NEG_INFINITY, |m, &t| m.max(t));
                    loop {
                        match stack.pop() {
                            Some((n, t)) if t < reach => break n as usize,
                            Some(_) => continue,
                            None => return found,
                        }
                    }
                }
            };
        }
    }

    /// The unit normal of triangle `tri` (from `trace`) facing where parry's does: along
    /// ab × ac when `origin` is on its positive side, against it otherwise.
    pub fn normal(&self, tri: u32, origin: Vec3) -> Vec3 {
        let t = &self.tris[tri as usize];
        let n = t.n.normalize();
        if (origin - t.a).dot(t.n) < 0.0 { -n } else { n }
    }
}

/// Partition `ids` (one node's triangles) at the cheapest binned-SAH plane, and return the
/// size of the left part; `None` makes the node a leaf.
fn split(
    ids: &mut [u32],
    boxes: &[Bounds],
    centre: &[[f32; 3]],
    node: &Bounds,
    cb: &Bounds,
) -> Option<usize> {
    let count = ids.len();
    // (cost, axis, first bin of the right side)
    let mut best: Option<(f32, usize, usize)> = None;
    for axis in 0..3 {
        let extent = cb.max[axis] - cb.min[axis];
        if extent <= 0.0 || !extent.is_finite() {
            continue;
        }
        let scale = BINS as f32 / extent;
        let mut bin_n = [0usize; BINS];
        let mut bin_b = [Bounds::EMPTY; BINS];
        for &i in ids.iter() {
            let b = bin_of(centre[i as usize][axis], cb.min[axis], scale);
            bin_n[b] += 1;
            bin_b[b].grow(&boxes[i as usize]);
        }
        let mut right_cost = [0.0f32; BINS];
        let (mut acc, mut acc_n) = (Bounds::EMPTY, 0usize);
        for k in (1..BINS).rev() {
            acc.grow(&bin_b[k]);
            acc_n += bin_n[k];
            right_cost[k] = acc_n as f32 * acc.half_area();
        }
        let (mut acc, mut acc_n) = (Bounds::EMPTY, 0usize);
        for k in 1..BINS {
            acc.grow(&bin_b[k - 1]);
            acc_n += bin_n[k - 1];
            if acc_n == 0 || acc_n == count {
                continue;
            }
            let cost = acc_n as f32 * acc.half_area() + right_cost[k];
            if best.is_none_or(|(c, _, _)| cost < c) {
                best = Some((cost, axis, k));
            }
        }
    }
    let leaf_cost = count as f32 * node.half_area();
    match best {
        // A traversal step costs about one triangle test, over the node's whole area.
        Some((cost, axis, k)) if cost + node.half_area() < leaf_cost || count > LEAF_MAX => {
            let scale = BINS as f32 / (cb.max[axis] - cb.min[axis]);
            let mut m = 0;
            for j in 0..count {
                if bin_of(centre[ids[j] as usize][axis], cb.min[axis], scale) < k {
                    ids.swap(j, m);
                    m += 1;
                }
            }
            Some(m)
        }
        Some(_) => None,
        // Every centre in one point: split the list in half if it is too long for a leaf.
        None if count > LEAF_MAX => Some(count / 2),
        None => None,
    }
}

fn bin_of(c: f32, min: f32, scale: f32) -> usize {
    (((c - min) * scale) as usize).min(BINS - 1)
}

/// Which lanes enter `n` before their current hit, and the nearest entry among them.
#[inline(always)]
fn slab<const N: usize>(
    n: &Node,
    o: &[[f32; N]; 3],
    inv: &[[f32; N]; 3],
    tmax: &[f32; N],
) -> (bool, f32) {
    let entry = entries(&n.min, &n.max, o, inv, tmax);
    let near = entry
        .iter()
        .fold(f32::INFINITY, |m, &t| if t < m { t } else { m });
    (near < f32::INFINITY, near)
}

/// Each lane's entry distance into the box `[min, max]`, or +∞ where it misses the box or
/// enters it only at or past its `tmax`. `inv` is 1 / the direction, lane by lane.
#[inline(always)]
pub fn entries<const N: usize>(
    min: &[f32; 3],
    max: &[f32; 3],
    o: &[[f32; N]; 3],
    inv: &[[f32; N]; 3],
    tmax: &[f32; N],
) -> [f32; N] {
    // Plain compares rather than f32::min/max, whose NaN rules cost a blend per call and
    // keep the loop from becoming minps/maxps; `inverse` keeps every product finite.
    #[inline(always)]
    fn lt(a: f32, b: f32) -> f32 {
        if a < b { a } else { b }
    }
    #[inline(always)]
    fn gt(a: f32, b: f32) -> f32 {
        if a > b { a } else { b }
    }
    let mut entry = [f32::INFINITY; N];
    for i in 0..N {
        let x0 = (min[0] - o[0][i]) * inv[0][i];
        let x1 = (max[0] - o[0][i]) * inv[0][i];
        let y0 = (min[1] - o[1][i]) * inv[1][i];
        let y1 = (max[1] - o[1][i]) * inv[1][i];
        let z0 = (min[2] - o[2][i]) * inv[2][i];
        let z1 = (max[2] - o[2][i]) * inv[2][i];
        let lo = gt(gt(gt(lt(x0, x1), lt(y0, y1)), lt(z0, z1)), 0.0);
        let hi = lt(lt(gt(x0, x1), gt(y0, y1)), gt(z0, z1)) * ROBUST;
        entry[i] = if lo <= hi && lo < tmax[i] {
            lo
        } else {
            f32::INFINITY
        };
    }
    entry
}

/// 1 / each lane's direction, with components nearer 0 than `TINY` taken as ±`TINY`, so
/// the inverse is finite: an infinite one makes 0 × ∞ = NaN in the slab test for a ray that
/// lies in a box's face, and NaN would cull a ray that touches the box.
#[inline(always)]
pub fn inverse<const N: usize>(dir: &[[f32; N]; 3]) -> [[f32; N]; 3] {
    const TINY: f32 = 1e-20;
    std::array::from_fn(|a| {
        std::array::from_fn(|i| {
            let d = dir[a][i];
            1.0 / if d.abs() < TINY { TINY.copysign(d) } else { d }
        })
    })
}

/// parry's ray-triangle test for every lane; a lane takes the hit when it is nearer than its
/// `tmax`. The arithmetic is `local_ray_intersection_with_triangle`'s, in the same order.
#[inline(always)]
fn intersect<const N: usize>(
    t: &Tri,
    id: u32,
    rays: &Rays<N>,
    tmax: &mut [f32; N],
    hit: &mut [u32; N],
) -> bool {
    let mut any = false;
    let [ox, oy, oz] = &rays.origin;
    let [dx, dy, dz] = &rays.dir;
    for i in 0..N {
        // d = n · dir
        let d = (t.n.x * dx[i]) + (t.n.y * dy[i]) + (t.n.z * dz[i]);
        // ap = origin - a; tt = ap · n
        let (apx, apy, apz) = (ox[i] - t.a.x, oy[i] - t.a.y, oz[i] - t.a.z);
        let tt = (apx * t.n.x) + (apy * t.n.y) + (apz * t.n.z);
        let facing = !((tt < 0.0 && d < 0.0) || (tt > 0.0 && d > 0.0));
        let da = d.abs();
        // e = -(dir × ap)
        let ex = -(dy[i] * apz - apy * dz[i]);
        let ey = -(dz[i] * apx - apz * dx[i]);
        let ez = -(dx[i] * apy - apx * dy[i]);
        let ac_e = (t.ac.x * ex) + (t.ac.y * ey) + (t.ac.z * ez);
        let ab_e = (t.ab.x * ex) + (t.ab.y * ey) + (t.ab.z * ez);
        let behind = tt < 0.0;
        let v = if behind { -ac_e } else { ac_e };
        let w = if behind { ab_e } else { -ab_e };
        let inside = !(v < 0.0 || v > da) && !(w < 0.0 || v + w > da);
        let toi = (if behind { -tt } else { tt }) * (1.0 / da);
        let take = d != 0.0 && facing && inside && toi < tmax[i];
        tmax[i] = if take { toi } else { tmax[i] };
        hit[i] = if take { id } else { hit[i] };
        any |= take;
    }
    any
}

#[cfg(test)]
mod tests {
    use super::*;
    use parry3d::math::Pose;
    use parry3d::query::{Ray, RayCast};
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    /// A bumpy closed mesh with many small triangles: a sphere with a ridged radius.
    fn blob(rings: usize, segs: usize) -> TriMesh {
        let mut v = Vec::new();
        for r in 0..=rings {
            let th = std::f32::consts::PI * r as f32 / rings as f32;
            for s in 0..segs {
                let ph = 2.0 * std::f32::consts::PI * s as f32 / segs as f32;
                let rad = 0.05 * (1.0 + 0.2 * (5.0 * ph).sin() * th.sin());
                v.push(Vec3::new(
                    rad * th.sin() * ph.cos(),
                    rad * th.sin() * ph.sin(),
                    rad * th.cos(),
                ));
            }
        }
        let mut idx = Vec::new();
        for r in 0..rings {
            for s in 0..segs {
                let (a, b) = ((r * segs + s) as u32, (r * segs + (s + 1) % segs) as u32);
                let (c, d) = (a + segs as u32, b + segs as u32);
                idx.push([a, c, b]);
                idx.push([b, c, d]);
            }
        }
        TriMesh::new(v, idx).unwrap()
    }

    /// Every ray's time of impact is parry's, to the bit, in packets of 16 and alone, from
    /// outside, from inside, and along rays that miss.
    #[test]
    fn matches_parry_to_the_bit() {
        let mesh = blob(40, 64);
        let bvh = MeshBvh::new(&mesh);
        assert_eq!(bvh.triangles(), mesh.indices().len());
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let mut stack = Vec::new();
        let (mut hits, mut checked, mut other_normal) = (0, 0, 0);
        for _ in 0..400 {
            let rays: [Ray; PACKET] = std::array::from_fn(|_| {
                let o = if rng.random_bool(0.2) {
                    Vec3::new(
                        rng.random_range(-0.02..0.02),
                        rng.random_range(-0.02..0.02),
                        0.0,
                    )
                } else {
                    Vec3::new(
                        rng.random_range(-0.3..0.3),
                        rng.random_range(-0.3..0.3),
                        rng.random_range(-0.3..0.3),
                    )
                };
                let target = Vec3::new(
                    rng.random_range(-0.07..0.07),
                    rng.random_range(-0.07..0.07),
                    rng.random_range(-0.07..0.07),
                );
                Ray::new(o, (target - o).normalize())
            });
            let packed = Rays {
                origin: std::array::from_fn(|a| std::array::from_fn(|i| rays[i].origin[a])),
                dir: std::array::from_fn(|a| std::array::from_fn(|i| rays[i].dir[a])),
            };
            let mut tmax = [100.0f32; PACKET];
            let mut hit = [NO_HIT; PACKET];
            bvh.trace(&packed, &mut tmax, &mut hit, &mut stack);
            for (i, ray) in rays.iter().enumerate() {
                let want = mesh.cast_ray_and_get_normal(&Pose::identity(), ray, 100.0, true);
                let one = Rays::<1> {
                    origin: [[ray.origin.x], [ray.origin.y], [ray.origin.z]],
                    dir: [[ray.dir.x], [ray.dir.y], [ray.dir.z]],
                };
                let (mut t1, mut h1) = ([100.0f32], [NO_HIT]);
                bvh.trace(&one, &mut t1, &mut h1, &mut stack);
                checked += 1;
                match want {
                    Some(w) if w.time_of_impact < 100.0 => {
                        hits += 1;
                        assert!(
                            hit[i] != NO_HIT,
                            "ray {i} missed: parry hit at {}",
                            w.time_of_impact
                        );
                        assert_eq!(tmax[i].to_bits(), w.time_of_impact.to_bits(), "ray {i}");
                        assert_eq!(t1[0].to_bits(), tmax[i].to_bits(), "ray {i} alone");
                        // The same triangle gives parry's normal exactly; a ray through an
                        // edge may take the neighbour at the same distance.
                        let n = bvh.normal(hit[i], ray.origin);
                        if n != w.normal {
                            other_normal += 1;
                            assert!(
                                n.dot(w.normal) > 0.5,
                                "ray {i}: normal {n} against {}",
                                w.normal
                            );
                        }
                    }
                    _ => {
                        assert_eq!(
                            hit[i], NO_HIT,
                            "ray {i} hit at {} where parry missed",
                            tmax[i]
                        );
                        assert_eq!(h1[0], NO_HIT);
                    }
                }
            }
        }
        assert!(
            hits > checked / 4 && hits < checked,
            "{hits} of {checked} rays hit"
        );
        assert!(
            other_normal * 1000 <= hits,
            "{other_normal} of {hits} normals differ"
        );
    }

    /// A lane whose `tmax` is nearer than the mesh keeps it; a lane at -∞ takes no part. The
    /// ray runs along -z through the blob's pole, in the faces of boxes whose x or y extent
    /// starts at 0 (an infinite inverse direction there once culled it).
    #[test]
    fn lanes_keep_nearer_hits_and_idle_lanes_stay_idle() {
        let mesh = blob(12, 16);
        let bvh = MeshBvh::new(&mesh);
        let ray = Ray::new(Vec3::new(0.0, 0.0, 1.0), -Vec3::Z);
        let packed = Rays::<2> {
            origin: [[0.0; 2], [0.0; 2], [1.0; 2]],
            dir: [[0.0; 2], [0.0; 2], [-1.0; 2]],
        };
        let want = mesh
            .cast_ray_and_get_normal(&Pose::identity(), &ray, 10.0, true)
            .unwrap()
            .time_of_impact;
        let mut tmax = [0.5, f32::NEG_INFINITY];
        let mut hit = [NO_HIT; 2];
        assert!(!bvh.trace(&packed, &mut tmax, &mut hit, &mut Vec::new()));
        assert!(want > 0.9 && tmax[0] == 0.5 && hit == [NO_HIT; 2]);
        let mut tmax = [10.0, f32::NEG_INFINITY];
        assert!(bvh.trace(&packed, &mut tmax, &mut hit, &mut Vec::new()));
        assert_eq!((tmax[0], hit[1]), (want, NO_HIT));
    }

    /// Triangles that all share one centre (200 copies of one) still build a tree of small
    /// leaves, and a ray through them hits.
    #[test]
    fn degenerate_centres_build() {
        let n = 200;
        let tri = [
            Vec3::new(-0.1, -0.1, 0.0),
            Vec3::new(0.1, -0.1, 0.0),
            Vec3::new(0.0, 0.1, 0.0),
        ];
        let corners = vec![tri; n];
        let bvh = MeshBvh::from_triangles(&corners);
        assert_eq!(bvh.triangles(), n);
        assert!(bvh.nodes.iter().all(|nd| nd.count as usize <= LEAF_MAX));
        let one = Rays::<1> {
            origin: [[0.01], [0.0], [1.0]],
            dir: [[0.0], [0.0], [-1.0]],
        };
        let (mut t, mut h) = ([10.0f32], [NO_HIT]);
        assert!(bvh.trace(&one, &mut t, &mut h, &mut Vec::new()));
        assert_eq!(t[0], 1.0);
    }
}
