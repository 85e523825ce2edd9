//! Turning a raw mesh into a physics-ready object: validate, scale to metres, merge duplicate
//! vertices, drop degenerate triangles, check watertightness and orientation, compute volume,
//! mass and inertia (parry3d), recentre at the centre of mass, and decompose into convex parts
//! (parry3d's VHACD; one part when the mesh is already convex).

use std::collections::HashMap;

use parry3d::mass_properties::MassProperties;
use parry3d::math::Vector as Vec3;
use parry3d::transformation::convex_hull;
use parry3d::transformation::vhacd::{VHACD, VHACDParameters};
use serde::{Deserialize, Serialize};

use crate::error::MeshError;
use crate::fill::{Fill, Grid};
use crate::mesh::RawMesh;

/// Processing parameters (from the `objects` stage's recipe table).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ProcessOptions {
    /// Vertices closer than this (per axis, after scaling) are merged.
    pub weld_tolerance: f64,
    pub min_extent: f64,
    pub max_extent: f64,
    pub min_volume: f64,
    /// Relative volume gap under which a mesh counts as convex and gets one hull.
    pub convex_tolerance: f64,
    pub hull_resolution: u32,
    pub hull_max_parts: u32,
    pub hull_concavity: f64,
    /// Voxel-fill cells along the largest extent, for meshes that are not closed.
    pub fill_resolution: u32,
}

/// Seals (cells) tried in turn on a mesh that is not closed; past the last it is refused.
pub const FILL_SEALS: [usize; 3] = [2, 4, 8];

impl Default for ProcessOptions {
    fn default() -> Self {
        ProcessOptions {
            weld_tolerance: 1e-6,
            min_extent: 0.005,
            max_extent: 1.0,
            min_volume: 1e-9,
            convex_tolerance: 0.01,
            hull_resolution: 64,
            hull_max_parts: 16,
            hull_concavity: 0.01,
            fill_resolution: 128,
        }
    }
}

/// Physical properties the caller supplies per object.
#[derive(Debug, Clone, Copy)]
pub struct Material {
    /// Metres per source unit (units × scale).
    pub scale: f64,
    pub density: f64,
}

#[derive(Debug, Clone, PartialEq)]
pub struct Hull {
    pub vertices: Vec<[f32; 3]>,
    pub triangles: Vec<[u32; 3]>,
    pub volume: f64,
}

/// The Dex-Net 4.0 difficulty rubric the paper uses, from geometry alone, for objects whose
/// metadata gives no level (docs/reference.md, "Objects"):
/// - 3, complex geometry or adversarial parts: solidity (the object's volume over its convex
///   hull's) below `COMPLEX_SOLIDITY`, or a thin part: smallest extent under `THIN_EXTENT`, or
///   under `THIN_RATIO` of the largest;
/// - 1, prismatic and circular solids: solidity at least `SOLID_SOLIDITY`;
/// - 2, common items of varied geometry: the rest.
///
/// Level 4 (deformable, transparent or moving parts) is not a property of a rigid mesh: only
/// metadata gives it. For a mesh that is not closed the volume is its voxel fill's.
pub fn level_from_geometry(p: &Processed) -> (u8, &'static str) {
    let vol = p.volume;
    let solidity = if p.convex_hull_volume > 0.0 {
        (vol / p.convex_hull_volume).min(1.0)
    } else {
        1.0
    };
    let mut e = p.extents;
    e.sort_by(f64::total_cmp);
    if e[0] < THIN_EXTENT || e[0] < THIN_RATIO * e[2] {
        (3, "thin_part")
    } else if solidity < COMPLEX_SOLIDITY {
        (3, "low_solidity")
    } else if solidity >= SOLID_SOLIDITY {
        (1, "solid")
    } else {
        (2, "varied")
    }
}

/// Solidity at or above which an object is a level-1 solid.
pub const SOLID_SOLIDITY: f64 = 0.9;
/// Solidity below which an object's geometry is complex (level 3).
pub const COMPLEX_SOLIDITY: f64 = 0.6;
/// A smallest extent below this (m) is a thin part (level 3).
pub const THIN_EXTENT: f64 = 0.004;
/// A smallest extent below this fraction of the largest is a thin part (level 3).
pub const THIN_RATIO: f64 = 0.08;

impl Processed {
    /// Why the mesh is not a closed manifold, as a reason code: `closed` (watertight),
    /// `open` (manifold, with boundary edges) or `non_manifold` (some edge is used by three or
    /// more triangles or twice in the same direction). Anything but `closed` takes its volume
    /// and mass from its voxel fill (`crate::fill`), or is refused if no seal closes it.
    pub fn topology(&self) -> &'static str {
        if !self.manifold {
            "non_manifold"
        } else if self.boundary_edges > 0 {
            "open"
        } else {
            "closed"
        }
    }
}

/// A processed object, in its own frame (origin at the centre of mass, metres).
#[derive(Debug, Clone, PartialEq)]
pub struct Processed {
    pub input_vertices: usize,
    pub input_triangles: usize,
    pub vertices: Vec<[f32; 3]>,
    pub triangles: Vec<[u32; 3]>,
    pub merged_vertices: usize,
    pub dropped_triangles: usize,
    pub watertight: bool,
    pub boundary_edges: usize,
    pub non_manifold_edges: usize,
    /// No edge is used by three or more triangles or twice in the same direction.
    pub manifold: bool,
    pub flipped: bool,
    pub convex: bool,
    pub volume: f64,
    /// Volume of the whole mesh's convex hull.
    pub convex_hull_volume: f64,
    /// "mesh" (closed: exact mesh integrals) or "voxel_fill" (not closed: `fill`).
    pub mass_source: &'static str,
    /// For `voxel_fill`, the seal (cells) at which the fill held.
    pub fill_seal: Option<u32>,
    pub mass: f64,
    pub com_in_source: [f64; 3],
    pub aabb_min: [f64; 3],
    pub extents: [f64; 3],
    /// Row-major, about the centre of mass.
    pub inertia: [f64; 9],
    pub hulls: Vec<Hull>,
}

/// Edges used by one triangle (boundary) and edges used by three or more triangles or twice in
/// the same direction (non-manifold). A mesh with neither is watertight.
pub fn edge_counts(tris: &[[u32; 3]]) -> (usize, usize) {
    // Each undirected edge's uses, and how many of them run from the lower index.
    let mut edges: HashMap<(u32, u32), (u32, u32)> = HashMap::new();
    for t in tris {
        for k in 0..3 {
            let (a, b) = (t[k], t[(k + 1) % 3]);
            let e = edges.entry((a.min(b), a.max(b))).or_insert((0, 0));
            e.0 += 1;
            if a < b {
                e.1 += 1;
            }
        }
    }
    let boundary = edges.values().filter(|e| e.0 == 1).count();
    let non_manifold = edges
        .values()
        .filter(|e| e.0 > 2 || (e.0 == 2 && e.1 != 1))
        .count();
    (boundary, non_manifold)
}

pub fn process(
    file: &str,
    raw: &RawMesh,
    mat: Material,
    opts: &ProcessOptions,
) -> Result<Processed, MeshError> {
    let f = || file.to_string();
    if raw.vertices.is_empty() {
        return Err(MeshError::Empty {
            file: f(),
            what: "no vertices".into(),
        });
    }
    if raw.triangles.is_empty() {
        return Err(MeshError::Empty {
            file: f(),
            what: "no triangles".into(),
        });
    }
    for (i, v) in raw.vertices.iter().enumerate() {
        if let Some(bad) = v.iter().find(|c| !c.is_finite()) {
            return Err(MeshError::NonFinite {
                file: f(),
                vertex: i,
                value: bad.to_string(),
            });
        }
    }
    let n = raw.vertices.len();
    for (t, tri) in raw.triangles.iter().enumerate() {
        if let Some(&bad) = tri.iter().find(|&&i| i < 0 || i as usize >= n) {
            return Err(MeshError::IndexOutOfRange {
                file: f(),
                triangle: Some(t),
                index: bad,
                count: n,
            });
        }
    }

    // Scale, then weld on a grid of the tolerance (first vertex of a cell wins: deterministic).
    let scaled: Vec<[f64; 3]> = raw
        .vertices
        .iter()
        .map(|v| v.map(|c| c * mat.scale))
        .collect();
    let tol = opts.weld_tolerance.max(f64::MIN_POSITIVE);
    let mut cell_of: HashMap<[i64; 3], u32> = HashMap::with_capacity(n);
    let mut remap = Vec::with_capacity(n);
    let mut verts: Vec<[f64; 3]> = Vec::new();
    for v in &scaled {
        let cell = v.map(|c| (c / tol).round() as i64);
        let idx = *cell_of.entry(cell).or_insert_with(|| {
            verts.push(*v);
            (verts.len() - 1) as u32
        });
        remap.push(idx);
    }
    let merged_vertices = n - verts.len();

    // Drop degenerate (repeated index or near-zero area) and duplicate triangles.
    let area_eps = tol * tol * 1e-3;
    let mut seen: HashMap<[u32; 3], ()> = HashMap::new();
    let mut tris: Vec<[u32; 3]> = Vec::with_capacity(raw.triangles.len());
    for t in &raw.triangles {
        let t = t.map(|i| remap[i as usize]);
        if t[0] == t[1] || t[1] == t[2] || t[0] == t[2] {
            continue;
        }
        if 0.5
            * norm(cross(
                sub(verts[t[1] as usize], verts[t[0] as usize]),
                sub(verts[t[2] as usize], verts[t[0] as usize]),
            ))
            <= area_eps
        {
            continue;
        }
        let mut s = t;
        s.sort_unstable();
        if seen.insert(s, ()).is_some() {
            continue;
        }
        tris.push(t);
    }
    let dropped_triangles = raw.triangles.len() - tris.len();
    if tris.is_empty() {
        return Err(MeshError::Empty {
            file: f(),
            what: "no non-degenerate triangles".into(),
        });
    }
    // Keep only vertices some triangle uses (compact, order-preserving).
    let mut used = vec![u32::MAX; verts.len()];
    let mut compact = Vec::new();
    for t in tris.iter_mut() {
        for i in t.iter_mut() {
            if used[*i as usize] == u32::MAX {
                used[*i as usize] = compact.len() as u32;
                compact.push(verts[*i as usize]);
            }
            *i = used[*i as usize];
        }
    }
    let unused = verts.len() - compact.len();
    let verts = compact;

    let (lo, hi) = aabb(&verts);
    let largest = (0..3).map(|k| hi[k] - lo[k]).fold(0.0, f64::max);
    if !(opts.min_extent..=opts.max_extent).contains(&largest) {
        return Err(MeshError::AbsurdSize {
            file: f(),
            extent: largest,
            min: opts.min_extent,
            max: opts.max_extent,
        });
    }

    let (boundary_edges, non_manifold_edges) = edge_counts(&tris);
    let watertight = boundary_edges == 0 && non_manifold_edges == 0;

    // Orientation: a closed mesh with negative signed volume is inside out.
    let centre = [
        (lo[0] + hi[0]) / 2.0,
        (lo[1] + hi[1]) / 2.0,
        (lo[2] + hi[2]) / 2.0,
    ];
    let signed = signed_volume(&verts, &tris, centre);
    let flipped = signed < 0.0;
    if flipped {
        for t in tris.iter_mut() {
            t.swap(1, 2);
        }
    }

    // Work in f32 relative to the box centre (parry3d is f32; centring keeps precision).
    let local: Vec<Vec3> = verts.iter().map(|v| to_vec3(sub(*v, centre))).collect();
    let (hull_pts, hull_tris) = convex_hull(&local);
    let hull_volume_total = signed_volume_f32(&hull_pts, &hull_tris).abs();
    let mesh_volume = signed.abs();
    // A closed mesh gets exact mesh integrals; any other the solid its voxel fill bounds.
    let (volume, mass_source, fill_seal, mass, com_local, inertia) = if watertight {
        let mp = MassProperties::from_trimesh(mat.density as f32, &local, &tris);
        let cols = mp.reconstruct_inertia_matrix().to_cols_array();
        // glam is column-major; the tensor is symmetric, but write it row-major explicitly.
        let mut inertia = [0.0; 9];
        for r in 0..3 {
            for c in 0..3 {
                inertia[r * 3 + c] = cols[c * 3 + r] as f64;
            }
        }
        let com = mp.local_com;
        let com = [com.x as f64, com.y as f64, com.z as f64];
        (mesh_volume, "mesh", None, mp.mass() as f64, com, inertia)
    } else {
        // Nothing flatter than its own hull's volume can be filled.
        if hull_volume_total < opts.min_volume {
            return Err(MeshError::ZeroVolume {
                file: f(),
                volume: hull_volume_total,
                min: opts.min_volume,
            });
        }
        let (lo, hi) = (to_vec3(sub(lo, centre)), to_vec3(sub(hi, centre)));
        let grid = Grid::cubic(lo, hi, opts.fill_resolution as usize);
        let Some(fill) = Fill::sealed(&local, &tris, grid, &FILL_SEALS) else {
            return Err(MeshError::OpenUnfillable {
                file: f(),
                topology: if non_manifold_edges > 0 {
                    "non_manifold"
                } else {
                    "open"
                },
                boundary_edges,
                seal: FILL_SEALS[FILL_SEALS.len() - 1],
                resolution: opts.fill_resolution,
            });
        };
        let (mass, com, inertia) = fill.mass_properties(mat.density);
        (
            fill.volume(),
            "voxel_fill",
            Some(fill.seal as u32),
            mass,
            com,
            inertia,
        )
    };
    if volume < opts.min_volume || mass <= 0.0 || !mass.is_finite() {
        return Err(MeshError::ZeroVolume {
            file: f(),
            volume,
            min: opts.min_volume,
        });
    }
    let com = [
        centre[0] + com_local[0],
        centre[1] + com_local[1],
        centre[2] + com_local[2],
    ];

    // Recentre at the centre of mass.
    let object: Vec<[f64; 3]> = verts.iter().map(|v| sub(*v, com)).collect();
    let (olo, ohi) = aabb(&object);
    let vertices: Vec<[f32; 3]> = object.iter().map(|v| v.map(|c| c as f32)).collect();
    let convex = watertight
        && (hull_volume_total - mesh_volume).abs() <= opts.convex_tolerance * hull_volume_total;
    let shift = to_vec3(sub(com, centre));
    let hulls = if convex {
        vec![make_hull(
            hull_pts.iter().map(|p| *p - shift).collect(),
            hull_tris,
        )]
    } else {
        let pts: Vec<Vec3> = vertices
            .iter()
            .map(|v| Vec3::new(v[0], v[1], v[2]))
            .collect();
        let params = VHACDParameters {
            resolution: opts.hull_resolution,
            concavity: opts.hull_concavity as f32,
            max_convex_hulls: opts.hull_max_parts,
            ..Default::default()
        };
        let parts = VHACD::decompose(&params, &pts, &tris, false).compute_convex_hulls(4);
        let parts: Vec<Hull> = parts
            .into_iter()
            .filter(|(p, t)| p.len() >= 4 && !t.is_empty())
            .map(|(p, t)| make_hull(p, t))
            .filter(|h| h.volume > 0.0)
            .collect();
        if parts.is_empty() {
            let (p, t) = convex_hull(&pts);
            vec![make_hull(p, t)]
        } else {
            parts
        }
    };
    Ok(Processed {
        input_vertices: n,
        input_triangles: raw.triangles.len(),
        merged_vertices: merged_vertices + unused,
        dropped_triangles,
        vertices,
        triangles: tris,
        watertight,
        boundary_edges,
        non_manifold_edges,
        manifold: non_manifold_edges == 0,
        flipped,
        convex,
        volume,
        convex_hull_volume: hull_volume_total,
        mass_source,
        fill_seal,
        mass,
        com_in_source: com,
        aabb_min: olo,
        extents: [ohi[0] - olo[0], ohi[1] - olo[1], ohi[2] - olo[2]],
        inertia,
        hulls,
    })
}

fn make_hull(points: Vec<Vec3>, tris: Vec<[u32; 3]>) -> Hull {
    let volume = signed_volume_f32(&points, &tris).abs();
    Hull {
        vertices: points.iter().map(|p| [p.x, p.y, p.z]).collect(),
        triangles: tris,
        volume,
    }
}

fn to_vec3(v: [f64; 3]) -> Vec3 {
    Vec3::new(v[0] as f32, v[1] as f32, v[2] as f32)
}
fn sub(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}
fn cross(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}
fn norm(a: [f64; 3]) -> f64 {
    (a[0] * a[0] + a[1] * a[1] + a[2] * a[2]).sqrt()
}
fn dot(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

fn aabb(v: &[[f64; 3]]) -> ([f64; 3], [f64; 3]) {
    let mut lo = [f64::INFINITY; 3];
    let mut hi = [f64::NEG_INFINITY; 3];
    for p in v {
        for k in 0..3 {
            lo[k] = lo[k].min(p[k]);
            hi[k] = hi[k].max(p[k]);
        }
    }
    (lo, hi)
}

/// Signed volume (divergence theorem, tetrahedra from `origin`), f64.
pub fn signed_volume(v: &[[f64; 3]], t: &[[u32; 3]], origin: [f64; 3]) -> f64 {
    t.iter()
        .map(|t| {
            let a = sub(v[t[0] as usize], origin);
            let b = sub(v[t[1] as usize], origin);
            let c = sub(v[t[2] as usize], origin);
            dot(a, cross(b, c)) / 6.0
        })
        .sum()
}

fn signed_volume_f32(v: &[Vec3], t: &[[u32; 3]]) -> f64 {
    let v64: Vec<[f64; 3]> = v
        .iter()
        .map(|p| [p.x as f64, p.y as f64, p.z as f64])
        .collect();
    signed_volume(&v64, t, [0.0; 3])
}

#[cfg(test)]
mod tests {
    use super::*;

    use crate::builtin::cuboid as boxed;

    fn mat() -> Material {
        Material {
            scale: 1.0,
            density: 1000.0,
        }
    }

    /// The rubric from geometry: a box is a solid (1), a thick ring varied (2), a thin ring's
    /// low solidity and a plate's thinness make them 3, whatever the order of the tests.
    #[test]
    fn levels_follow_solidity_and_thin_parts() {
        let level = |m: &RawMesh| {
            let p = process("t", m, mat(), &ProcessOptions::default()).unwrap();
            let l = level_from_geometry(&p);
            (
                l.0,
                l.1,
                (p.volume / p.convex_hull_volume * 100.0).round() / 100.0,
            )
        };
        assert_eq!(level(&boxed(0.05, 0.04, 0.03)).0, 1);
        let thick = level(&crate::builtin::torus(0.04, 0.025, 64, 32));
        assert_eq!((thick.0, thick.1), (2, "varied"), "{thick:?}");
        let thin = level(&crate::builtin::torus(0.06, 0.01, 64, 32));
        assert_eq!((thin.0, thin.1), (3, "low_solidity"), "{thin:?}");
        let plate = level(&boxed(0.1, 0.1, 0.003));
        assert_eq!((plate.0, plate.1), (3, "thin_part"), "{plate:?}");
        let blade = level(&boxed(0.2, 0.02, 0.012));
        assert_eq!((blade.0, blade.1), (3, "thin_part"), "{blade:?}");
    }

    #[test]
    fn box_volume_mass_inertia_are_exact() {
        let p = process(
            "box",
            &boxed(0.02, 0.03, 0.05),
            mat(),
            &ProcessOptions::default(),
        )
        .unwrap();
        let vol = 0.04 * 0.06 * 0.10;
        assert!((p.volume - vol).abs() < 1e-9, "{}", p.volume);
        assert!((p.mass - vol * 1000.0).abs() < 1e-6);
        assert!(p.watertight && p.convex && !p.flipped);
        assert_eq!(p.hulls.len(), 1);
        // Ixx = m (b² + c²) / 12 with full side lengths b, c.
        let m = p.mass;
        let ixx = m * (0.06f64.powi(2) + 0.10f64.powi(2)) / 12.0;
        assert!(
            (p.inertia[0] - ixx).abs() / ixx < 1e-4,
            "{} vs {ixx}",
            p.inertia[0]
        );
        assert!(p.inertia[1].abs() < 1e-9);
        assert_eq!(
            p.extents.map(|e| (e * 1e4).round() / 1e4),
            [0.04, 0.06, 0.10]
        );
    }

    #[test]
    fn com_recentres_an_offset_mesh() {
        let mut raw = boxed(0.02, 0.02, 0.02);
        for v in raw.vertices.iter_mut() {
            v[0] += 0.5;
            v[2] -= 0.25;
        }
        let p = process("box", &raw, mat(), &ProcessOptions::default()).unwrap();
        assert!(
            (p.com_in_source[0] - 0.5).abs() < 1e-6 && (p.com_in_source[2] + 0.25).abs() < 1e-6
        );
        assert!((p.aabb_min[0] + 0.02).abs() < 1e-6);
    }

    #[test]
    fn inside_out_mesh_is_flipped_and_open_mesh_is_reported() {
        let mut raw = boxed(0.02, 0.02, 0.02);
        for t in raw.triangles.iter_mut() {
            t.swap(1, 2);
        }
        let p = process("box", &raw, mat(), &ProcessOptions::default()).unwrap();
        assert!(p.flipped && p.watertight && p.volume > 0.0);
        // A half-face hole (a triangle missing) is wider than any seal: refused, naming it.
        let mut open = boxed(0.02, 0.02, 0.02);
        open.triangles.pop();
        let e = process("box.stl", &open, mat(), &ProcessOptions::default()).unwrap_err();
        assert_eq!(e.reason(), "open_unfillable");
        assert!(
            e.to_string()
                .starts_with("box.stl: open mesh (3 boundary edges)"),
            "{e}"
        );
        // The top face detached and 2% smaller, leaving a 0.4 mm frame open: sealed, with the
        // volume and mass of the closed box within 2%.
        let mut gap = boxed(0.02, 0.02, 0.02);
        let n = gap.vertices.len() as i64;
        let top: Vec<usize> = (0..gap.triangles.len())
            .filter(|&t| {
                gap.triangles[t]
                    .iter()
                    .all(|&i| gap.vertices[i as usize][2] > 0.0)
            })
            .collect();
        for i in 0..n as usize {
            let v = gap.vertices[i];
            gap.vertices.push([v[0] * 0.98, v[1] * 0.98, v[2]]);
        }
        for t in top {
            gap.triangles[t] = gap.triangles[t].map(|i| i + n);
        }
        let p = process("gap", &gap, mat(), &ProcessOptions::default()).unwrap();
        assert_eq!((p.watertight, p.topology()), (false, "open"));
        assert_eq!((p.mass_source, p.fill_seal), ("voxel_fill", Some(2)));
        let closed = process(
            "box",
            &boxed(0.02, 0.02, 0.02),
            mat(),
            &ProcessOptions::default(),
        )
        .unwrap();
        assert!(
            (p.volume / closed.volume - 1.0).abs() < 0.02,
            "{}",
            p.volume
        );
        assert!((p.mass / closed.mass - 1.0).abs() < 0.02);
    }

    #[test]
    fn duplicates_are_merged_and_degenerates_dropped() {
        // Triangle soup: every triangle with its own three vertices, as STL stores them.
        let b = boxed(0.02, 0.02, 0.02);
        let mut soup = RawMesh::default();
        for t in &b.triangles {
            let base = soup.vertices.len() as i64;
            for &i in t {
                soup.vertices.push(b.vertices[i as usize]);
            }
            soup.triangles.push([base, base + 1, base + 2]);
        }
        soup.triangles.push([0, 0, 1]);
        let p = process("soup", &soup, mat(), &ProcessOptions::default()).unwrap();
        assert_eq!(p.vertices.len(), 8);
        assert_eq!(p.merged_vertices, 36 - 8);
        assert_eq!(p.dropped_triangles, 1);
        assert!(p.watertight);
    }

    #[test]
    fn each_bad_mesh_kind_has_its_reason() {
        let o = ProcessOptions::default();
        let reason = |raw: &RawMesh| process("f.stl", raw, mat(), &o).unwrap_err().reason();
        assert_eq!(reason(&RawMesh::default()), "empty_mesh");
        let mut nan = boxed(0.02, 0.02, 0.02);
        nan.vertices[3][1] = f64::NAN;
        assert_eq!(reason(&nan), "non_finite_coordinate");
        let mut inf = boxed(0.02, 0.02, 0.02);
        inf.vertices[0][0] = f64::INFINITY;
        assert_eq!(reason(&inf), "non_finite_coordinate");
        let mut oob = boxed(0.02, 0.02, 0.02);
        oob.triangles[5][2] = 99;
        let e = process("f.stl", &oob, mat(), &o).unwrap_err();
        assert_eq!(e.reason(), "index_out_of_range");
        assert_eq!(e.field().as_deref(), Some("triangle 5"));
        // A flat square: closed, but no volume.
        let flat = RawMesh {
            vertices: vec![
                [0.0, 0.0, 0.0],
                [0.05, 0.0, 0.0],
                [0.05, 0.05, 0.0],
                [0.0, 0.05, 0.0],
            ],
            triangles: vec![[0, 1, 2], [0, 2, 3], [0, 2, 1], [0, 3, 2]],
        };
        assert_eq!(reason(&flat), "zero_volume");
        assert_eq!(reason(&boxed(3.0, 3.0, 3.0)), "absurd_size");
        assert_eq!(reason(&boxed(0.001, 0.001, 0.001)), "absurd_size");
    }

    #[test]
    fn concave_mesh_gets_several_hulls_covering_its_volume() {
        // An L made of two boxes sharing no faces is not a manifold; build a proper L prism.
        let l = [
            [0.0, 0.0],
            [0.08, 0.0],
            [0.08, 0.02],
            [0.02, 0.02],
            [0.02, 0.08],
            [0.0, 0.08],
        ];
        let mut v = Vec::new();
        for z in [0.0, 0.03] {
            for p in l {
                v.push([p[0], p[1], z]);
            }
        }
        let mut t: Vec<[i64; 3]> = Vec::new();
        // Caps (fan from a convex-safe split of the L: two quads).
        for q in [[0, 1, 2, 3], [0, 3, 4, 5]] {
            t.push([q[0], q[2], q[1]]);
            t.push([q[0], q[3], q[2]]);
            t.push([q[0] + 6, q[1] + 6, q[2] + 6]);
            t.push([q[0] + 6, q[2] + 6, q[3] + 6]);
        }
        for i in 0..6 {
            let j = (i + 1) % 6;
            t.push([i, j, j + 6]);
            t.push([i, j + 6, i + 6]);
        }
        let p = process(
            "l",
            &RawMesh {
                vertices: v,
                triangles: t,
            },
            mat(),
            &ProcessOptions::default(),
        )
        .unwrap();
        assert!(
            p.watertight,
            "boundary {} nm {}",
            p.boundary_edges, p.non_manifold_edges
        );
        let vol = (0.08 * 0.02 + 0.02 * 0.06) * 0.03;
        assert!((p.volume - vol).abs() < 1e-9);
        assert!(!p.convex);
        assert!(p.hulls.len() >= 2, "{} hulls", p.hulls.len());
        let hv: f64 = p.hulls.iter().map(|h| h.volume).sum();
        assert!(hv > 0.8 * vol && hv < 1.5 * vol, "hulls {hv} vs {vol}");
    }
}
