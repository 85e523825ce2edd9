//! The grouping indices of one batch, computed on the CPU from the input points: they select
//! which points each layer combines and carry no gradient. Everything is flattened over the
//! batch (index `b · n + i`), so the model gathers with one `select` per layer.

use super::NetConfig;

/// What the model needs besides the point features; built by [`batch_indices`].
#[derive(Debug, Clone, PartialEq)]
pub struct BatchIndices {
    pub batch: usize,
    /// Points per example at each level: the input, then each SA layer's centroids.
    pub levels: Vec<usize>,
    /// Per SA layer: for each (example, centroid, neighbour) the flat index of the neighbour
    /// among the previous level's points, `[B·S·K]`.
    pub sa_group: Vec<Vec<i32>>,
    /// Per SA layer: the neighbour's position minus its centroid's, `[B·S·K·3]`.
    pub sa_rel: Vec<Vec<f32>>,
    /// Per FP layer (coarse to fine): the 3 nearest coarse points of each fine point, flat
    /// indices `[B·N·3]`, and their normalised inverse-square-distance weights.
    pub fp_idx: Vec<Vec<i32>>,
    pub fp_w: Vec<Vec<f32>>,
    /// The seeds, flat indices among the input points, `[B·M]`.
    pub seeds: Vec<i32>,
    /// Per (example, seed, neighbour): the flat index of a seed inside this seed's cylinder
    /// about its approach axis, `[B·M·K]`, and its coordinates in the seed's approach frame
    /// divided by the cylinder radius, `[B·M·K·3]`.
    pub cyl_idx: Vec<i32>,
    pub cyl_local: Vec<f32>,
}

/// One example as the indices see it: normalised points, seed indices, and per seed the
/// unit approach direction the grasp head is evaluated at.
pub struct IndexInput<'a> {
    pub points: &'a [[f32; 3]],
    pub seeds: &'a [u32],
    pub approach: &'a [[f32; 3]],
}

fn d2(a: [f32; 3], b: [f32; 3]) -> f32 {
    (a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)
}

/// The first `k` points (index order) within `r` of `c`, padded with the first one found.
fn ball(points: &[[f32; 3]], c: [f32; 3], r: f32, k: usize) -> Vec<u32> {
    let mut out = Vec::with_capacity(k);
    for (i, p) in points.iter().enumerate() {
        if d2(*p, c) < r * r {
            out.push(i as u32);
            if out.len() == k {
                break;
            }
        }
    }
    if out.is_empty() {
        // Only when the centroid is not one of the points: take the nearest.
        let nearest = (0..points.len())
            .min_by(|&a, &b| d2(points[a], c).total_cmp(&d2(points[b], c)))
            .unwrap_or(0);
        out.push(nearest as u32);
    }
    let first = out[0];
    out.resize(k, first);
    out
}

/// The approach frame: the approach `a`, then `b = a × z` (or `a × y` when `a` is vertical),
/// `c = a × b`.
pub fn approach_frame(a: [f32; 3]) -> [[f32; 3]; 3] {
    let cross = |u: [f32; 3], v: [f32; 3]| {
        [
            u[1] * v[2] - u[2] * v[1],
            u[2] * v[0] - u[0] * v[2],
            u[0] * v[1] - u[1] * v[0],
        ]
    };
    let norm = |u: [f32; 3]| {
        let n = (u[0] * u[0] + u[1] * u[1] + u[2] * u[2]).sqrt();
        [u[0] / n, u[1] / n, u[2] / n]
    };
    let mut b = cross(a, [0.0, 0.0, 1.0]);
    if b.iter().map(|x| x * x).sum::<f32>() < 1e-12 {
        b = cross(a, [0.0, 1.0, 0.0]);
    }
    let b = norm(b);
    [a, b, norm(cross(a, b))]
}

/// The grasp head's grouping for example `e` of a batch: for each seed, the flat indices of
/// the seeds inside its cylinder about `approach[seed]` (`[M·K]`, offset by `e·M`) and their
/// coordinates in the seed's approach frame divided by the cylinder radius (`[M·K·3]`).
pub fn cylinder(
    cfg: &NetConfig,
    points: &[[f32; 3]],
    seeds: &[u32],
    approach: &[[f32; 3]],
    e: usize,
) -> (Vec<i32>, Vec<f32>) {
    let k = cfg.cylinder_nsample;
    let mut idx = Vec::with_capacity(seeds.len() * k);
    let mut local_out = Vec::with_capacity(seeds.len() * k * 3);
    let seed_xyz: Vec<[f32; 3]> = seeds.iter().map(|&s| points[s as usize]).collect();
    let soff = (e * cfg.seeds) as i32;
    let r = cfg.cylinder_radius;
    for (s, c) in seed_xyz.iter().enumerate() {
        let [a, bb, cc] = approach_frame(approach[s]);
        let dot = |u: [f32; 3], v: [f32; 3]| u[0] * v[0] + u[1] * v[1] + u[2] * v[2];
        let mut hits: Vec<(usize, [f32; 3])> = Vec::with_capacity(k);
        for (i, p) in seed_xyz.iter().enumerate() {
            let d = [p[0] - c[0], p[1] - c[1], p[2] - c[2]];
            let local = [dot(a, d), dot(bb, d), dot(cc, d)];
            if local[1] * local[1] + local[2] * local[2] < r * r
                && local[0] > cfg.cylinder_hmin
                && local[0] < cfg.cylinder_hmax
            {
                hits.push((i, local));
                if hits.len() == k {
                    break;
                }
            }
        }
        // The seed itself is always inside (its offset is 0), so `hits` is not empty.
        let first = hits[0];
        hits.resize(k, first);
        for (i, l) in hits {
            idx.push(soff + i as i32);
            local_out.extend(l.map(|x| x / r));
        }
    }
    (idx, local_out)
}

/// Build the indices of a batch. Every example must have `cfg.points` points and
/// `cfg.seeds` seeds.
pub fn batch_indices(cfg: &NetConfig, examples: &[IndexInput]) -> BatchIndices {
    let b = examples.len();
    let mut levels = vec![cfg.points];
    levels.extend(cfg.sa.iter().map(|s| s.npoint));
    let mut out = BatchIndices {
        batch: b,
        levels: levels.clone(),
        sa_group: vec![Vec::new(); cfg.sa.len()],
        sa_rel: vec![Vec::new(); cfg.sa.len()],
        fp_idx: vec![Vec::new(); cfg.fp.len()],
        fp_w: vec![Vec::new(); cfg.fp.len()],
        seeds: Vec::with_capacity(b * cfg.seeds),
        cyl_idx: Vec::with_capacity(b * cfg.seeds * cfg.cylinder_nsample),
        cyl_local: Vec::with_capacity(b * cfg.seeds * cfg.cylinder_nsample * 3),
    };
    for (e, ex) in examples.iter().enumerate() {
        assert_eq!(ex.points.len(), cfg.points, "example {e}: points");
        assert_eq!(ex.seeds.len(), cfg.seeds, "example {e}: seeds");
        // Positions at each level.
        let mut xyz: Vec<Vec<[f32; 3]>> = vec![ex.points.to_vec()];
        for (l, sa) in cfg.sa.iter().enumerate() {
            let prev = &xyz[l];
            let (x, y, z): (Vec<f32>, Vec<f32>, Vec<f32>) = {
                let mut x = Vec::with_capacity(prev.len());
                let mut y = Vec::with_capacity(prev.len());
                let mut z = Vec::with_capacity(prev.len());
                for p in prev {
                    x.push(p[0]);
                    y.push(p[1]);
                    z.push(p[2]);
                }
                (x, y, z)
            };
            let picks = graspforge_stages::centres::fps(&x, &y, &z, sa.npoint, 0);
            let offset = (e * levels[l]) as i32;
            let mut next = Vec::with_capacity(sa.npoint);
            for &c in &picks {
                let cp = prev[c as usize];
                for j in ball(prev, cp, sa.radius, sa.nsample) {
                    let p = prev[j as usize];
                    out.sa_group[l].push(offset + j as i32);
                    out.sa_rel[l].extend([p[0] - cp[0], p[1] - cp[1], p[2] - cp[2]]);
                }
                next.push(cp);
            }
            xyz.push(next);
        }
        // Feature propagation, coarse to fine: FP j maps level L−j onto level L−j−1.
        let nl = cfg.sa.len();
        for j in 0..nl {
            let (coarse, fine) = (&xyz[nl - j], &xyz[nl - j - 1]);
            let offset = (e * levels[nl - j]) as i32;
            for p in fine {
                let mut best = [(f32::MAX, 0usize); 3];
                for (i, c) in coarse.iter().enumerate() {
                    let d = d2(*p, *c);
                    if d < best[2].0 {
                        best[2] = (d, i);
                        best.sort_by(|a, b| a.0.total_cmp(&b.0));
                    }
                }
                let w: Vec<f32> = best
                    .iter()
                    .map(|(d, _)| {
                        if *d == f32::MAX {
                            0.0
                        } else {
                            1.0 / d.max(1e-10)
                        }
                    })
                    .collect();
                let sum: f32 = w.iter().sum();
                for (k, (_, i)) in best.iter().enumerate() {
                    out.fp_idx[j].push(offset + *i as i32);
                    out.fp_w[j].push(w[k] / sum);
                }
            }
        }
        // Seeds, and each seed's cylinder over the seeds.
        let offset = (e * cfg.points) as i32;
        out.seeds
            .extend(ex.seeds.iter().map(|&s| offset + s as i32));
        let (idx, local) = cylinder(cfg, ex.points, ex.seeds, ex.approach, e);
        out.cyl_idx.extend(idx);
        out.cyl_local.extend(local);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ball_keeps_the_first_points_in_range_and_pads_with_the_first() {
        let pts = [
            [0.0, 0.0, 0.0],
            [5.0, 0.0, 0.0],
            [0.1, 0.0, 0.0],
            [0.2, 0.0, 0.0],
        ];
        assert_eq!(ball(&pts, [0.0; 3], 0.15, 4), [0, 2, 0, 0]);
        assert_eq!(ball(&pts, [0.0; 3], 1.0, 2), [0, 2]);
    }

    #[test]
    fn interpolation_weights_sum_to_one_and_the_frame_is_orthonormal() {
        let cfg = NetConfig::tiny();
        let pts: Vec<[f32; 3]> = (0..cfg.points)
            .map(|i| {
                let t = i as f32 * 0.37;
                [t.sin() * 0.5, t.cos() * 0.5, (t * 0.1).sin()]
            })
            .collect();
        let seeds: Vec<u32> = (0..cfg.seeds as u32).map(|s| s * 7).collect();
        let approach = vec![[0.0, 0.0, 1.0]; cfg.seeds];
        let ix = batch_indices(
            &cfg,
            &[IndexInput {
                points: &pts,
                seeds: &seeds,
                approach: &approach,
            }],
        );
        for w in ix.fp_w.iter().flat_map(|w| w.chunks(3)) {
            assert!((w.iter().sum::<f32>() - 1.0).abs() < 1e-5, "{w:?}");
        }
        assert_eq!(ix.sa_group[0].len(), 64 * 8);
        assert_eq!(ix.cyl_idx.len(), cfg.seeds * cfg.cylinder_nsample);
        for a in [[0.0, 0.0, 1.0], [0.6, 0.0, 0.8], [0.0, -1.0, 0.0]] {
            let f = approach_frame(a);
            for i in 0..3 {
                for j in 0..3 {
                    let d: f32 = (0..3).map(|k| f[i][k] * f[j][k]).sum();
                    assert!((d - if i == j { 1.0 } else { 0.0 }).abs() < 1e-5);
                }
            }
        }
    }
}
