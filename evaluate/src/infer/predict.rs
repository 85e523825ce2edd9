//! The network on one cloud: the cloud sampled and normalised as training examples are (no
//! augmentation), one backbone pass, the affordance at every sampled point, seeds by FPS over
//! the best-scoring points, the approach logits at each seed, and the grasp logits at each
//! seed for each of its best approach classes.

use burn::prelude::*;
use graspforge_stages::targets::subsample;
use graspforge_train::net::{IndexInput, batch_indices, cylinder};
use graspforge_train::{Trained, crop_xy, normalisation};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::cloud::PointCloud;

/// Which of a cloud's points the network sees (training crops to the clutter).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Crop {
    /// All of them.
    None,
    /// The xy bounding box of the points higher than `table_z + 0.005` m, grown by `margin`:
    /// the clutter on a table at height `table_z`, found without instance labels (training
    /// finds it by instance, the same box for a clean cloud).
    AboveTable { table_z: f32, margin: f32 },
}

/// Height above the table (m) that makes a point an object point for the crop.
pub const ABOVE_TABLE: f32 = 0.005;

/// The sampled points: indices into the cloud, and their normalised positions and normals.
#[derive(Debug, Clone, PartialEq)]
pub struct Prepared {
    pub idx: Vec<u32>,
    pub points: Vec<[f32; 3]>,
    pub normals: Vec<[f32; 3]>,
}

/// Sample `n` of the cloud's points inside `crop` (a seeded uniform subset, then repeats
/// drawn with replacement if there are fewer) and normalise them into the unit sphere.
pub fn prepare(cloud: &PointCloud, n: usize, crop: Crop, seed: u64) -> Prepared {
    let pool: Vec<usize> = match crop {
        Crop::None => (0..cloud.len()).collect(),
        Crop::AboveTable { table_z, margin } => crop_xy(
            &cloud.points,
            |i| cloud.points[3 * i + 2] > table_z + ABOVE_TABLE,
            margin,
        ),
    };
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut idx: Vec<usize> = subsample(pool.len(), n, rng.random())
        .into_iter()
        .map(|i| pool[i])
        .collect();
    while idx.len() < n {
        idx.push(pool[rng.random_range(0..pool.len())]);
    }
    let world: Vec<[f32; 3]> = idx.iter().map(|&i| cloud.point(i)).collect();
    let (c, r) = normalisation(&world);
    Prepared {
        idx: idx.iter().map(|&i| i as u32).collect(),
        points: world
            .iter()
            .map(|p| [0, 1, 2].map(|k| (p[k] - c[k]) / r))
            .collect(),
        normals: idx.iter().map(|&i| cloud.normal(i)).collect(),
    }
}

/// What the heads said about one cloud.
#[derive(Debug, Clone, PartialEq)]
pub struct Prediction {
    pub prepared: Prepared,
    /// Predicted GCS per sampled point.
    pub affordance: Vec<f32>,
    /// Seeds: indices into the sampled points.
    pub seeds: Vec<u32>,
    /// Approach logits, `[seeds × classes]`.
    pub approach: Vec<f32>,
    /// Per seed: for each of its best classes, (class, grasp logits `[angles·depths]`).
    pub grasps: Vec<Vec<(u16, Vec<f32>)>>,
}

fn floats<const D: usize>(t: Tensor<D>) -> Vec<f32> {
    t.into_data()
        .convert::<f32>()
        .try_into_vec::<f32>()
        .expect("f32 outputs")
}

/// FPS (from the first) over `pool` (indices into `points`), `k` picks, repeated cyclically
/// if the pool is smaller.
fn fps_over(points: &[[f32; 3]], pool: &[u32], k: usize) -> Vec<u32> {
    let (x, y, z): (Vec<f32>, Vec<f32>, Vec<f32>) = (
        pool.iter().map(|&i| points[i as usize][0]).collect(),
        pool.iter().map(|&i| points[i as usize][1]).collect(),
        pool.iter().map(|&i| points[i as usize][2]).collect(),
    );
    let picks = graspforge_stages::centres::fps(&x, &y, &z, k, 0);
    (0..k)
        .map(|j| pool[picks[j % picks.len()] as usize])
        .collect()
}

/// Run the network on `cloud`. Seeds are drawn by FPS over the `seed_fraction` of sampled
/// points with the highest predicted affordance, among those `allowed` (a box prompt's
/// target; all when None or when it allows no sampled point), and each seed is decoded at
/// its `per_seed` best approach classes.
pub fn predict(
    model: &Trained,
    cloud: &PointCloud,
    crop: Crop,
    seed_fraction: f32,
    per_seed: usize,
    allowed: Option<&[bool]>,
    seed: u64,
) -> Prediction {
    let cfg = &model.cfg;
    let dev = Device::flex();
    let prepared = prepare(cloud, cfg.points, crop, seed);
    let m = cfg.seeds;
    // The grouping of the backbone does not depend on the seeds: build it once with
    // placeholder seeds, then the heads run at the real ones.
    let placeholder: Vec<u32> = (0..m as u32).collect();
    let up = vec![[0.0, 0.0, 1.0]; m];
    let ix = batch_indices(
        cfg,
        &[IndexInput {
            points: &prepared.points,
            seeds: &placeholder,
            approach: &up,
        }],
    );
    let normals: Vec<f32> = prepared.normals.iter().flatten().copied().collect();
    let normals = Tensor::<2>::from_data(TensorData::new(normals, [cfg.points, 3]), &dev);
    let x = model.net.backbone(cfg, normals, &ix);
    let affordance = floats(model.net.affordance_of(cfg, x.clone(), 1));
    // The seed pool: the allowed points, the best `seed_fraction` of them by affordance.
    let mut pool: Vec<u32> = (0..cfg.points as u32)
        .filter(|&i| allowed.is_none_or(|a| a[prepared.idx[i as usize] as usize]))
        .collect();
    if pool.is_empty() {
        pool = (0..cfg.points as u32).collect();
    }
    pool.sort_by(|&a, &b| {
        affordance[b as usize]
            .total_cmp(&affordance[a as usize])
            .then(a.cmp(&b))
    });
    let keep = ((pool.len() as f32 * seed_fraction).ceil() as usize).clamp(1, pool.len());
    pool.truncate(keep);
    pool.sort_unstable();
    let seeds = fps_over(&prepared.points, &pool, m);
    let flat: Vec<i32> = seeds.iter().map(|&s| s as i32).collect();
    let (approach, seed_features) = model.net.approach_of(x, &flat);
    let approach = floats(approach);
    let v = cfg.approach_classes;
    let classes: Vec<Vec<u16>> = (0..m)
        .map(|s| super::best_classes(&approach[s * v..(s + 1) * v], per_seed))
        .collect();
    let ad = cfg.grasp_logits();
    let mut grasps: Vec<Vec<(u16, Vec<f32>)>> = vec![Vec::new(); m];
    for k in 0..per_seed.min(v) {
        let dirs: Vec<[f32; 3]> = classes
            .iter()
            .map(|c| {
                let d = graspforge_schemas::lattice::direction(c[k] as usize, v);
                [d[0] as f32, d[1] as f32, d[2] as f32]
            })
            .collect();
        let (ci, cl) = cylinder(cfg, &prepared.points, &seeds, &dirs, 0);
        let g = floats(model.net.grasp_of(cfg, seed_features.clone(), &ci, &cl));
        for s in 0..m {
            grasps[s].push((classes[s][k], g[s * ad..(s + 1) * ad].to_vec()));
        }
    }
    Prediction {
        prepared,
        affordance,
        seeds,
        approach,
        grasps,
    }
}
