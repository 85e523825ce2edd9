//! The network learns: its analytic gradient matches finite differences, masked targets do
//! not enter the loss, and it overfits two real scenes of a small dataset.

use burn::prelude::*;
use graspforge_pipeline::{Engine, Recipe, RecipeFile, RunOptions, Store};
use graspforge_stages::targets::scene_targets;
use graspforge_train::batch::make_batch;
use graspforge_train::checkpoint::Checkpoint;
use graspforge_train::example::{Cloud, build_example};
use graspforge_train::fit::{adam, evaluate, step};
use graspforge_train::loss::LossWeights;
use graspforge_train::net::{NetConfig, SaConfig, SimGraspNet};
use graspforge_train::{Example, ExampleOptions};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// A network small enough for finite differences.
fn micro() -> NetConfig {
    NetConfig {
        points: 48,
        sa: vec![
            SaConfig {
                npoint: 12,
                radius: 0.6,
                nsample: 4,
                mlp: vec![6],
            },
            SaConfig {
                npoint: 4,
                radius: 1.2,
                nsample: 4,
                mlp: vec![8],
            },
        ],
        fp: vec![vec![8], vec![6]],
        seeds: 6,
        head_width: 5,
        cylinder_nsample: 4,
        cylinder_mlp: vec![5],
        cylinder_radius: 0.8,
        cylinder_hmin: -0.6,
        cylinder_hmax: 0.8,
        ..NetConfig::tiny()
    }
}

/// A synthetic example with random targets and masks (about a quarter masked out).
fn synthetic(cfg: &NetConfig, seed: u64) -> Example {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut unit = || {
        let v: [f32; 3] = [0, 1, 2].map(|_| rng.random_range(-1.0..1.0));
        let n = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt().max(1e-3);
        v.map(|x| x / n)
    };
    let points: Vec<[f32; 3]> = (0..cfg.points).map(|_| unit().map(|x| x * 0.9)).collect();
    let normals: Vec<[f32; 3]> = (0..cfg.points).map(|_| unit()).collect();
    let grasp_direction: Vec<[f32; 3]> = (0..cfg.seeds).map(|_| unit()).collect();
    let v = cfg.approach_classes;
    let ad = cfg.grasp_logits();
    let mut coin = |n: usize, p: f64| -> Vec<f32> {
        (0..n).map(|_| rng.random_bool(p) as u8 as f32).collect()
    };
    Example {
        gcs: coin(cfg.points, 0.5).iter().map(|x| x * 0.7).collect(),
        gcs_known: coin(cfg.points, 0.75),
        instances: vec![1; cfg.points],
        seeds: (0..cfg.seeds as u32).map(|s| s * 7).collect(),
        grasp_class: vec![0; cfg.seeds],
        approach: coin(cfg.seeds * v, 0.1),
        approach_known: coin(cfg.seeds * v, 0.75),
        grasp: coin(cfg.seeds * ad, 0.3),
        grasp_known: coin(cfg.seeds * ad, 0.75),
        points,
        normals,
        grasp_direction,
        centre_points: Vec::new(),
        centre_gcs: Vec::new(),
    }
}

/// d(loss)/d(weight) by autodiff against central differences, for weights of every layer
/// (backbone and heads).
#[test]
fn the_analytic_gradient_matches_finite_differences() {
    let cfg = micro();
    cfg.check().unwrap();
    let dev = Device::flex().autodiff();
    let plain = Device::flex();
    let w = LossWeights {
        affordance: 1.0,
        approach: 1.0,
        grasp: 1.0,
    };
    let ex = [synthetic(&cfg, 1), synthetic(&cfg, 2)];
    let refs: Vec<&Example> = ex.iter().collect();
    let model = SimGraspNet::new(&cfg, 7, &dev);
    let batch = make_batch(&cfg, &refs, &dev);
    let out = model.forward(&cfg, batch.normals.clone(), &batch.ix);
    let l = graspforge_train::loss::loss(&out, &batch.targets, &w);
    let grads = l.total.backward();
    // Analytic gradients, in `weights()` order.
    let mut analytic: Vec<(String, Vec<f32>)> = Vec::new();
    for (path, lin) in model.linears() {
        let g = lin
            .weight
            .val()
            .grad(&grads)
            .expect("every weight gets a gradient");
        analytic.push((
            format!("{path}.weight"),
            g.into_data()
                .convert::<f32>()
                .try_into_vec::<f32>()
                .unwrap(),
        ));
        let b = lin.bias.as_ref().unwrap().val().grad(&grads).unwrap();
        analytic.push((
            format!("{path}.bias"),
            b.into_data()
                .convert::<f32>()
                .try_into_vec::<f32>()
                .unwrap(),
        ));
    }
    let weights = model.weights();
    let pbatch = make_batch(&cfg, &refs, &plain);
    let loss_with = |ws: &[(String, Vec<usize>, Vec<f32>)]| -> f64 {
        let mut m = SimGraspNet::new(&cfg, 7, &plain);
        m.set_weights(ws, &plain).unwrap();
        evaluate(&m, &cfg, &pbatch, &w).total as f64
    };
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let (mut checked, mut agree) = (0, 0);
    let mut report = Vec::new();
    let eps = 5e-3f32;
    for (li, (name, _, vals)) in weights.iter().enumerate() {
        assert_eq!(analytic[li].0, *name);
        for _ in 0..3 {
            let i = rng.random_range(0..vals.len());
            let g = analytic[li].1[i] as f64;
            let mut plus = weights.clone();
            plus[li].2[i] += eps;
            let mut minus = weights.clone();
            minus[li].2[i] -= eps;
            let fd = (loss_with(&plus) - loss_with(&minus)) / (2.0 * eps as f64);
            checked += 1;
            let ok = (fd - g).abs() <= 2e-3 + 0.05 * g.abs().max(fd.abs());
            agree += ok as usize;
            report.push(format!(
                "{name}[{i}]: analytic {g:.5} numeric {fd:.5}{}",
                if ok { "" } else { "  <-- differs" }
            ));
        }
    }
    // A ReLU or max-pool kink inside ±eps can make a rare entry differ; a broken backward
    // pass makes most of them differ.
    assert!(
        agree * 10 >= checked * 9,
        "{agree} of {checked} gradients agree:\n{}",
        report.join("\n")
    );
    // And the gradient is not trivially zero.
    let nonzero = analytic
        .iter()
        .filter(|(_, g)| g.iter().any(|x| x.abs() > 1e-6))
        .count();
    assert_eq!(nonzero, analytic.len(), "a layer gets no gradient");
}

/// A target whose known-mask is 0 does not enter the loss: flipping it leaves the loss as it
/// is, while flipping a known one changes it.
#[test]
fn masked_targets_do_not_enter_the_loss() {
    let cfg = micro();
    let dev = Device::flex();
    let model = SimGraspNet::new(&cfg, 7, &dev);
    let w = LossWeights::default();
    let base = synthetic(&cfg, 5);
    let loss_of = |e: &Example| evaluate(&model, &cfg, &make_batch(&cfg, &[e], &dev), &w).total;
    let l0 = loss_of(&base);
    let flip = |known: bool| -> Example {
        let mut e = base.clone();
        for (t, k) in [
            (&mut e.gcs, &e.gcs_known.clone()),
            (&mut e.approach, &e.approach_known.clone()),
            (&mut e.grasp, &e.grasp_known.clone()),
        ] {
            for (x, m) in t.iter_mut().zip(k) {
                if (*m == 1.0) == known {
                    *x = 1.0 - *x;
                }
            }
        }
        e
    };
    assert_eq!(
        loss_of(&flip(false)),
        l0,
        "an unknown target changed the loss"
    );
    assert!((loss_of(&flip(true)) - l0).abs() > 1e-3 * l0.abs());
}

/// Two scenes of a small real dataset (objects → scores), as the `train` stage reads them.
fn two_scenes(variants: u64) -> (Vec<Vec<Example>>, NetConfig) {
    let dir = tempfile::tempdir().unwrap();
    let reg = graspforge_stages::registry();
    let recipe = Recipe::resolve(
        &RecipeFile::parse(
            "seed = 5\n[stages.objects]\nbuiltin_count = 8\n\
             [stages.scenes]\ncount = 2\nmin_objects = 4\nmax_objects = 5\ntable_half = 0.25\n\
             [stages.clouds]\nsv_views = 0\nresolution_scale = 0.2\n[stages.centres]\nper_object = 12\n\
             [stages.candidates]\n[stages.collision]\nobject_cap = 0\n\
             [stages.simulate]\nmax_trials_per_object = 40\n[stages.scores]\n",
            "two.toml",
        )
        .unwrap(),
        &reg,
    )
    .unwrap();
    let engine = Engine::new(Store::local(dir.path()).unwrap(), reg);
    let rep = engine.run(&recipe, &RunOptions::default()).unwrap();
    assert!(!rep.failed(), "{rep:?}");
    let cfg = NetConfig::tiny();
    let examples = engine
        .with_inputs(&recipe, |inputs| {
            ["0000", "0001"]
                .iter()
                .map(|scene| {
                    let t = scene_targets(inputs, scene).unwrap();
                    let c = graspforge_stages::clouds::SceneClouds::open(
                        inputs,
                        scene,
                        graspforge_stages::clouds::Which::Mv,
                    )
                    .unwrap()
                    .points(0)
                    .unwrap();
                    let (p, n, i) = (c.points, c.normals, c.instance_ids);
                    let cloud = Cloud {
                        points: &p,
                        normals: &n,
                        instances: &i,
                    };
                    (0..variants)
                        .map(|v| {
                            let opts = ExampleOptions {
                                augment: v > 0,
                                ..Default::default()
                            };
                            build_example(scene, &cloud, &t, &cfg, &opts, v).unwrap()
                        })
                        .collect::<Vec<_>>()
                })
                .collect::<Vec<_>>()
        })
        .unwrap();
    (examples, cfg)
}

/// What fitting two scenes reached: the loss before and after, and on the known entries of
/// the batch (read from the examples, not from the loss): how well the approach and grasp
/// logits rank the positive targets above the negative ones (AUC), and the mean absolute
/// affordance error.
#[derive(Debug)]
struct Fit {
    first: f32,
    last: f32,
    approach_auc: (f32, usize),
    grasp_auc: (f32, usize),
    affordance_err: f32,
}

/// Over the known entries of a `[rows, cols]` target: the probability that a positive
/// target's logit ranks above a negative one's of the same column (0.5 is chance; ties count
/// half), and the number of positives. Comparing within a column (an approach class, a grasp
/// cell) means a column's base rate alone ranks nothing: only telling seeds apart does.
fn auc(logits: &[f32], t: &[f32], k: &[f32], cols: usize) -> (f32, usize) {
    let (mut wins, mut pairs, mut positives) = (0.0f64, 0.0f64, 0);
    for c in 0..cols {
        let mut pos = Vec::new();
        let mut neg = Vec::new();
        for i in (c..t.len()).step_by(cols) {
            if k[i] == 1.0 {
                if t[i] > 0.5 {
                    pos.push(logits[i])
                } else {
                    neg.push(logits[i])
                }
            }
        }
        positives += pos.len();
        neg.sort_by(f32::total_cmp);
        for p in &pos {
            let below = neg.partition_point(|n| n < p);
            let equal = neg[below..].partition_point(|n| n <= p);
            wins += below as f64 + 0.5 * equal as f64;
        }
        pairs += (pos.len() * neg.len()) as f64;
    }
    ((wins / pairs) as f32, positives)
}

/// The learning rate of step `i` of `steps`: 1e-2, × 0.1 at 80% and again at 90% of the run.
/// A constant 3e-2 for 800 steps (this test until simulate v5) left Adam bouncing: which
/// seeds ended up ranked depended on the initial weights (approach AUC 0.81 / 0.98 / 0.99 /
/// 0.94 for init seeds 11 / 1 / 2 / 3 on v5's labels), and past 1,000 steps it could blow up
/// and never recover. This schedule reached 0.965–1.0 for each of init seeds 1–5 and 11.
fn lr_at(i: usize, steps: usize) -> f64 {
    let passed = [80, 90].iter().filter(|&&m| i * 100 >= m * steps).count();
    1e-2 * 0.1f64.powi(passed as i32)
}

fn fit_two(examples: &[Example], cfg: &NetConfig, steps: usize) -> Fit {
    let dev = Device::flex().autodiff();
    let w = LossWeights::default();
    let refs: Vec<&Example> = examples.iter().collect();
    let batch = make_batch(cfg, &refs, &dev);
    let mut model = SimGraspNet::new(cfg, 11, &dev);
    let first = evaluate(&model, cfg, &batch, &w).total;
    let mut optim = adam();
    for i in 0..steps {
        // A fresh batch each step, as a loader gives one.
        let b = make_batch(cfg, &refs, &dev);
        model = step(model, &mut optim, cfg, &b, &w, lr_at(i, steps)).0;
    }
    let out = model.forward(cfg, batch.normals.clone(), &batch.ix);
    let vec = |t: Tensor<2>| {
        t.into_data()
            .convert::<f32>()
            .try_into_vec::<f32>()
            .unwrap()
    };
    let (aff, app, gr) = (
        vec(out
            .affordance
            .clone()
            .reshape([cfg.points * examples.len(), 1])),
        vec(out.approach.clone()),
        vec(out.grasp.clone()),
    );
    let cat = |f: &dyn Fn(&Example) -> &Vec<f32>| -> Vec<f32> {
        examples.iter().flat_map(|e| f(e).iter().copied()).collect()
    };
    let (g, gk) = (cat(&|e| &e.gcs), cat(&|e| &e.gcs_known));
    let (mut err, mut n) = (0.0, 0.0);
    for i in 0..g.len() {
        if gk[i] == 1.0 {
            err += (aff[i] - g[i]).abs();
            n += 1.0;
        }
    }
    Fit {
        first,
        last: evaluate(&model, cfg, &batch, &w).total,
        approach_auc: auc(
            &app,
            &cat(&|e| &e.approach),
            &cat(&|e| &e.approach_known),
            cfg.approach_classes,
        ),
        grasp_auc: auc(
            &gr,
            &cat(&|e| &e.grasp),
            &cat(&|e| &e.grasp_known),
            cfg.grasp_logits(),
        ),
        affordance_err: err / n,
    }
}

/// On two scenes the total loss falls by at least 90% within a fixed number of steps, and the
/// network ranks the known positive targets above the negative ones (checked against the
/// examples, not through the loss: predicting the majority 0 everywhere lowers the loss by as
/// much). Breaking the loss (a detached head), the pairing of
/// targets with points (shuffled per batch) or the masks (inverted) makes this test fail.
#[test]
fn the_network_overfits_two_scenes() {
    let (scenes, cfg) = two_scenes(1);
    let examples: Vec<Example> = scenes.into_iter().flatten().collect();
    // What model_config tells external readers is what the loader really builds.
    let shapes = cfg.input_shapes();
    for e in &examples {
        let got = [
            ("points", vec![e.points.len(), 3]),
            ("normals", vec![e.normals.len(), 3]),
            ("gcs", vec![e.gcs.len()]),
            ("gcs_known", vec![e.gcs_known.len()]),
            ("seeds", vec![e.seeds.len()]),
            ("grasp_direction", vec![e.grasp_direction.len(), 3]),
            (
                "approach",
                vec![e.seeds.len(), e.approach.len() / e.seeds.len()],
            ),
            (
                "approach_known",
                vec![e.seeds.len(), e.approach_known.len() / e.seeds.len()],
            ),
            ("grasp", vec![e.seeds.len(), e.grasp.len() / e.seeds.len()]),
            (
                "grasp_known",
                vec![e.seeds.len(), e.grasp_known.len() / e.seeds.len()],
            ),
        ];
        for (name, shape) in got {
            assert_eq!(shapes[name], shape, "{name}");
        }
    }
    let known: f32 = examples
        .iter()
        .map(|e| e.grasp_known.iter().sum::<f32>())
        .sum();
    let positive: f32 = examples.iter().map(|e| e.grasp.iter().sum::<f32>()).sum();
    assert!(
        known > 0.0 && positive > 0.0,
        "{known} known and {positive} successful grasp targets"
    );
    let steps = 2000;
    let f = fit_two(&examples, &cfg, steps);
    eprintln!("{f:?}");
    assert!(
        f.last <= 0.1 * f.first,
        "loss {} → {} in {steps} steps: fell by less than 90%",
        f.first,
        f.last
    );
    for (name, (a, positives)) in [("approach", f.approach_auc), ("grasp", f.grasp_auc)] {
        assert!(positives > 0, "{name}: no known positive target");
        assert!(
            a >= 0.95,
            "{name}: positives rank above negatives with probability {a}"
        );
    }
    assert!(
        f.affordance_err <= 0.05,
        "affordance error {}",
        f.affordance_err
    );
}

/// Training is a function of its inputs: the same seed gives bit-identical weights after a
/// few steps, with 1 thread or 2.
#[test]
fn training_gives_the_same_weights_at_1_and_2_threads() {
    let cfg = NetConfig::tiny();
    let ex = [synthetic(&cfg, 1), synthetic(&cfg, 2)];
    let run = |threads: usize| -> Vec<(String, Vec<usize>, Vec<f32>)> {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        pool.install(|| {
            let dev = Device::flex().autodiff();
            let refs: Vec<&Example> = ex.iter().collect();
            let w = LossWeights::default();
            let mut model = SimGraspNet::new(&cfg, 3, &dev);
            let mut optim = adam();
            for _ in 0..5 {
                let b = make_batch(&cfg, &refs, &dev);
                model = step(model, &mut optim, &cfg, &b, &w, 1e-2).0;
            }
            model.weights()
        })
    };
    let one = run(1);
    assert_eq!(one, run(1), "two runs at 1 thread differ");
    assert_eq!(one, run(2), "1 and 2 threads differ");
    assert_ne!(
        one,
        SimGraspNet::new(&cfg, 3, &Device::flex()).weights(),
        "no step changed the weights"
    );
}

/// An epoch checkpoint holds the whole training state: a network and optimizer rebuilt from
/// one after step 2 take steps 3 and 4 to the same weights, bit for bit, as a run that never
/// stopped. Adam's moments and step count are in it (a fresh Adam from the same weights
/// lands elsewhere, which the last assertion checks, so the test cannot pass without them).
#[test]
fn a_checkpoint_resumes_training_bit_for_bit() {
    let cfg = micro();
    let dev = Device::flex().autodiff();
    let w = LossWeights::default();
    let ex: Vec<Example> = (0..4).map(|i| synthetic(&cfg, 10 + i)).collect();
    let batch = |i: usize| make_batch(&cfg, &[&ex[i]], &dev);
    let lr = 1e-2;
    let mut model = SimGraspNet::new(&cfg, 3, &dev);
    let mut optim = adam();
    for i in 0..2 {
        model = step(model, &mut optim, &cfg, &batch(i), &w, lr).0;
    }
    let bytes = Checkpoint::capture(2, &[], &model, &optim)
        .unwrap()
        .to_bytes();
    let mut straight = model;
    for i in 2..4 {
        straight = step(straight, &mut optim, &cfg, &batch(i), &w, lr).0;
    }
    let c = Checkpoint::from_bytes(&bytes).unwrap();
    assert_eq!(c.epochs_done, 2);
    let resume = |with_optimizer: bool| {
        // A network built afresh from another seed: every weight must come from the file.
        let mut m = SimGraspNet::new(&cfg, 99, &dev);
        m.set_weights(&c.weights, &dev).unwrap();
        let mut o = adam();
        if with_optimizer {
            o = o.load_record(c.optimizer_record().unwrap());
        }
        for i in 2..4 {
            m = step(m, &mut o, &cfg, &batch(i), &w, lr).0;
        }
        m.weights()
    };
    assert!(resume(true) == straight.weights(), "resumed weights differ");
    assert!(
        resume(false) != straight.weights(),
        "the optimizer state made no difference"
    );
    // A truncated checkpoint is an error, not a silent restart.
    assert!(Checkpoint::from_bytes(&bytes[..bytes.len() - 1]).is_err());
}
