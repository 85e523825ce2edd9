//! One scene's training targets, read from its `centres` and `scores` shards: the grasp
//! centres with their normalised GCS, the released loader's approach targets per (centre,
//! approach class), and the grasp targets per candidate, each with a `known` mask (an
//! unknown score is never a 0). The `export --training` view and the `train` stage both build
//! their examples from this, so an external trainer and the built-in one see the same
//! targets.

use std::collections::HashMap;

use arrow_array::types::{Float32Type, UInt8Type, UInt16Type};
use graspforge_pipeline::{InputReader, StageError};
use graspforge_schemas::{centres as ce, scores as sc};
use rand::SeedableRng;
use rand::seq::index::sample;
use rand_chacha::ChaCha8Rng;

use crate::columns::Rows;

/// Per (centre, approach class): the released loader's ADS, normalised over the centre's
/// directions (two directions in one class: the larger), its binary target, and whether it is
/// known. Pairs not listed score 0.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ApproachTargets {
    /// Index into `SceneTargets::centres`.
    pub centre: Vec<u32>,
    pub class: Vec<u16>,
    /// 0 where `known` is 0.
    pub score: Vec<f32>,
    pub binary: Vec<u8>,
    pub known: Vec<u8>,
}

/// Per candidate that did not fail collision (a collision failure is a known 0 and is not
/// listed): its centre, class, angle and depth indices, IGS, and whether the IGS is known.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct GraspTargets {
    pub centre: Vec<u32>,
    pub class: Vec<u16>,
    pub angle: Vec<u8>,
    pub depth: Vec<u8>,
    /// 1 success, 0 failure; 0 where `known` is 0.
    pub igs: Vec<u8>,
    pub known: Vec<u8>,
}

/// One scene's targets.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct SceneTargets {
    /// Grasp centres, world frame, m.
    pub centres: Vec<[f32; 3]>,
    /// Object instance per centre.
    pub instances: Vec<u32>,
    /// Normalised GCS per centre (0 where unknown) and whether it is known.
    pub gcs: Vec<f32>,
    pub gcs_known: Vec<u8>,
    /// (instance, centre id) → index into `centres`.
    pub index: HashMap<(u32, u32), u32>,
    pub approach: ApproachTargets,
    pub grasp: GraspTargets,
}

/// Read one scene's targets from its `centres` and `scores` shards.
pub fn scene_targets(inputs: &dyn InputReader, scene: &str) -> Result<SceneTargets, StageError> {
    let mut t = SceneTargets::default();
    let mut gcs_of: HashMap<(u32, u32), Option<f32>> = HashMap::new();
    for b in inputs.read(crate::names::SCORES, scene, sc::CENTRE_SCORES)? {
        let r = Rows::new(sc::CENTRE_SCORES, &b);
        use arrow_array::Array;
        use arrow_array::cast::AsArray;
        let g = b
            .column_by_name("gcs_normalised")
            .ok_or_else(|| StageError::new("centre_scores: no gcs_normalised"))?
            .as_primitive::<arrow_array::types::Float64Type>()
            .clone();
        for i in 0..r.len() {
            let v = (!g.is_null(i)).then(|| g.value(i) as f32);
            gcs_of.insert((r.u32("instance_id", i)?, r.u32("centre_id", i)?), v);
        }
    }
    for b in inputs.read(crate::names::CENTRES, scene, ce::CENTRES)? {
        let r = Rows::new(ce::CENTRES, &b);
        for i in 0..r.len() {
            let k = (r.u32("instance_id", i)?, r.u32("centre_id", i)?);
            let p = r.f64s("position", i)?.unwrap_or_default();
            t.index.insert(k, t.centres.len() as u32);
            t.centres.push([p[0] as f32, p[1] as f32, p[2] as f32]);
            t.instances.push(k.0);
            let g = gcs_of.get(&k).copied().flatten();
            t.gcs.push(g.unwrap_or(0.0));
            t.gcs_known.push(g.is_some() as u8);
        }
    }
    // The released loader's ADS per (centre, direction), to (centre, class): where two
    // directions of a centre share a class, the larger score (and binary: either) is the
    // class's target; a pair with an unknown score is listed with known = 0.
    let mut per_class: std::collections::BTreeMap<(u32, u16), (Option<f32>, bool)> =
        Default::default();
    for b in inputs.read(crate::names::SCORES, scene, sc::DIRECTION_SCORES)? {
        let r = Rows::new(sc::DIRECTION_SCORES, &b);
        for i in 0..r.len() {
            let k = (r.u32("instance_id", i)?, r.u32("centre_id", i)?);
            let Some(&c) = t.index.get(&k) else { continue };
            let n = r.opt_f64("ads_released_normalised", i)?.map(|x| x as f32);
            let bin = r.opt_bool("ads_binary", i)? == Some(true);
            // Known only if every direction of the class is: an unknown one might be larger.
            let e = per_class
                .entry((c, r.u16("approach_class", i)?))
                .or_insert((n, bin));
            e.0 = match (e.0, n) {
                (Some(a), Some(b)) => Some(a.max(b)),
                _ => None,
            };
            e.1 |= bin;
        }
    }
    for ((c, class), (n, bin)) in per_class {
        t.approach.centre.push(c);
        t.approach.class.push(class);
        t.approach.score.push(n.unwrap_or(0.0));
        t.approach.binary.push(bin as u8);
        t.approach.known.push(n.is_some() as u8);
    }
    for b in inputs.read(crate::names::SCORES, scene, sc::GRASP_SCORES)? {
        let r = Rows::new(sc::GRASP_SCORES, &b);
        use arrow_array::Array;
        use arrow_array::cast::AsArray;
        let igs = b
            .column_by_name("igs")
            .ok_or_else(|| StageError::new("grasp_scores: no igs"))?
            .as_primitive::<UInt8Type>()
            .clone();
        let q = b
            .column_by_name("collision_quality")
            .ok_or_else(|| StageError::new("grasp_scores: no collision_quality"))?
            .as_primitive::<Float32Type>()
            .clone();
        let cls = b
            .column_by_name("approach_class")
            .ok_or_else(|| StageError::new("grasp_scores: no approach_class"))?
            .as_primitive::<UInt16Type>()
            .clone();
        for i in 0..r.len() {
            // Every grasp but the collision failures (a known 0, so unlisted): the simulated
            // with their label, the unknown (passed but not simulated, or never checked)
            // with known = 0.
            if !q.is_null(i) && q.value(i) < 1.0 {
                continue;
            }
            let k = (r.u32("instance_id", i)?, r.u32("centre_id", i)?);
            let Some(&c) = t.index.get(&k) else { continue };
            t.grasp.centre.push(c);
            t.grasp.class.push(cls.value(i));
            t.grasp.angle.push(r.u8("angle_index", i)?);
            t.grasp.depth.push(r.u8("depth_index", i)?);
            t.grasp
                .igs
                .push(if igs.is_null(i) { 0 } else { igs.value(i) });
            t.grasp.known.push((!igs.is_null(i)) as u8);
        }
    }
    Ok(t)
}

/// Mean normalised GCS of the 2 nearest centres, for each object point (0 on the table), and
/// whether it is known: a centre whose GCS is unknown is left out of the mean, and a point
/// whose 2 nearest centres are both unknown gets 0 with known = 0.
pub fn dense_gcs(points: &[f32], ids: &[u32], t: &SceneTargets) -> (Vec<f32>, Vec<u8>) {
    ids.iter()
        .enumerate()
        .map(|(i, &id)| {
            if id == 0 {
                return (0.0, 1);
            }
            let p = &points[3 * i..3 * i + 3];
            let (mut best, mut second) = ((f32::MAX, None), (f32::MAX, None));
            for ((c, g), k) in t.centres.iter().zip(&t.gcs).zip(&t.gcs_known) {
                let g = (*k == 1).then_some(*g);
                let d = (c[0] - p[0]).powi(2) + (c[1] - p[1]).powi(2) + (c[2] - p[2]).powi(2);
                if d < best.0 {
                    second = best;
                    best = (d, g);
                } else if d < second.0 {
                    second = (d, g);
                }
            }
            match (best.1, second.1) {
                (Some(a), Some(b)) => (0.5 * (a + b), 1),
                (Some(a), None) | (None, Some(a)) => (a, 1),
                (None, None) => (0.0, 0),
            }
        })
        .unzip()
}

/// A seeded uniform subset of `keep` of `n` point indices, in cloud order (all of them when
/// `n <= keep`).
pub fn subsample(n: usize, keep: usize, seed: u64) -> Vec<usize> {
    let mut idx: Vec<usize> = if n > keep {
        sample(&mut ChaCha8Rng::seed_from_u64(seed), n, keep).into_vec()
    } else {
        (0..n).collect()
    };
    idx.sort_unstable();
    idx
}
