//! Voxel fill of a triangle mesh that need not be closed: the solid a mesh with small holes,
//! gaps or non-manifold seams bounds, on a regular grid.
//!
//! 1. Surface: every cell that a sample of some triangle falls in, with samples at most half a
//!    cell apart, so consecutive samples lie in the same or touching cells.
//! 2. Seal: the surface dilated by `seal` cells (a cube), which closes every hole narrower
//!    than about twice the seal and the diagonal gaps between sampled cells.
//! 3. Outside: a 6-connected flood from the grid's border (padded by `seal + 1` cells, so the
//!    border is never sealed) through the cells the sealed surface leaves free.
//! 4. Solid: what the outside, dilated back by the same `seal`, does not reach (a
//!    morphological closing of surface ∪ interior: holes are closed, the shape is kept, and
//!    only hollows narrower than twice the seal are filled).
//!
//! A surface cell is partly inside, so volumes count it as half a cell. A mesh whose holes are
//! wider than the seal leaks: the flood reaches inside and the solid is little more than the
//! surface itself. [`Fill::holds`] tells the two apart.

use parry3d::math::Vector as Vec3;

/// A regular grid: `n` cells of size `cell` from `min`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Grid {
    pub min: Vec3,
    pub cell: Vec3,
    pub n: [usize; 3],
}

impl Grid {
    /// Cubic cells, `cells` of them along the largest extent of the box `lo..hi`, the grid
    /// padded by half a cell all round: a face on the box's boundary then runs through the
    /// middle of its cells, as a surface does through its cells on average, so counting
    /// surface cells half is right for it too.
    pub fn cubic(lo: Vec3, hi: Vec3, cells: usize) -> Grid {
        let ext = hi - lo;
        let h = (ext.max_element() / cells.max(1) as f32).max(f32::MIN_POSITIVE);
        let n = [ext.x, ext.y, ext.z].map(|e| (e / h).ceil() as usize + 1);
        Grid {
            min: lo - Vec3::splat(0.5 * h),
            cell: Vec3::splat(h),
            n,
        }
    }
    fn len(&self) -> usize {
        self.n[0] * self.n[1] * self.n[2]
    }
    fn index(&self, i: usize, j: usize, k: usize) -> usize {
        (k * self.n[1] + j) * self.n[0] + i
    }
    /// Centre of cell (i, j, k).
    pub fn centre(&self, i: usize, j: usize, k: usize) -> Vec3 {
        self.min
            + Vec3::new(
                (i as f32 + 0.5) * self.cell.x,
                (j as f32 + 0.5) * self.cell.y,
                (k as f32 + 0.5) * self.cell.z,
            )
    }
}

/// Interior cells per surface cell below which a fill has leaked (the flood got inside).
/// A closed solid sphere of 100 cells across has about 16 interior cells per surface cell, a
/// closed plate 4 cells thick about 1, and an open surface close to 0.
pub const MIN_INTERIOR_PER_SURFACE: f64 = 0.1;

/// The solid a mesh bounds on a grid.
#[derive(Debug, Clone)]
pub struct Fill {
    pub grid: Grid,
    /// The seal used, cells.
    pub seal: usize,
    /// One per cell: 0 outside, 1 surface, 2 interior.
    state: Vec<u8>,
    pub surface_cells: usize,
    pub interior_cells: usize,
}

impl Fill {
    /// Fill `tris` over `verts` on `grid` (which should cover the mesh) with a seal of `seal`
    /// cells (at least 1).
    pub fn new(verts: &[Vec3], tris: &[[u32; 3]], grid: Grid, seal: usize) -> Fill {
        let seal = seal.max(1);
        let pad = seal + 1;
        let big = Grid {
            min: grid.min - grid.cell * pad as f32,
            cell: grid.cell,
            n: grid.n.map(|n| n + 2 * pad),
        };
        let surface = sample_surface(verts, tris, &big);
        let sealed = dilate(&surface, &big, seal);
        // Outside: flood from the border through free cells.
        let mut outside = vec![false; big.len()];
        let mut stack = Vec::new();
        let [nx, ny, nz] = big.n;
        for k in 0..nz {
            for j in 0..ny {
                for i in 0..nx {
                    if i == 0 || j == 0 || k == 0 || i == nx - 1 || j == ny - 1 || k == nz - 1 {
                        let c = big.index(i, j, k);
                        if !sealed[c] && !outside[c] {
                            outside[c] = true;
                            stack.push((i, j, k));
                        }
                    }
                }
            }
        }
        while let Some((i, j, k)) = stack.pop() {
            let mut visit = |i: usize, j: usize, k: usize| {
                let c = big.index(i, j, k);
                if !sealed[c] && !outside[c] {
                    outside[c] = true;
                    stack.push((i, j, k));
                }
            };
            if i > 0 {
                visit(i - 1, j, k);
            }
            if i + 1 < nx {
                visit(i + 1, j, k);
            }
            if j > 0 {
                visit(i, j - 1, k);
            }
            if j + 1 < ny {
                visit(i, j + 1, k);
            }
            if k > 0 {
                visit(i, j, k - 1);
            }
            if k + 1 < nz {
                visit(i, j, k + 1);
            }
        }
        let reach = dilate(&outside, &big, seal);
        // Back onto the caller's grid.
        let mut state = vec![0u8; grid.len()];
        let (mut surface_cells, mut interior_cells) = (0, 0);
        for k in 0..grid.n[2] {
            for j in 0..grid.n[1] {
                for i in 0..grid.n[0] {
                    let b = big.index(i + pad, j + pad, k + pad);
                    let s = if surface[b] {
                        surface_cells += 1;
                        1
                    } else if !reach[b] {
                        interior_cells += 1;
                        2
                    } else {
                        0
                    };
                    state[grid.index(i, j, k)] = s;
                }
            }
        }
        Fill {
            grid,
            seal,
            state,
            surface_cells,
            interior_cells,
        }
    }

    /// The first of `seals` (cells, increasing) whose fill holds, or None if every one leaks.
    pub fn sealed(verts: &[Vec3], tris: &[[u32; 3]], grid: Grid, seals: &[usize]) -> Option<Fill> {
        seals
            .iter()
            .map(|&s| Fill::new(verts, tris, grid, s))
            .find(Fill::holds)
    }

    /// Whether the mesh bounds a solid at this seal: at least `MIN_INTERIOR_PER_SURFACE`
    /// interior cells per surface cell.
    pub fn holds(&self) -> bool {
        self.interior_cells > 0
            && self.interior_cells as f64 >= MIN_INTERIOR_PER_SURFACE * self.surface_cells as f64
    }

    /// Whether cell (i, j, k) is solid (surface or interior).
    pub fn solid(&self, i: usize, j: usize, k: usize) -> bool {
        self.state[self.grid.index(i, j, k)] != 0
    }

    /// Interior cells count whole and surface cells half.
    fn weight(&self, i: usize, j: usize, k: usize) -> f64 {
        match self.state[self.grid.index(i, j, k)] {
            2 => 1.0,
            1 => 0.5,
            _ => 0.0,
        }
    }

    fn cell_volume(&self) -> f64 {
        let c = self.grid.cell;
        c.x as f64 * c.y as f64 * c.z as f64
    }

    /// Enclosed volume, m³.
    pub fn volume(&self) -> f64 {
        (self.interior_cells as f64 + 0.5 * self.surface_cells as f64) * self.cell_volume()
    }

    /// Mass, centre of mass and inertia about it (row-major) at `density`, summing each cell
    /// as a small cube.
    pub fn mass_properties(&self, density: f64) -> (f64, [f64; 3], [f64; 9]) {
        let [nx, ny, nz] = self.grid.n;
        let m_cell = density * self.cell_volume();
        let (mut m, mut s) = (0.0, [0.0f64; 3]);
        for k in 0..nz {
            for j in 0..ny {
                for i in 0..nx {
                    let w = self.weight(i, j, k);
                    if w > 0.0 {
                        let c = self.grid.centre(i, j, k);
                        m += w * m_cell;
                        s[0] += w * m_cell * c.x as f64;
                        s[1] += w * m_cell * c.y as f64;
                        s[2] += w * m_cell * c.z as f64;
                    }
                }
            }
        }
        if m <= 0.0 {
            return (0.0, [0.0; 3], [0.0; 9]);
        }
        let com = s.map(|v| v / m);
        let h = self.grid.cell;
        let own = [
            h.y * h.y + h.z * h.z,
            h.x * h.x + h.z * h.z,
            h.x * h.x + h.y * h.y,
        ]
        .map(|v| v as f64 / 12.0);
        let mut inertia = [0.0f64; 9];
        for k in 0..nz {
            for j in 0..ny {
                for i in 0..nx {
                    let w = self.weight(i, j, k);
                    if w == 0.0 {
                        continue;
                    }
                    let c = self.grid.centre(i, j, k);
                    let r = [
                        c.x as f64 - com[0],
                        c.y as f64 - com[1],
                        c.z as f64 - com[2],
                    ];
                    let mc = w * m_cell;
                    let rr = r[0] * r[0] + r[1] * r[1] + r[2] * r[2];
                    for a in 0..3 {
                        for b in 0..3 {
                            let delta = if a == b { rr + own[a] } else { 0.0 };
                            inertia[a * 3 + b] += mc * (delta - r[a] * r[b]);
                        }
                    }
                }
            }
        }
        (m, com, inertia)
    }
}

/// Cells holding a sample of some triangle, samples at most half the smallest cell apart.
fn sample_surface(verts: &[Vec3], tris: &[[u32; 3]], g: &Grid) -> Vec<bool> {
    let mut out = vec![false; g.len()];
    let step = 0.5 * g.cell.min_element();
    let inv = Vec3::ONE / g.cell;
    let mut mark = |p: Vec3| {
        let q = (p - g.min) * inv;
        let at = |v: f32, n: usize| (v.max(0.0) as usize).min(n - 1);
        out[g.index(at(q.x, g.n[0]), at(q.y, g.n[1]), at(q.z, g.n[2]))] = true;
    };
    for t in tris {
        let [a, b, c] = t.map(|i| verts[i as usize]);
        let longest = (b - a).length().max((c - a).length()).max((c - b).length());
        let m = ((longest / step).ceil() as usize).max(1);
        for u in 0..=m {
            for v in 0..=(m - u) {
                let (fu, fv) = (u as f32 / m as f32, v as f32 / m as f32);
                mark(a + (b - a) * fu + (c - a) * fv);
            }
        }
    }
    out
}

/// `set` dilated by a cube of radius `r` cells (separable: one pass per axis).
fn dilate(set: &[bool], g: &Grid, r: usize) -> Vec<bool> {
    let mut cur = set.to_vec();
    let strides = [1, g.n[0], g.n[0] * g.n[1]];
    for axis in 0..3 {
        let n = g.n[axis];
        let stride = strides[axis];
        let mut next = vec![false; cur.len()];
        for (c, out) in next.iter_mut().enumerate() {
            let pos = (c / stride) % n;
            let lo = pos.saturating_sub(r);
            let hi = (pos + r).min(n - 1);
            let base = c - pos * stride;
            *out = (lo..=hi).any(|p| cur[base + p * stride]);
        }
        cur = next;
    }
    cur
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::builtin;

    fn cuboid(hx: f64, hy: f64, hz: f64) -> (Vec<Vec3>, Vec<[u32; 3]>) {
        let m = builtin::cuboid(hx, hy, hz);
        let v = m
            .vertices
            .iter()
            .map(|p| Vec3::new(p[0] as f32, p[1] as f32, p[2] as f32));
        let t = m.triangles.iter().map(|t| t.map(|i| i as u32));
        (v.collect(), t.collect())
    }

    fn bounds(v: &[Vec3]) -> (Vec3, Vec3) {
        let lo = v.iter().fold(Vec3::splat(f32::MAX), |a, b| a.min(*b));
        let hi = v.iter().fold(Vec3::splat(f32::MIN), |a, b| a.max(*b));
        (lo, hi)
    }

    /// A closed box's fill has its volume within 2% and its exact centre and inertia within
    /// 4%; with one face removed the fill still holds at a seal wider than nothing but the
    /// hole, and an open box whose missing face is wider than every seal leaks.
    #[test]
    fn a_box_fills_to_its_volume_and_a_wide_hole_leaks() {
        let (v, t) = cuboid(0.03, 0.02, 0.01);
        let (lo, hi) = bounds(&v);
        let f = Fill::new(&v, &t, Grid::cubic(lo, hi, 96), 2);
        assert!(f.holds(), "{} {}", f.interior_cells, f.surface_cells);
        let exact = 0.06 * 0.04 * 0.02;
        assert!((f.volume() / exact - 1.0).abs() < 0.02, "{}", f.volume());
        let (m, com, i) = f.mass_properties(1000.0);
        assert!((m / (exact * 1000.0) - 1.0).abs() < 0.02);
        assert!(com.iter().all(|c| c.abs() < 1e-4), "{com:?}");
        let ixx = m / 12.0 * (0.04f64.powi(2) + 0.02f64.powi(2));
        assert!((i[0] / ixx - 1.0).abs() < 0.04, "{} vs {ixx}", i[0]);
        assert!(i[1].abs() < ixx * 1e-3);
        // The box's two +z triangles removed: a 6 × 4 cm hole, wider than a seal of 8 cells
        // (0.6 mm each) can close.
        let open: Vec<[u32; 3]> = t
            .iter()
            .copied()
            .filter(|tr| !tr.iter().all(|&k| v[k as usize].z > 0.0))
            .collect();
        assert_eq!(open.len(), t.len() - 2);
        assert!(Fill::sealed(&v, &open, Grid::cubic(lo, hi, 96), &[2, 4, 8]).is_none());
    }

    /// A box whose +x face is 4 mm short of its edges all round (a frame-shaped hole) leaks
    /// at a seal of one cell and is sealed by a wider one, keeping its volume.
    #[test]
    fn a_narrow_gap_is_sealed_by_a_wider_seal() {
        let (v, t) = cuboid(0.03, 0.03, 0.03);
        // Every face but +x, then +x again 4 mm smaller in y and z.
        let mut verts = v.clone();
        let mut tris: Vec<[u32; 3]> = t
            .iter()
            .copied()
            .filter(|tr| !tr.iter().all(|&k| v[k as usize].x > 0.0))
            .collect();
        let base = verts.len() as u32;
        for (y, z) in [(-1.0, -1.0), (1.0, -1.0), (1.0, 1.0), (-1.0, 1.0)] {
            verts.push(Vec3::new(0.03, y * 0.026, z * 0.026));
        }
        tris.push([base, base + 1, base + 2]);
        tris.push([base, base + 2, base + 3]);
        let (lo, hi) = bounds(&verts);
        let g = Grid::cubic(lo, hi, 96); // 0.625 mm cells: the 4 mm frame is 6.4 cells
        assert!(!Fill::new(&verts, &tris, g, 1).holds());
        let f = Fill::sealed(&verts, &tris, g, &[1, 2, 4, 8]).expect("sealed");
        assert!(f.seal > 1 && f.seal <= 8, "{}", f.seal);
        let exact = 0.06f64.powi(3);
        assert!((f.volume() / exact - 1.0).abs() < 0.02, "{}", f.volume());
    }
}
