//! Stage `centres`: grasp centres by exact farthest point sampling (FPS) over each object
//! instance's points in the scene's merged multi-view cloud. One shard per scene.
//!
//! FPS starts from the instance's first point in cloud order (deterministic) and repeatedly
//! picks the point farthest from all picks so far; ties go to the lowest index. The hot loop
//! keeps coordinates and running distances in separate f32 arrays (structure of arrays), so
//! the distance update vectorises, and finds the maximum with an 8-lane reduction; nothing is
//! allocated per pick.

use crate::names;
use std::collections::BTreeMap;

use arrow_array::{StringArray, UInt32Array};
use graspforge_pipeline::{
    ParamProblem, PlanContext, ShardContext, ShardOutput, ShardPlan, Stage, StageError, StageInfo,
};
use graspforge_schemas::{BatchBuilder, centres as schema, clouds as cschema};

use crate::clouds::{SceneClouds, Which};
use crate::common::arrays::fixed_f64;
use crate::common::bounds::Bounds;

pub const NAME: &str = names::CENTRES;

graspforge_pipeline::params! {
    pub struct CentresParams {
        /// Centres per object instance (all points if fewer; released: 300).
        pub per_object: u32 = 300, unit "count";
        /// Instances with fewer points than this get no centres.
        pub min_points: u32 = 1, unit "count";
    }
}

/// Exact FPS: indices of `k` picks (all points if fewer) from `start`.
pub fn fps(x: &[f32], y: &[f32], z: &[f32], k: usize, start: usize) -> Vec<u32> {
    let n = x.len();
    assert!(
        y.len() == n && z.len() == n,
        "coordinate arrays differ in length"
    );
    let k = k.min(n);
    let mut out = Vec::with_capacity(k);
    if k == 0 {
        return out;
    }
    let mut d = vec![f32::INFINITY; n];
    let mut cur = start.min(n - 1);
    for _ in 0..k {
        out.push(cur as u32);
        let (cx, cy, cz) = (x[cur], y[cur], z[cur]);
        // Update: a branch-free loop over equal-length slices, which the compiler vectorises.
        for (((di, xi), yi), zi) in d.iter_mut().zip(x).zip(y).zip(z) {
            let (dx, dy, dz) = (xi - cx, yi - cy, zi - cz);
            let dist = dx * dx + dy * dy + dz * dz;
            *di = di.min(dist);
        }
        cur = argmax(&d);
    }
    out
}

/// Index of the first maximum, by 8 independent lanes then a reduction.
fn argmax(d: &[f32]) -> usize {
    const L: usize = 8;
    let mut best = [f32::NEG_INFINITY; L];
    let mut idx = [0usize; L];
    let chunks = d.chunks_exact(L);
    let tail = chunks.remainder();
    for (c, chunk) in chunks.enumerate() {
        for j in 0..L {
            if chunk[j] > best[j] {
                best[j] = chunk[j];
                idx[j] = c * L + j;
            }
        }
    }
    let (mut bv, mut bi) = (f32::NEG_INFINITY, usize::MAX);
    for j in 0..L {
        if best[j] > bv || (best[j] == bv && idx[j] < bi) {
            bv = best[j];
            bi = idx[j];
        }
    }
    let base = d.len() - tail.len();
    for (j, v) in tail.iter().enumerate() {
        if *v > bv {
            bv = *v;
            bi = base + j;
        }
    }
    if bi == usize::MAX { 0 } else { bi }
}

/// The first maximum of (distance, point index) pairs: the greatest distance, and of equal
/// distances the lowest index, as [`fps`]'s scan finds it.
fn first_max(items: impl Iterator<Item = (f32, u32)>) -> (f32, u32) {
    items.fold((f32::NEG_INFINITY, u32::MAX), |best, (m, i)| {
        if m > best.0 || (m == best.0 && i < best.1) {
            (m, i)
        } else {
            best
        }
    })
}

/// Points per bucket of [`fps_bucketed`].
const BUCKET: usize = 128;
/// Buckets per group of [`fps_bucketed`].
const GROUP: usize = 16;

/// Exact FPS, the same picks as [`fps`], for large clouds: points are grouped into buckets of
/// at most `BUCKET` by a kd split (widest axis, median), each bucket keeping its bounding box
/// and its largest running distance. A pick updates only the buckets whose box comes closer to
/// it than their largest distance: for every other point the new distance is at least the box
/// distance, which is at least the point's running distance, so nothing there could change
/// (float rounding is monotone, so the bound holds as computed). Distances are computed as
/// [`fps`] computes them and ties go to the lowest index, so the picks are identical; late
/// picks touch a few buckets instead of every point. Buckets are visited in groups of `GROUP`
/// with the same test on the group's box and largest distance, so a pick looks at a few
/// groups' buckets instead of every bucket.
pub fn fps_bucketed(x: &[f32], y: &[f32], z: &[f32], k: usize, start: usize) -> Vec<u32> {
    let n = x.len();
    assert!(
        y.len() == n && z.len() == n,
        "coordinate arrays differ in length"
    );
    let k = k.min(n);
    if n <= 8 * BUCKET || k == 0 {
        return fps(x, y, z, k, start);
    }
    // kd split into buckets; each bucket's members in ascending index order. The split works
    // on packed copies of the points, so that every pass over a node reads memory in order.
    #[derive(Clone, Copy)]
    struct Packed {
        c: [f32; 3],
        i: u32,
    }
    let mut pts: Vec<Packed> = (0..n)
        .map(|i| Packed {
            c: [x[i], y[i], z[i]],
            i: i as u32,
        })
        .collect();
    let mut ranges = Vec::new();
    let mut todo = vec![(0usize, n)];
    while let Some((a, b)) = todo.pop() {
        let node = &mut pts[a..b];
        if b - a <= BUCKET {
            node.sort_unstable_by_key(|p| p.i);
            ranges.push((a, b));
            continue;
        }
        let mut span = Bounds::EMPTY;
        for p in node.iter() {
            span.grow(&Bounds::point(p.c));
        }
        let width = |axis: usize| span.max[axis] - span.min[axis];
        let axis = (0..3)
            .max_by(|&p, &q| width(p).total_cmp(&width(q)))
            .unwrap_or(0);
        let mid = (a + b) / 2;
        node.select_nth_unstable_by(mid - a, |p, q| {
            p.c[axis].total_cmp(&q.c[axis]).then(p.i.cmp(&q.i))
        });
        todo.push((mid, b));
        todo.push((a, mid));
    }
    ranges.sort_unstable();
    let order: Vec<u32> = pts.iter().map(|p| p.i).collect();
    let (bx, by, bz): (Vec<f32>, Vec<f32>, Vec<f32>) = (
        pts.iter().map(|p| p.c[0]).collect(),
        pts.iter().map(|p| p.c[1]).collect(),
        pts.iter().map(|p| p.c[2]).collect(),
    );
    drop(pts);
    struct Bucket {
        range: (usize, usize),
        bounds: Bounds,
        max: f32,
        /// Position (in bucket order) of the first point at `max`.
        arg: usize,
    }
    let mut buckets: Vec<Bucket> = ranges
        .iter()
        .map(|&(a, b)| {
            let mut bounds = Bounds::EMPTY;
            for i in a..b {
                bounds.grow(&Bounds::point([bx[i], by[i], bz[i]]));
            }
            Bucket {
                range: (a, b),
                bounds,
                max: f32::INFINITY,
                arg: a,
            }
        })
        .collect();
    // Groups of `GROUP` consecutive buckets (neighbours in the kd order, so mostly a
    // subtree's leaves), each with the union of their boxes and the best of their maxima: a group whose
    // box is no closer to a pick than its best maximum holds no bucket that could change.
    struct Group {
        buckets: (usize, usize),
        bounds: Bounds,
        max: f32,
        /// The point (original index) of the group's first maximum.
        idx: u32,
    }
    let mut groups: Vec<Group> = (0..buckets.len())
        .step_by(GROUP)
        .map(|a| {
            let b = (a + GROUP).min(buckets.len());
            let mut bounds = Bounds::EMPTY;
            for bk in &buckets[a..b] {
                bounds.grow(&bk.bounds);
            }
            // Every distance is still infinite, so this is the group's lowest index: a group
            // whose gap overflows to infinity is skipped even by the first pick.
            let (max, idx) = first_max(buckets[a..b].iter().map(|bk| (bk.max, order[bk.arg])));
            Group {
                buckets: (a, b),
                bounds,
                max,
                idx,
            }
        })
        .collect();
    let mut d = vec![f32::INFINITY; n];
    let mut out = Vec::with_capacity(k);
    let mut cur = start.min(n - 1);
    for _ in 0..k {
        out.push(cur as u32);
        let c = [x[cur], y[cur], z[cur]];
        for g in groups.iter_mut() {
            if g.bounds.gap(c) >= g.max {
                continue;
            }
            let members = &mut buckets[g.buckets.0..g.buckets.1];
            for bk in members.iter_mut() {
                if bk.bounds.gap(c) < bk.max {
                    let (a, b) = bk.range;
                    for (((di, xi), yi), zi) in d[a..b]
                        .iter_mut()
                        .zip(&bx[a..b])
                        .zip(&by[a..b])
                        .zip(&bz[a..b])
                    {
                        let (dx, dy, dz) = (xi - c[0], yi - c[1], zi - c[2]);
                        *di = di.min(dx * dx + dy * dy + dz * dz);
                    }
                    let j = a + argmax(&d[a..b]);
                    bk.max = d[j];
                    bk.arg = j;
                }
            }
            (g.max, g.idx) = first_max(members.iter().map(|bk| (bk.max, order[bk.arg])));
        }
        cur = first_max(groups.iter().map(|g| (g.max, g.idx))).1 as usize;
    }
    out
}

/// The textbook O(N·K) algorithm, kept plain as the reference the fast one must equal.
pub fn fps_reference(p: &[[f32; 3]], k: usize, start: usize) -> Vec<u32> {
    let n = p.len();
    let k = k.min(n);
    let mut picks = Vec::new();
    let mut d = vec![f32::INFINITY; n];
    let mut cur = start.min(n.saturating_sub(1));
    while picks.len() < k {
        picks.push(cur as u32);
        let mut best = 0;
        for i in 0..n {
            let (dx, dy, dz) = (
                p[i][0] - p[cur][0],
                p[i][1] - p[cur][1],
                p[i][2] - p[cur][2],
            );
            let dist = dx * dx + dy * dy + dz * dz;
            if dist < d[i] {
                d[i] = dist;
            }
            if d[i] > d[best] {
                best = i;
            }
        }
        cur = best;
    }
    picks
}

pub struct Centres;

impl Stage for Centres {
    type Params = CentresParams;

    /// The stage's static facts, in one place.
    const INFO: StageInfo = StageInfo {
        name: NAME,
        version: 1,
        description: "Pick grasp centres per object instance by exact farthest point sampling on the merged multi-view cloud.",
        inputs: &[names::CLOUDS],
        optional_inputs: &[],
        tables: &[schema::centres],
        item_unit: None,
    };

    fn check(&self, p: &CentresParams) -> Result<(), ParamProblem> {
        if p.per_object == 0 {
            return Err(ParamProblem {
                path: "per_object".into(),
                message: "must be ≥ 1".into(),
            });
        }
        Ok(())
    }
    fn plan(&self, _p: &CentresParams, ctx: &PlanContext) -> Result<Vec<ShardPlan>, StageError> {
        Ok(ctx
            .upstream(crate::names::CLOUDS)?
            .iter()
            .map(|c| ShardPlan {
                id: c.id.clone(),
                fingerprint: None,
                reads: vec![(crate::names::CLOUDS.to_string(), c.id.clone())],
                data: serde_json::Value::Null,
            })
            .collect())
    }
    fn run_shard(
        &self,
        p: &CentresParams,
        shard: &ShardPlan,
        ctx: &ShardContext,
    ) -> Result<ShardOutput, StageError> {
        let mut out = ShardOutput::default();
        // The merged multi-view cloud is cloud 0 of kind `mv`; no single view is read.
        let clouds = SceneClouds::open(ctx.inputs, &shard.id, Which::Mv)?;
        let mv = match clouds.meta(0) {
            Some(_) => {
                let c = clouds.points(0)?;
                Some((c.points, c.normals, c.instance_ids))
            }
            None => None,
        };
        let Some((pts, nrm, ids)) = mv else {
            if ctx
                .inputs
                .read(crate::names::CLOUDS, &shard.id, cschema::CLOUDS)?
                .iter()
                .all(|b| b.num_rows() == 0)
            {
                // The scene or its clouds were rejected upstream; nothing to sample.
                out.rejects.push(graspforge_pipeline::Reject {
                    item: shard.id.clone(),
                    file: None,
                    field: None,
                    reason: "no_cloud".into(),
                    detail: format!("scene {} has no clouds (rejected upstream)", shard.id),
                });
                return Ok(out);
            }
            return Err(StageError::new(format!(
                "scene {}: no merged multi-view cloud (clouds.mv = false?)",
                shard.id
            )));
        };
        let mut by_instance: BTreeMap<u32, Vec<u32>> = BTreeMap::new();
        for (i, id) in ids.iter().enumerate() {
            if *id != 0 {
                by_instance.entry(*id).or_default().push(i as u32);
            }
        }
        let (mut inst_col, mut cid_col, mut pidx_col, mut pos, mut nor) =
            (vec![], vec![], vec![], vec![], vec![]);
        let (mut x, mut y, mut z) = (Vec::new(), Vec::new(), Vec::new());
        for (inst, members) in &by_instance {
            if members.len() < p.min_points as usize {
                continue;
            }
            x.clear();
            y.clear();
            z.clear();
            for &m in members {
                let m = m as usize * 3;
                x.push(pts[m]);
                y.push(pts[m + 1]);
                z.push(pts[m + 2]);
            }
            for (c, pick) in fps_bucketed(&x, &y, &z, p.per_object as usize, 0)
                .into_iter()
                .enumerate()
            {
                let g = members[pick as usize] as usize;
                inst_col.push(*inst);
                cid_col.push(c as u32);
                pidx_col.push(g as u32);
                pos.push([
                    pts[3 * g] as f64,
                    pts[3 * g + 1] as f64,
                    pts[3 * g + 2] as f64,
                ]);
                nor.push([
                    nrm[3 * g] as f64,
                    nrm[3 * g + 1] as f64,
                    nrm[3 * g + 2] as f64,
                ]);
            }
        }
        out.metrics.insert("centres".into(), cid_col.len() as f64);
        out.metrics
            .insert("instances".into(), by_instance.len() as f64);
        let n = cid_col.len();
        let b = BatchBuilder::new(&schema::centres())
            .col("scene_id", StringArray::from(vec![shard.id.as_str(); n]))?
            .col("instance_id", UInt32Array::from(inst_col))?
            .col("centre_id", UInt32Array::from(cid_col))?
            .col("point_index", UInt32Array::from(pidx_col))?
            .array("position", fixed_f64(pos.iter().map(|v| Some(&v[..])), 3))?
            .array("normal", fixed_f64(nor.iter().map(|v| Some(&v[..])), 3))?
            .finish()?;
        out.tables.insert(schema::CENTRES.into(), vec![b]);
        Ok(out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    fn cloud(n: usize, seed: u64) -> Vec<[f32; 3]> {
        let mut r = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        (0..n)
            .map(|_| {
                [
                    r.random_range(-0.1..0.1),
                    r.random_range(-0.1..0.1),
                    r.random_range(0.0..0.1),
                ]
            })
            .collect()
    }

    fn soa(p: &[[f32; 3]]) -> (Vec<f32>, Vec<f32>, Vec<f32>) {
        (
            p.iter().map(|q| q[0]).collect(),
            p.iter().map(|q| q[1]).collect(),
            p.iter().map(|q| q[2]).collect(),
        )
    }

    #[test]
    fn fast_fps_equals_the_textbook_algorithm() {
        for (n, k, seed) in [
            (1, 1, 0),
            (7, 3, 1),
            (8, 8, 2),
            (9, 20, 3),
            (1000, 100, 4),
            (5003, 300, 5),
            (20_000, 64, 6),
        ] {
            let p = cloud(n, seed);
            let (x, y, z) = soa(&p);
            for start in [0, n / 2] {
                assert_eq!(
                    fps(&x, &y, &z, k, start),
                    fps_reference(&p, k, start),
                    "n {n} k {k} start {start}"
                );
            }
        }
    }

    /// The bucketed FPS picks exactly what the flat one picks, on uniform clouds, on a
    /// surface (a sphere's shell, the shape of an object's cloud), and on a grid full of
    /// equal distances and duplicates.
    #[test]
    fn bucketed_fps_equals_the_flat_one() {
        let shell: Vec<[f32; 3]> = cloud(30_000, 11)
            .into_iter()
            .map(|p| {
                let r = (p[0] * p[0] + p[1] * p[1] + (p[2] - 0.05) * (p[2] - 0.05)).sqrt();
                [p[0] / r * 0.05, p[1] / r * 0.05, (p[2] - 0.05) / r * 0.05]
            })
            .collect();
        let mut grid = Vec::new();
        for i in 0..40 {
            for j in 0..40 {
                grid.push([i as f32 * 0.01, j as f32 * 0.01, (i % 3) as f32 * 0.01]);
            }
        }
        grid.extend(grid.clone());
        // Half the points 1e20 m away: squared gaps overflow to infinity, so even the first
        // pick skips those buckets and groups.
        let far: Vec<[f32; 3]> = cloud(4096, 6)
            .into_iter()
            .enumerate()
            .map(|(i, p)| {
                if i % 2 == 1 {
                    [p[0] + 1e20, p[1], p[2]]
                } else {
                    p
                }
            })
            .collect();
        // Many groups of duplicates, and more picks than distinct points: the last picks tie
        // at distance 0 across groups.
        let mut cube = Vec::new();
        for i in 0..16 {
            for j in 0..16 {
                for l in 0..16 {
                    cube.push([i as f32 * 0.01, j as f32 * 0.01, l as f32 * 0.01]);
                }
            }
        }
        cube.extend(cube.clone());
        for (name, p, k) in [
            ("uniform", cloud(20_000, 4), 300),
            ("short-last-group", cloud(2056, 7), 200),
            ("far", far, 64),
            ("cube-duplicates", cube, 4200),
            ("uniform-small-k", cloud(5_000, 5), 7),
            ("shell", shell, 1000),
            ("grid", grid, 2000),
        ] {
            let (x, y, z) = soa(&p);
            for start in [0, p.len() / 3] {
                assert_eq!(
                    fps_bucketed(&x, &y, &z, k, start),
                    fps(&x, &y, &z, k, start),
                    "{name} start {start}"
                );
            }
        }
    }

    #[test]
    fn ties_and_duplicates_follow_the_reference() {
        // A grid has many equal distances; duplicates make zeros.
        let mut p = Vec::new();
        for i in 0..10 {
            for j in 0..10 {
                p.push([i as f32 * 0.01, j as f32 * 0.01, 0.0]);
            }
        }
        p.extend(p.clone());
        let (x, y, z) = soa(&p);
        assert_eq!(fps(&x, &y, &z, 150, 0), fps_reference(&p, 150, 0));
        // Picks are spread: the first two are the farthest pair from the start.
        let picks = fps(&x, &y, &z, 2, 0);
        assert_eq!(p[picks[1] as usize], [9.0 * 0.01, 9.0 * 0.01, 0.0]);
    }

    #[test]
    fn fewer_points_than_k_gives_every_point_once() {
        let p = cloud(50, 9);
        let (x, y, z) = soa(&p);
        let mut picks = fps(&x, &y, &z, 300, 0);
        assert_eq!(picks.len(), 50);
        picks.sort();
        picks.dedup();
        assert_eq!(picks.len(), 50);
    }
}
