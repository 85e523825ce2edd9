//! Fast point containment for a closed triangle mesh: a regular grid over the mesh's bounding
//! box, built once per mesh, that answers "is this point inside?" without a ray cast.
//!
//! Each cell stores (a) whether its reference point (the cell centre, nudged by a fixed
//! irrational fraction of a cell so that it does not lie on the grid's planes or on a mesh's
//! diagonal edges) is inside, found from one vertical column ray per (x, y) column that
//! collects every crossing, and (b) the triangles that meet the cell (exact triangle-vs-box
//! test against the cell, inflated by a small margin). A query in a cell that no triangle
//! meets takes the cell's state. A query in a surface cell counts the crossings of the segment
//! from the cell's reference point to the query point with the cell's own triangles: the
//! segment lies inside the (convex) cell, so only those triangles can cross it.
//!
//! The answer is exact up to floating-point ties: a column ray or a segment through a mesh
//! edge or vertex exactly. The nudge makes those ties measure-zero for the cell grid; the
//! tests check agreement with ray-parity containment on many random points.
//!
//! Parity means nothing for a mesh that is not closed (a ray through a hole crosses the
//! surface an odd number of times outside it). For such a mesh every cell takes its state from
//! the mesh's voxel fill on this grid (`graspforge_datasets::fill`, sealed as `objects` seals
//! it), surface cells counting as inside: containment is then exact to a cell.

use parry3d::bounding_volume::Aabb;
use parry3d::math::Vector as Vec3;
use parry3d::shape::TriMesh;

use graspforge_datasets::fill::{Fill, Grid};
use graspforge_datasets::process::{FILL_SEALS, edge_counts};

use super::sat::triangle_meets_box;

/// Watertight: no boundary and no non-manifold edge (as `objects` decides it).
fn is_closed(mesh: &TriMesh) -> bool {
    edge_counts(mesh.indices()) == (0, 0)
}

/// Nudge of the reference point inside its cell, in cells (irrational, small).
const NUDGE: [f32; 3] = [0.061_803_4, 0.041_421_4, 0.023_606_8];

pub struct Occupancy {
    min: Vec3,
    cell: Vec3,
    inv_cell: Vec3,
    n: [usize; 3],
    /// Two bits per cell, 32 cells a word: bit 2·(c mod 32) says the reference point is
    /// inside, the bit above it that triangles meet the cell. A query in a cell without
    /// triangles (most queries) reads this array alone, which is a sixteenth of `start`'s
    /// size and so stays in cache.
    bits: Vec<u64>,
    /// The mesh is closed: containment is by parity, exact up to floating-point ties (not
    /// from a voxel fill, exact to a cell).
    closed: bool,
    /// CSR of the triangles meeting each cell: `tris[start[c]..start[c + 1]]`.
    start: Vec<u32>,
    tris: Vec<u32>,
}

impl Occupancy {
    /// Build with cells of about `cell_size` (m), at most `max_per_axis` cells per axis.
    pub fn new(mesh: &TriMesh, cell_size: f32, max_per_axis: usize) -> Self {
        let aabb = mesh.local_aabb();
        let pad = (aabb.maxs - aabb.mins).max_element() * 1e-3 + 1e-6;
        let (min, max) = (aabb.mins - Vec3::splat(pad), aabb.maxs + Vec3::splat(pad));
        let ext = max - min;
        let per = |e: f32| ((e / cell_size.max(1e-6)).ceil() as usize).clamp(1, max_per_axis);
        let n = [per(ext.x), per(ext.y), per(ext.z)];
        let cell = Vec3::new(
            ext.x / n[0] as f32,
            ext.y / n[1] as f32,
            ext.z / n[2] as f32,
        );
        let mut occ = Occupancy {
            min,
            cell,
            inv_cell: Vec3::ONE / cell,
            n,
            bits: vec![0; (n[0] * n[1] * n[2]).div_ceil(32)],
            closed: is_closed(mesh),
            start: Vec::new(),
            tris: Vec::new(),
        };
        if occ.closed {
            occ.fill_states(mesh);
            occ.fill_triangles(mesh);
        } else {
            occ.fill_from_voxels(mesh);
        }
        occ
    }

    /// Cell states from the sealed voxel fill, no triangle lists (every query takes its cell's
    /// state). A fill that leaks at every seal leaves only the surface cells inside.
    fn fill_from_voxels(&mut self, mesh: &TriMesh) {
        let grid = Grid {
            min: self.min,
            cell: self.cell,
            n: self.n,
        };
        let (v, t) = (mesh.vertices(), mesh.indices());
        let last = FILL_SEALS[FILL_SEALS.len() - 1];
        let fill =
            Fill::sealed(v, t, grid, &FILL_SEALS).unwrap_or_else(|| Fill::new(v, t, grid, last));
        for k in 0..self.n[2] {
            for j in 0..self.n[1] {
                for i in 0..self.n[0] {
                    if fill.solid(i, j, k) {
                        let c = self.index(i, j, k);
                        self.set_inside(c);
                    }
                }
            }
        }
        self.start = vec![0; self.n[0] * self.n[1] * self.n[2] + 1];
    }

    fn set_inside(&mut self, c: usize) {
        self.bits[c / 32] |= 1 << (2 * (c % 32));
    }

    fn index(&self, i: usize, j: usize, k: usize) -> usize {
        (k * self.n[1] + j) * self.n[0] + i
    }

    fn reference(&self, i: usize, j: usize, k: usize) -> Vec3 {
        self.min
            + Vec3::new(
                (i as f32 + 0.5 + NUDGE[0]) * self.cell.x,
                (j as f32 + 0.5 + NUDGE[1]) * self.cell.y,
                (k as f32 + 0.5 + NUDGE[2]) * self.cell.z,
            )
    }

    /// One +z column ray per (x, y) through the reference points, all crossings collected.
    fn fill_states(&mut self, mesh: &TriMesh) {
        let mut zs: Vec<f32> = Vec::new();
        for j in 0..self.n[1] {
            for i in 0..self.n[0] {
                let p = self.reference(i, j, 0);
                zs.clear();
                for leaf in mesh.bvh().leaves(|node| {
                    let (lo, hi) = (node.mins(), node.maxs());
                    p.x >= lo.x && p.x <= hi.x && p.y >= lo.y && p.y <= hi.y
                }) {
                    let t = mesh.triangle(leaf);
                    if let Some(z) = column_crossing(t.a, t.b, t.c, p.x, p.y) {
                        zs.push(z);
                    }
                }
                zs.sort_by(f32::total_cmp);
                let mut below = 0;
                for k in 0..self.n[2] {
                    let z = self.reference(i, j, k).z;
                    while below < zs.len() && zs[below] < z {
                        below += 1;
                    }
                    if below % 2 == 1 {
                        let c = self.index(i, j, k);
                        self.set_inside(c);
                    }
                }
            }
        }
    }

    fn fill_triangles(&mut self, mesh: &TriMesh) {
        let cells = self.n[0] * self.n[1] * self.n[2];
        let half = self.cell * 0.5 * 1.001;
        let mut pairs: Vec<(u32, u32)> = Vec::new();
        for (ti, t) in mesh.triangles().enumerate() {
            let lo = t.a.min(t.b).min(t.c);
            let hi = t.a.max(t.b).max(t.c);
            let (a, b) = (self.cell_of(lo), self.cell_of(hi));
            for k in a[2]..=b[2] {
                for j in a[1]..=b[1] {
                    for i in a[0]..=b[0] {
                        let c = self.min
                            + Vec3::new(
                                (i as f32 + 0.5) * self.cell.x,
                                (j as f32 + 0.5) * self.cell.y,
                                (k as f32 + 0.5) * self.cell.z,
                            );
                        if triangle_meets_box(t.a - c, t.b - c, t.c - c, half) {
                            pairs.push((self.index(i, j, k) as u32, ti as u32));
                        }
                    }
                }
            }
        }
        let mut start = vec![0u32; cells + 1];
        for &(c, _) in &pairs {
            start[c as usize + 1] += 1;
            self.bits[c as usize / 32] |= 2 << (2 * (c as usize % 32));
        }
        for c in 0..cells {
            start[c + 1] += start[c];
        }
        let mut fill = start.clone();
        let mut tris = vec![0u32; pairs.len()];
        for &(c, t) in &pairs {
            tris[fill[c as usize] as usize] = t;
            fill[c as usize] += 1;
        }
        self.start = start;
        self.tris = tris;
    }

    fn cell_of(&self, p: Vec3) -> [usize; 3] {
        let q = (p - self.min) * self.inv_cell;
        [
            (q.x.max(0.0) as usize).min(self.n[0] - 1),
            (q.y.max(0.0) as usize).min(self.n[1] - 1),
            (q.z.max(0.0) as usize).min(self.n[2] - 1),
        ]
    }

    /// Whether containment is exact (the mesh is closed) rather than from a voxel fill.
    pub fn is_exact(&self) -> bool {
        self.closed
    }

    /// A cell's size along each axis, m.
    pub fn cell_size(&self) -> Vec3 {
        self.cell
    }

    /// The grid's box (the mesh's, slightly padded).
    pub fn bounds(&self) -> Aabb {
        Aabb::new(
            self.min,
            self.min
                + Vec3::new(
                    self.cell.x * self.n[0] as f32,
                    self.cell.y * self.n[1] as f32,
                    self.cell.z * self.n[2] as f32,
                ),
        )
    }

    /// Whether `p` (in the mesh's frame) is inside the `mesh` this grid was built for. Inlined
    /// into the overlap's sample loop: most samples end at the grid's bounds or their cell's
    /// two bits, and a call per sample cost as much as the lookup.
    #[inline(always)]
    pub fn contains(&self, mesh: &TriMesh, p: Vec3) -> bool {
        let q = (p - self.min) * self.inv_cell;
        if q.x < 0.0
            || q.y < 0.0
            || q.z < 0.0
            || q.x >= self.n[0] as f32
            || q.y >= self.n[1] as f32
            || q.z >= self.n[2] as f32
        {
            return false;
        }
        let (i, j, k) = (q.x as usize, q.y as usize, q.z as usize);
        let c = self.index(i, j, k);
        let cell = self.bits[c / 32] >> (2 * (c % 32));
        let state = cell & 1 == 1;
        if cell & 2 == 0 {
            return state;
        }
        state ^ self.crosses_odd(mesh, p, c, (i, j, k))
    }

    /// In a surface cell `c`: whether the segment from the cell's reference point to `p`
    /// crosses the cell's triangles an odd number of times. Out of line: few samples get here.
    #[inline(never)]
    fn crosses_odd(
        &self,
        mesh: &TriMesh,
        p: Vec3,
        c: usize,
        (i, j, k): (usize, usize, usize),
    ) -> bool {
        let tris = &self.tris[self.start[c] as usize..self.start[c + 1] as usize];
        let r = self.reference(i, j, k);
        let d = p - r;
        let mut crossings = 0;
        for &t in tris {
            let t = mesh.triangle(t);
            if segment_crosses(r, d, t.a, t.b, t.c) {
                crossings += 1;
            }
        }
        crossings % 2 == 1
    }

    /// Cells and triangle references, for reporting memory.
    pub fn heap_bytes(&self) -> usize {
        self.bits.len() * 8 + self.start.len() * 4 + self.tris.len() * 4
    }
}

/// Height at which the vertical line through (x, y) crosses the triangle, if it does.
fn column_crossing(a: Vec3, b: Vec3, c: Vec3, x: f32, y: f32) -> Option<f32> {
    let edge = |p: Vec3, q: Vec3| (q.x - p.x) * (y - p.y) - (q.y - p.y) * (x - p.x);
    let (w0, w1, w2) = (edge(b, c), edge(c, a), edge(a, b));
    let inside = (w0 >= 0.0 && w1 >= 0.0 && w2 >= 0.0) || (w0 <= 0.0 && w1 <= 0.0 && w2 <= 0.0);
    let sum = w0 + w1 + w2;
    if !inside || sum == 0.0 {
        return None;
    }
    Some((w0 * a.z + w1 * b.z + w2 * c.z) / sum)
}

/// Whether the segment `o + s·d`, s ∈ [0, 1), crosses the triangle (Möller–Trumbore).
fn segment_crosses(o: Vec3, d: Vec3, a: Vec3, b: Vec3, c: Vec3) -> bool {
    let (e1, e2) = (b - a, c - a);
    let p = d.cross(e2);
    let det = e1.dot(p);
    if det.abs() < 1e-20 {
        return false;
    }
    let inv = 1.0 / det;
    let s = o - a;
    let u = s.dot(p) * inv;
    if !(0.0..=1.0).contains(&u) {
        return false;
    }
    let q = s.cross(e1);
    let v = d.dot(q) * inv;
    if v < 0.0 || u + v > 1.0 {
        return false;
    }
    let t = e2.dot(q) * inv;
    (0.0..1.0).contains(&t)
}

#[cfg(test)]
mod tests {
    use super::*;
    use parry3d::query::{PointQuery, Ray, RayCast};
    use rand::{Rng, SeedableRng};

    fn mesh(m: graspforge_datasets::mesh::RawMesh) -> TriMesh {
        crate::common::inputs::trimesh(&m).unwrap()
    }

    fn parity(m: &TriMesh, p: Vec3) -> bool {
        let dir = Vec3::new(0.577_350_3, 0.577_349_1, 0.577_351_5);
        let mut o = p;
        let mut n = 0;
        while let Some(t) = m.cast_local_ray(&Ray::new(o, dir), f32::MAX, false) {
            n += 1;
            o += dir * (t + 1e-6);
        }
        n % 2 == 1
    }

    #[test]
    fn the_grid_agrees_with_ray_parity_on_a_torus_and_a_box() {
        use graspforge_datasets::builtin;
        for (name, m) in [
            ("torus", builtin::torus(0.06, 0.02, 100, 50)),
            ("box", builtin::cuboid(0.025, 0.015, 0.04)),
        ] {
            let m = mesh(m);
            for cell in [0.004, 0.011] {
                let occ = Occupancy::new(&m, cell, 48);
                let b = occ.bounds();
                let mut r = rand_chacha::ChaCha8Rng::seed_from_u64(7);
                let (mut inside, mut disagree) = (0, 0);
                for _ in 0..20_000 {
                    let p = Vec3::new(
                        r.random_range(b.mins.x..b.maxs.x),
                        r.random_range(b.mins.y..b.maxs.y),
                        r.random_range(b.mins.z..b.maxs.z),
                    );
                    // Points within 1e-5 of the surface are ties either way.
                    if m.project_local_point(p, false).point.distance(p) < 1e-5 {
                        continue;
                    }
                    let want = parity(&m, p);
                    inside += want as u32;
                    disagree += (occ.contains(&m, p) != want) as u32;
                }
                assert!(inside > 1000, "{name}: only {inside} inside");
                assert_eq!(disagree, 0, "{name} at cell {cell}");
            }
        }
    }

    /// A torus with a patch of its underside missing (a 5 × 20 mm hole): ray parity on the
    /// open mesh is wrong in the columns through the hole, and the voxel-filled grid agrees
    /// with the closed torus everywhere more than two cells from its surface.
    #[test]
    fn an_open_mesh_takes_containment_from_its_voxel_fill() {
        let (closed, open) = (
            crate::fixtures::torus_mesh(),
            crate::fixtures::holed_torus_mesh(),
        );
        assert!(open.triangles.len() < closed.triangles.len());
        let (closed, open) = (mesh(closed), mesh(open));
        assert!(is_closed(&closed) && !is_closed(&open));
        let cell = 0.001;
        let occ = Occupancy::new(&open, cell, 160);
        let b = occ.bounds();
        let mut r = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let (mut checked, mut disagree, mut parity_wrong) = (0, 0, 0);
        for _ in 0..40_000 {
            // Half the points in the columns through the hole.
            let p = if checked % 2 == 0 {
                Vec3::new(
                    r.random_range(0.05..0.08),
                    r.random_range(-0.01..0.01),
                    r.random_range(b.mins.z..b.maxs.z),
                )
            } else {
                Vec3::new(
                    r.random_range(b.mins.x..b.maxs.x),
                    r.random_range(b.mins.y..b.maxs.y),
                    r.random_range(b.mins.z..b.maxs.z),
                )
            };
            if closed.project_local_point(p, false).point.distance(p) < 2.0 * cell {
                continue;
            }
            checked += 1;
            let want = parity(&closed, p);
            disagree += (occ.contains(&open, p) != want) as u32;
            // A ray down and out: from inside, through the hole for points above it.
            let dir = Vec3::new(0.577_350_3, 0.577_349_1, -0.577_351_5);
            let (mut o, mut n) = (p, 0);
            while let Some(t) = open.cast_local_ray(&Ray::new(o, dir), f32::MAX, false) {
                n += 1;
                o += dir * (t + 1e-6);
            }
            parity_wrong += ((n % 2 == 1) != want) as u32;
        }
        assert!(checked > 10_000, "{checked}");
        assert!(
            parity_wrong > 100,
            "the hole must matter to parity: {parity_wrong}"
        );
        assert_eq!(disagree, 0, "of {checked}");
    }
}
