//! One training example from one cloud of a scene and the scene's targets: sampled points,
//! augmented (scale and a rotation about x, as the released loader does) and normalised into
//! the unit sphere, with the dense affordance target, the seeds, and per seed the approach
//! and grasp targets of its nearest grasp centre, each with a known-mask.

use graspforge_schemas::lattice;
use graspforge_stages::targets::{SceneTargets, dense_gcs, subsample};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::TrainError;
use crate::net::NetConfig;

/// How examples are made (not the network's shape).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ExampleOptions {
    /// Augment: scale U(`scale_min`, `scale_max`) and a rotation about x of U(±`tilt_deg`).
    pub augment: bool,
    pub scale_min: f32,
    pub scale_max: f32,
    pub tilt_deg: f32,
    /// Approach target: the binary ADS (released) or the normalised ADS itself (soft).
    pub soft_approach: bool,
    /// Keep only the cloud's points within this margin (m) of the objects' bounding box in
    /// x and y before sampling: the table beyond the clutter holds no grasp and, uncropped,
    /// most sampled points (95% on `train-cpu.toml`). None keeps the whole cloud (released).
    #[serde(default)]
    pub crop_margin: Option<f32>,
    /// Weigh the affordance loss so the known table points and the known object points count
    /// half each (the released loss averages over all points, most of them the table's).
    #[serde(default)]
    pub balance_affordance: bool,
    /// Match the grasp centres to sampled points (`Example::centre_points`), for the
    /// validation metric; not a training input, so not in the config.
    #[serde(skip)]
    pub centre_pairs: bool,
}

impl Default for ExampleOptions {
    /// As released: augmented with U(0.9, 1.2) and ±30°, binary approach targets.
    fn default() -> Self {
        ExampleOptions {
            augment: true,
            scale_min: 0.9,
            scale_max: 1.2,
            tilt_deg: 30.0,
            soft_approach: false,
            crop_margin: None,
            balance_affordance: false,
            centre_pairs: false,
        }
    }
}

/// One example, in the normalised frame.
#[derive(Debug, Clone, PartialEq)]
pub struct Example {
    pub points: Vec<[f32; 3]>,
    pub normals: Vec<[f32; 3]>,
    /// Dense GCS per point, and the weight of each point's term in the affordance loss: 0
    /// where the GCS is unknown, else 1, or with `balance_affordance` the weight that gives
    /// the known table points and the known object points half the loss each.
    pub gcs: Vec<f32>,
    pub gcs_known: Vec<f32>,
    /// Object instance per point (0: the table).
    pub instances: Vec<u32>,
    /// Seed point indices.
    pub seeds: Vec<u32>,
    /// Per seed: the approach class the grasp head is trained at, and its direction.
    pub grasp_class: Vec<u16>,
    pub grasp_direction: Vec<[f32; 3]>,
    /// Per seed × approach class: target and known.
    pub approach: Vec<f32>,
    pub approach_known: Vec<f32>,
    /// Per seed × (angle·depths + depth): IGS target and known.
    pub grasp: Vec<f32>,
    pub grasp_known: Vec<f32>,
    /// The grasp centres this cloud sees, with a known GCS: the sampled point nearest each
    /// (on the centre's object, within `CENTRE_MATCH` metres) and the centre's GCS. For the
    /// validation metric (Spearman of predicted vs true GCS at the centres); not a target.
    pub centre_points: Vec<u32>,
    pub centre_gcs: Vec<f32>,
}

/// How far (in metres, before normalisation) a sampled point may lie from a grasp centre to
/// stand for it in the centre metric.
pub const CENTRE_MATCH: f32 = 0.01;

/// A cloud as read from the `clouds` table: flat xyz, flat normals, instance per point.
pub struct Cloud<'a> {
    pub points: &'a [f32],
    pub normals: &'a [f32],
    pub instances: &'a [u32],
}

type Mat = [[f32; 3]; 3];

fn mul(m: &Mat, v: [f32; 3]) -> [f32; 3] {
    [0, 1, 2].map(|r| m[r][0] * v[0] + m[r][1] * v[1] + m[r][2] * v[2])
}

fn d2(a: [f32; 3], b: [f32; 3]) -> f32 {
    (a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)
}

/// The cloud's point indices inside the objects' xy bounding box grown by `margin` (all of
/// them without a margin, or when the cloud has no object point).
fn crop(cloud: &Cloud, margin: Option<f32>) -> Vec<usize> {
    match margin {
        None => (0..cloud.instances.len()).collect(),
        Some(m) => crop_xy(cloud.points, |i| cloud.instances[i] != 0, m),
    }
}

/// The indices of the flat xyz `points` inside the xy bounding box of those that `object`
/// selects, grown by `margin` (all of them when none is selected). Training selects the
/// object points by instance; inference, which has no instances, by height above the table.
pub fn crop_xy(points: &[f32], object: impl Fn(usize) -> bool, margin: f32) -> Vec<usize> {
    let n = points.len() / 3;
    let (mut lo, mut hi) = ([f32::INFINITY; 2], [f32::NEG_INFINITY; 2]);
    for i in (0..n).filter(|&i| object(i)) {
        for k in 0..2 {
            lo[k] = lo[k].min(points[3 * i + k]);
            hi[k] = hi[k].max(points[3 * i + k]);
        }
    }
    if lo[0] > hi[0] {
        return (0..n).collect();
    }
    (0..n)
        .filter(|&i| {
            (0..2).all(|k| {
                let x = points[3 * i + k];
                x >= lo[k] - margin && x <= hi[k] + margin
            })
        })
        .collect()
}

/// Per point: 0 where the GCS is unknown, else 1, or (`balance`) K/(2·n) with n the known
/// points of the point's kind (table or object) and K all known points, so each kind carries
/// half of the loss and the weights still sum to K.
fn affordance_weights(known: &[u8], instances: &[u32], balance: bool) -> Vec<f32> {
    let table = |i: usize| instances[i] == 0;
    let (mut nt, mut no) = (0usize, 0usize);
    for (i, &k) in known.iter().enumerate() {
        if k == 1 {
            if table(i) {
                nt += 1;
            } else {
                no += 1;
            }
        }
    }
    let all = (nt + no) as f32;
    (0..known.len())
        .map(|i| match (known[i] == 1, balance && nt > 0 && no > 0) {
            (false, _) => 0.0,
            (true, false) => 1.0,
            (true, true) => all / (2.0 * if table(i) { nt } else { no } as f32),
        })
        .collect()
}

/// The frame the network sees a cloud in: its centroid and the largest distance from it
/// (a point p enters as (p − centroid) / radius, inside the unit sphere).
pub fn normalisation(points: &[[f32; 3]]) -> ([f32; 3], f32) {
    let n = points.len().max(1) as f64;
    let centroid = points
        .iter()
        .fold([0.0f64; 3], |a, p| [0, 1, 2].map(|k| a[k] + p[k] as f64))
        .map(|x| (x / n) as f32);
    let radius = points
        .iter()
        .map(|p| d2(*p, centroid).sqrt())
        .fold(0.0f32, f32::max)
        .max(1e-9);
    (centroid, radius)
}

/// Build the example of `cloud` of `scene`, drawing every random choice from `seed`.
pub fn build_example(
    scene: &str,
    cloud: &Cloud,
    t: &SceneTargets,
    cfg: &NetConfig,
    opts: &ExampleOptions,
    seed: u64,
) -> Result<Example, TrainError> {
    let err = |m: &str| TrainError::Example {
        scene: scene.to_string(),
        message: m.to_string(),
    };
    let n_cloud = cloud.instances.len();
    if n_cloud == 0 || cloud.points.len() != 3 * n_cloud || cloud.normals.len() != 3 * n_cloud {
        return Err(err(
            "empty cloud, or points / normals / instance_ids of different lengths",
        ));
    }
    if t.centres.is_empty() {
        return Err(err("no grasp centres"));
    }
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let pool = crop(cloud, opts.crop_margin);
    // Points: a uniform subset, or all of them and then repeats drawn with replacement.
    let mut idx: Vec<usize> = subsample(pool.len(), cfg.points, rng.random())
        .into_iter()
        .map(|i| pool[i])
        .collect();
    while idx.len() < cfg.points {
        idx.push(pool[rng.random_range(0..pool.len())]);
    }
    let at = |v: &[f32], i: usize| [v[3 * i], v[3 * i + 1], v[3 * i + 2]];
    let world: Vec<f32> = idx.iter().flat_map(|&i| at(cloud.points, i)).collect();
    let ids: Vec<u32> = idx.iter().map(|&i| cloud.instances[i]).collect();
    let (gcs, gcs_known) = dense_gcs(&world, &ids, t);
    // Augmentation: p' = R·(s·p), normals and directions rotate with R.
    let (s, theta) = if opts.augment {
        (
            rng.random_range(opts.scale_min..=opts.scale_max),
            rng.random_range(-opts.tilt_deg..=opts.tilt_deg)
                .to_radians(),
        )
    } else {
        (1.0, 0.0)
    };
    let (sn, cs) = theta.sin_cos();
    let r: Mat = [[1.0, 0.0, 0.0], [0.0, cs, -sn], [0.0, sn, cs]];
    let moved: Vec<[f32; 3]> = (0..cfg.points)
        .map(|i| mul(&r, at(&world, i).map(|x| x * s)))
        .collect();
    let (centroid, radius) = normalisation(&moved);
    let norm = |p: [f32; 3]| [0, 1, 2].map(|k| (p[k] - centroid[k]) / radius);
    let points: Vec<[f32; 3]> = moved.iter().map(|p| norm(*p)).collect();
    let normals: Vec<[f32; 3]> = idx.iter().map(|&i| mul(&r, at(cloud.normals, i))).collect();
    let centres: Vec<[f32; 3]> = t
        .centres
        .iter()
        .map(|c| norm(mul(&r, c.map(|x| x * s))))
        .collect();
    // Seeds: FPS over the object points (the ground-truth object mask stands in for the
    // released code's predicted affordance > 0.001), repeated cyclically if there are fewer.
    let pool: Vec<u32> = {
        let obj: Vec<u32> = (0..cfg.points as u32)
            .filter(|&i| ids[i as usize] != 0)
            .collect();
        if obj.is_empty() {
            (0..cfg.points as u32).collect()
        } else {
            obj
        }
    };
    let (x, y, z): (Vec<f32>, Vec<f32>, Vec<f32>) = (
        pool.iter().map(|&i| points[i as usize][0]).collect(),
        pool.iter().map(|&i| points[i as usize][1]).collect(),
        pool.iter().map(|&i| points[i as usize][2]).collect(),
    );
    let picks = graspforge_stages::centres::fps(&x, &y, &z, cfg.seeds, 0);
    let seeds: Vec<u32> = (0..cfg.seeds)
        .map(|k| pool[picks[k % picks.len()] as usize])
        .collect();
    // The lattice class a direction lands in after the rotation.
    let v = cfg.approach_classes;
    let rotated_class = |class: u16| -> u16 {
        let d = lattice::direction(class as usize, v);
        let d = mul(&r, [d[0] as f32, d[1] as f32, d[2] as f32]);
        lattice::nearest([d[0] as f64, d[1] as f64, d[2] as f64], v) as u16
    };
    // Per centre: its approach pairs (class, target, known) and grasps, in rotated classes.
    let k = centres.len();
    let mut pairs: Vec<Vec<(u16, f32, bool)>> = vec![Vec::new(); k];
    let a = &t.approach;
    for i in 0..a.centre.len() {
        let target = if opts.soft_approach {
            a.score[i]
        } else {
            a.binary[i] as f32
        };
        pairs[a.centre[i] as usize].push((rotated_class(a.class[i]), target, a.known[i] == 1));
    }
    let mut grasps: Vec<Vec<(u16, usize, f32, bool)>> = vec![Vec::new(); k];
    let g = &t.grasp;
    let ad = cfg.grasp_logits();
    for i in 0..g.centre.len() {
        let cell = g.angle[i] as usize * cfg.depths + g.depth[i] as usize;
        if cell >= ad {
            return Err(err(
                "a grasp's angle or depth index is beyond the network's grid",
            ));
        }
        grasps[g.centre[i] as usize].push((
            rotated_class(g.class[i]),
            cell,
            g.igs[i] as f32,
            g.known[i] == 1,
        ));
    }
    let m = cfg.seeds;
    let mut ex = Example {
        points,
        normals,
        gcs,
        gcs_known: affordance_weights(&gcs_known, &ids, opts.balance_affordance),
        instances: ids,
        seeds,
        grasp_class: Vec::with_capacity(m),
        grasp_direction: Vec::with_capacity(m),
        // Unlisted (centre, class) pairs score a known 0 (the ADS is dense, zero where the
        // centre has no candidates in the class).
        approach: vec![0.0; m * v],
        approach_known: vec![1.0; m * v],
        grasp: vec![0.0; m * ad],
        grasp_known: vec![1.0; m * ad],
        centre_points: Vec::new(),
        centre_gcs: Vec::new(),
    };
    // Centres seen by this cloud: distances in the normalised frame are world distances
    // × s / radius.
    let reach = (CENTRE_MATCH * s / radius).powi(2);
    for (c, centre) in centres.iter().enumerate() {
        if !opts.centre_pairs || t.gcs_known[c] != 1 {
            continue;
        }
        let best = (0..cfg.points)
            .filter(|&i| ex.instances[i] == t.instances[c])
            .map(|i| (i, d2(ex.points[i], *centre)))
            .min_by(|a, b| a.1.total_cmp(&b.1));
        if let Some((i, d)) = best
            && d <= reach
        {
            ex.centre_points.push(i as u32);
            ex.centre_gcs.push(t.gcs[c]);
        }
    }
    for (si, &sp) in ex.seeds.clone().iter().enumerate() {
        let p = ex.points[sp as usize];
        let c = (0..k)
            .min_by(|&i, &j| d2(p, centres[i]).total_cmp(&d2(p, centres[j])))
            .expect("centres is not empty");
        let row = si * v;
        for &(class, target, known) in &pairs[c] {
            let j = row + class as usize;
            ex.approach[j] = ex.approach[j].max(target);
            if !known {
                ex.approach_known[j] = 0.0;
            }
        }
        // The grasp head's class: one of the centre's sampled classes at random, preferring
        // those with a simulated (known) grasp (the released code samples from the predicted
        // approach scores instead); a centre without candidates has no grasp targets (all
        // masked).
        let labelled: Vec<u16> = pairs[c]
            .iter()
            .map(|p| p.0)
            .filter(|&class| grasps[c].iter().any(|g| g.0 == class && g.3))
            .collect();
        let classes: Vec<u16> = if labelled.is_empty() {
            pairs[c].iter().map(|p| p.0).collect()
        } else {
            labelled
        };
        let class = if classes.is_empty() {
            rng.random_range(0..v as u16)
        } else {
            classes[rng.random_range(0..classes.len())]
        };
        let d = lattice::direction(class as usize, v);
        ex.grasp_class.push(class);
        ex.grasp_direction
            .push([d[0] as f32, d[1] as f32, d[2] as f32]);
        let row = si * ad;
        if classes.is_empty() {
            ex.grasp_known[row..row + ad].fill(0.0);
            continue;
        }
        // In a sampled class, an unlisted grasp failed collision: a known 0.
        for &(gc, cell, igs, known) in &grasps[c] {
            if gc == class {
                let j = row + cell;
                if known {
                    ex.grasp[j] = ex.grasp[j].max(igs);
                } else {
                    ex.grasp_known[j] = 0.0;
                }
            }
        }
    }
    Ok(ex)
}
