//! The built-in procedural object set: boxes, cylinders, spheres, capsules, cones, tori,
//! ellipsoids and "adversarial" unions of random convex pieces, each sized to be graspable by
//! a two-finger gripper (smallest width about 2–7 cm, largest extent at most about 20 cm) and
//! given a difficulty level. Every mesh is closed, consistently oriented and indexed.
//!
//! An object's shape comes from its own seed only, so object `n` is the same whatever the
//! set's size.

use parry3d::math::Vector as Vec3;
use parry3d::query::{Ray, RayCast};
use parry3d::shape::ConvexPolyhedron;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::mesh::RawMesh;

/// Bump when a generator's output changes for the same spec.
pub const GENERATOR_VERSION: u32 = 1;

pub const KINDS: &[&str] = &[
    "box",
    "cylinder",
    "sphere",
    "capsule",
    "cone",
    "torus",
    "ellipsoid",
    "adversarial",
];

/// A generated object's full description: what the mesh is made from.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Spec {
    pub kind: String,
    pub level: u8,
    /// Kind-specific sizes in metres (see `draw`).
    pub dims: Vec<f64>,
    /// For `adversarial`: each piece's points (metres).
    pub pieces: Vec<Vec<[f64; 3]>>,
    pub generator_version: u32,
}

pub fn level_of(kind: &str) -> u8 {
    match kind {
        "box" | "cylinder" => 1,
        "sphere" | "capsule" | "ellipsoid" => 2,
        "cone" | "torus" => 3,
        _ => 4,
    }
}

/// Draw the spec of one object of `kind` from `seed`.
pub fn draw(kind: &str, seed: u64) -> Option<Spec> {
    let mut r = ChaCha8Rng::seed_from_u64(seed);
    let mut u = |a: f64, b: f64| r.random_range(a..b);
    let dims = match kind {
        // half extents
        "box" => vec![u(0.01, 0.035), u(0.01, 0.06), u(0.01, 0.075)],
        // radius, half height
        "cylinder" => vec![u(0.01, 0.035), u(0.015, 0.09)],
        "sphere" => vec![u(0.012, 0.035)],
        // radius, half length of the axis segment
        "capsule" => vec![u(0.01, 0.03), u(0.01, 0.07)],
        // base radius, height
        "cone" => vec![u(0.015, 0.035), u(0.04, 0.15)],
        // major radius, minor radius
        "torus" => vec![u(0.025, 0.06), u(0.007, 0.015)],
        // semi-axes
        "ellipsoid" => vec![u(0.012, 0.035), u(0.015, 0.05), u(0.015, 0.08)],
        "adversarial" => vec![],
        _ => return None,
    };
    let mut pieces = Vec::new();
    if kind == "adversarial" {
        let n = r.random_range(3..=5);
        for _ in 0..n {
            let c = [
                r.random_range(-0.03..0.03),
                r.random_range(-0.03..0.03),
                r.random_range(-0.04..0.04),
            ];
            let half = [
                r.random_range(0.008..0.03),
                r.random_range(0.008..0.03),
                r.random_range(0.008..0.04),
            ];
            let m = r.random_range(8..=14);
            let mut pts: Vec<[f64; 3]> = (0..m)
                .map(|_| {
                    [
                        c[0] + r.random_range(-half[0]..half[0]),
                        c[1] + r.random_range(-half[1]..half[1]),
                        c[2] + r.random_range(-half[2]..half[2]),
                    ]
                })
                .collect();
            // A small tetrahedron at the origin keeps the origin strictly inside every piece,
            // so the union is star-shaped about it.
            let e = 0.004;
            pts.extend([[e, e, e], [-e, -e, e], [-e, e, -e], [e, -e, -e]]);
            pieces.push(pts);
        }
    }
    Some(Spec {
        kind: kind.to_string(),
        level: level_of(kind),
        dims,
        pieces,
        generator_version: GENERATOR_VERSION,
    })
}

/// The mesh of a spec.
pub fn mesh(spec: &Spec) -> RawMesh {
    let d = &spec.dims;
    let seg = 32;
    let mut m = match spec.kind.as_str() {
        "box" => cuboid(d[0], d[1], d[2]),
        "cylinder" => revolve(
            &[(0.0, -d[1]), (d[0], -d[1]), (d[0], d[1]), (0.0, d[1])],
            seg,
        ),
        "cone" => revolve(&[(0.0, 0.0), (d[0], 0.0), (0.0, d[1])], seg),
        "sphere" => revolve(&arc(d[0], 0.0, 0.0, std::f64::consts::PI, 16), seg),
        "ellipsoid" => {
            let mut m = revolve(&arc(1.0, 0.0, 0.0, std::f64::consts::PI, 16), seg);
            for v in m.vertices.iter_mut() {
                *v = [v[0] * d[0], v[1] * d[1], v[2] * d[2]];
            }
            m
        }
        "capsule" => {
            let (r, h) = (d[0], d[1]);
            let mut prof = arc(r, 0.0, -h, std::f64::consts::FRAC_PI_2, 8);
            prof.extend(arc_upper(r, h, 8));
            revolve(&prof, seg)
        }
        "torus" => torus(d[0], d[1], 32, 16),
        _ => star_union(&spec.pieces, 3),
    };
    orient_outward(&mut m);
    m
}

/// Profile points from the bottom pole (angle 0 = straight down) up to `span` radians.
fn arc(r: f64, cx: f64, cz: f64, span: f64, steps: usize) -> Vec<(f64, f64)> {
    (0..=steps)
        .map(|i| {
            let a = span * i as f64 / steps as f64;
            (cx + r * a.sin(), cz - r * a.cos())
        })
        .collect()
}

/// Upper hemisphere of a capsule: from the equator at z = h (exclusive of the lower arc's end)
/// up to the top pole.
fn arc_upper(r: f64, h: f64, steps: usize) -> Vec<(f64, f64)> {
    (0..=steps)
        .map(|i| {
            let a = std::f64::consts::FRAC_PI_2 * i as f64 / steps as f64;
            (r * a.cos(), h + r * a.sin())
        })
        .collect()
}

/// A closed box of half extents (hx, hy, hz) centred at the origin: 8 vertices, 12 outward
/// triangles.
pub fn cuboid(hx: f64, hy: f64, hz: f64) -> RawMesh {
    let v = (0..8)
        .map(|i| {
            [
                if i & 1 == 0 { -hx } else { hx },
                if i & 2 == 0 { -hy } else { hy },
                if i & 4 == 0 { -hz } else { hz },
            ]
        })
        .collect();
    let t = vec![
        [0, 2, 1],
        [1, 2, 3],
        [4, 5, 6],
        [5, 7, 6],
        [0, 1, 4],
        [1, 5, 4],
        [2, 6, 3],
        [3, 6, 7],
        [0, 4, 2],
        [2, 4, 6],
        [1, 3, 5],
        [3, 7, 5],
    ];
    RawMesh {
        vertices: v,
        triangles: t,
    }
}

/// Revolve a profile (radius, z) about the z axis. The first and last profile points must lie
/// on the axis (radius 0): they become single pole vertices.
fn revolve(profile: &[(f64, f64)], seg: usize) -> RawMesh {
    let mut v = vec![[0.0, 0.0, profile[0].1]];
    let rings = &profile[1..profile.len() - 1];
    for &(r, z) in rings {
        for s in 0..seg {
            let a = 2.0 * std::f64::consts::PI * s as f64 / seg as f64;
            v.push([r * a.cos(), r * a.sin(), z]);
        }
    }
    let top = v.len() as i64;
    v.push([0.0, 0.0, profile[profile.len() - 1].1]);
    let ring = |k: usize, s: usize| (1 + k * seg + s % seg) as i64;
    let mut t = Vec::new();
    for s in 0..seg {
        t.push([0, ring(0, s + 1), ring(0, s)]);
    }
    for k in 0..rings.len().saturating_sub(1) {
        for s in 0..seg {
            t.push([ring(k, s), ring(k, s + 1), ring(k + 1, s + 1)]);
            t.push([ring(k, s), ring(k + 1, s + 1), ring(k + 1, s)]);
        }
    }
    let last = rings.len() - 1;
    for s in 0..seg {
        t.push([top, ring(last, s), ring(last, s + 1)]);
    }
    RawMesh {
        vertices: v,
        triangles: t,
    }
}

/// A torus of major radius `big` and tube radius `small`: nu × nv quads, 2·nu·nv triangles.
pub fn torus(big: f64, small: f64, nu: usize, nv: usize) -> RawMesh {
    let mut v = Vec::new();
    for i in 0..nu {
        let u = 2.0 * std::f64::consts::PI * i as f64 / nu as f64;
        for j in 0..nv {
            let w = 2.0 * std::f64::consts::PI * j as f64 / nv as f64;
            let r = big + small * w.cos();
            v.push([r * u.cos(), r * u.sin(), small * w.sin()]);
        }
    }
    let id = |i: usize, j: usize| ((i % nu) * nv + j % nv) as i64;
    let mut t = Vec::new();
    for i in 0..nu {
        for j in 0..nv {
            t.push([id(i, j), id(i + 1, j), id(i + 1, j + 1)]);
            t.push([id(i, j), id(i + 1, j + 1), id(i, j + 1)]);
        }
    }
    RawMesh {
        vertices: v,
        triangles: t,
    }
}

/// The union of convex pieces that all contain the origin is star-shaped about it: its
/// boundary in direction d lies at the largest exit distance over the pieces. Sample that on
/// an icosphere.
fn star_union(pieces: &[Vec<[f64; 3]>], subdivisions: usize) -> RawMesh {
    let shapes: Vec<ConvexPolyhedron> = pieces
        .iter()
        .filter_map(|p| {
            let pts: Vec<Vec3> = p
                .iter()
                .map(|q| Vec3::new(q[0] as f32, q[1] as f32, q[2] as f32))
                .collect();
            ConvexPolyhedron::from_convex_hull(&pts)
        })
        .collect();
    let mut m = icosphere(subdivisions);
    for v in m.vertices.iter_mut() {
        let dir = Vec3::new(v[0] as f32, v[1] as f32, v[2] as f32);
        let ray = Ray::new(Vec3::ZERO, dir);
        let r = shapes
            .iter()
            .filter_map(|s| s.cast_local_ray(&ray, 1.0, false))
            .fold(0.004f32, f32::max) as f64;
        *v = [v[0] * r, v[1] * r, v[2] * r];
    }
    m
}

fn icosphere(subdivisions: usize) -> RawMesh {
    let p = (1.0 + 5f64.sqrt()) / 2.0;
    let mut v: Vec<[f64; 3]> = vec![
        [-1.0, p, 0.0],
        [1.0, p, 0.0],
        [-1.0, -p, 0.0],
        [1.0, -p, 0.0],
        [0.0, -1.0, p],
        [0.0, 1.0, p],
        [0.0, -1.0, -p],
        [0.0, 1.0, -p],
        [p, 0.0, -1.0],
        [p, 0.0, 1.0],
        [-p, 0.0, -1.0],
        [-p, 0.0, 1.0],
    ];
    let mut t: Vec<[i64; 3]> = vec![
        [0, 11, 5],
        [0, 5, 1],
        [0, 1, 7],
        [0, 7, 10],
        [0, 10, 11],
        [1, 5, 9],
        [5, 11, 4],
        [11, 10, 2],
        [10, 7, 6],
        [7, 1, 8],
        [3, 9, 4],
        [3, 4, 2],
        [3, 2, 6],
        [3, 6, 8],
        [3, 8, 9],
        [4, 9, 5],
        [2, 4, 11],
        [6, 2, 10],
        [8, 6, 7],
        [9, 8, 1],
    ];
    let unit = |a: [f64; 3]| {
        let n = (a[0] * a[0] + a[1] * a[1] + a[2] * a[2]).sqrt();
        [a[0] / n, a[1] / n, a[2] / n]
    };
    for x in v.iter_mut() {
        *x = unit(*x);
    }
    for _ in 0..subdivisions {
        let mut mid = std::collections::BTreeMap::new();
        let mut next = Vec::new();
        let mut midpoint = |a: i64, b: i64, v: &mut Vec<[f64; 3]>| -> i64 {
            *mid.entry((a.min(b), a.max(b))).or_insert_with(|| {
                let (pa, pb) = (v[a as usize], v[b as usize]);
                v.push(unit([
                    (pa[0] + pb[0]) / 2.0,
                    (pa[1] + pb[1]) / 2.0,
                    (pa[2] + pb[2]) / 2.0,
                ]));
                v.len() as i64 - 1
            })
        };
        for [a, b, c] in t {
            let ab = midpoint(a, b, &mut v);
            let bc = midpoint(b, c, &mut v);
            let ca = midpoint(c, a, &mut v);
            next.extend([[a, ab, ca], [b, bc, ab], [c, ca, bc], [ab, bc, ca]]);
        }
        t = next;
    }
    RawMesh {
        vertices: v,
        triangles: t,
    }
}

fn orient_outward(m: &mut RawMesh) {
    let tris: Vec<[u32; 3]> = m.triangles.iter().map(|t| t.map(|i| i as u32)).collect();
    if crate::process::signed_volume(&m.vertices, &tris, [0.0; 3]) < 0.0 {
        for t in m.triangles.iter_mut() {
            t.swap(1, 2);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::process::{Material, ProcessOptions, process};

    #[test]
    fn every_kind_is_closed_graspable_and_deterministic() {
        for (i, kind) in KINDS.iter().enumerate() {
            for seed in 0..6u64 {
                let spec = draw(kind, seed * 31 + i as u64).unwrap();
                assert_eq!(spec, draw(kind, seed * 31 + i as u64).unwrap());
                let raw = mesh(&spec);
                let p = process(
                    kind,
                    &raw,
                    Material {
                        scale: 1.0,
                        density: 500.0,
                    },
                    &ProcessOptions::default(),
                )
                .unwrap_or_else(|e| panic!("{kind} seed {seed}: {e}"));
                assert!(
                    p.watertight,
                    "{kind}: boundary {} non-manifold {}",
                    p.boundary_edges, p.non_manifold_edges
                );
                assert!(!p.flipped, "{kind} generated inside out");
                let mut e = p.extents;
                e.sort_by(f64::total_cmp);
                assert!(
                    e[0] >= 0.01 && e[0] <= 0.075,
                    "{kind}: smallest extent {}",
                    e[0]
                );
                assert!(e[2] <= 0.21, "{kind}: largest extent {}", e[2]);
                assert!((1..=4).contains(&spec.level));
            }
        }
    }

    #[test]
    fn analytic_volumes_match() {
        let o = ProcessOptions::default();
        let m = Material {
            scale: 1.0,
            density: 1.0,
        };
        let s = Spec {
            kind: "sphere".into(),
            level: 2,
            dims: vec![0.03],
            pieces: vec![],
            generator_version: 1,
        };
        let v = process("s", &mesh(&s), m, &o).unwrap().volume;
        let exact = 4.0 / 3.0 * std::f64::consts::PI * 0.03f64.powi(3);
        assert!((v - exact).abs() / exact < 0.03, "sphere {v} vs {exact}");
        let c = Spec {
            kind: "cylinder".into(),
            level: 1,
            dims: vec![0.02, 0.05],
            pieces: vec![],
            generator_version: 1,
        };
        let v = process("c", &mesh(&c), m, &o).unwrap().volume;
        let exact = std::f64::consts::PI * 0.02f64.powi(2) * 0.1;
        assert!((v - exact).abs() / exact < 0.01, "cylinder {v} vs {exact}");
        let t = Spec {
            kind: "torus".into(),
            level: 3,
            dims: vec![0.04, 0.01],
            pieces: vec![],
            generator_version: 1,
        };
        let p = process("t", &mesh(&t), m, &o).unwrap();
        let exact = 2.0 * std::f64::consts::PI.powi(2) * 0.04 * 0.01f64.powi(2);
        assert!(
            (p.volume - exact).abs() / exact < 0.05,
            "torus {} vs {exact}",
            p.volume
        );
        assert!(!p.convex && p.hulls.len() > 1);
    }
}
