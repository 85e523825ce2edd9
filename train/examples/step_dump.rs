//! One training step of Sim-GraspNet in burn, timed, and its exact inputs written out so that
//! `bench/peers/torch_step.py` can time the same architecture in PyTorch on the same input
//! (scripts/bench-train.sh runs both and prints the ratio).
//!
//!     cargo run --release -p graspforge-train --example step_dump -- OUT [--preset cpu] [--batch 4] [--steps 10]
//!
//! OUT gets: `config.json` (the network, the batch size and burn's timings), one `.npy` per
//! input (normals, grouping indices, targets and masks) and per weight (`w<i>.npy`, in the
//! order `weights.json` lists). The example is synthetic (points uniform in the unit ball,
//! random targets and masks, seeded): the step's cost depends on the shapes, not the values.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::Instant;

use burn::prelude::*;
use graspforge_train::Example;
use graspforge_train::batch::make_batch;
use graspforge_train::fit::{adam, evaluate, step};
use graspforge_train::loss::LossWeights;
use graspforge_train::net::{NetConfig, SimGraspNet};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// A `.npy` (format 1.0) of little-endian `f4` or `i4` values.
fn npy(path: &Path, descr: &str, shape: &[usize], bytes: &[u8]) -> std::io::Result<()> {
    let dims: Vec<String> = shape.iter().map(|d| d.to_string()).collect();
    let shape = if dims.len() == 1 {
        format!("({},)", dims[0])
    } else {
        format!("({})", dims.join(", "))
    };
    let mut h = format!("{{'descr': '{descr}', 'fortran_order': False, 'shape': {shape}, }}");
    while (10 + h.len() + 1) % 64 != 0 {
        h.push(' ');
    }
    h.push('\n');
    let mut f = std::io::BufWriter::new(std::fs::File::create(path)?);
    f.write_all(b"\x93NUMPY\x01\x00")?;
    f.write_all(&(h.len() as u16).to_le_bytes())?;
    f.write_all(h.as_bytes())?;
    f.write_all(bytes)?;
    f.flush()
}

fn f32s(path: &Path, shape: &[usize], v: &[f32]) -> std::io::Result<()> {
    let b: Vec<u8> = v.iter().flat_map(|x| x.to_le_bytes()).collect();
    npy(path, "<f4", shape, &b)
}

fn i32s(path: &Path, v: &[i32]) -> std::io::Result<()> {
    let b: Vec<u8> = v.iter().flat_map(|x| x.to_le_bytes()).collect();
    npy(path, "<i4", &[v.len()], &b)
}

fn values(t: &Tensor<2>) -> (Vec<usize>, Vec<f32>) {
    let dims = t.dims().to_vec();
    let v = t
        .clone()
        .into_data()
        .convert::<f32>()
        .try_into_vec::<f32>()
        .expect("f32");
    (dims, v)
}

fn synthetic(cfg: &NetConfig, seed: u64) -> Example {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut unit = || loop {
        let p: [f32; 3] = [0, 1, 2].map(|_| rng.random_range(-1.0f32..1.0));
        let n = (p[0] * p[0] + p[1] * p[1] + p[2] * p[2]).sqrt();
        if n > 1e-3 && n <= 1.0 {
            break p;
        }
    };
    let points: Vec<[f32; 3]> = (0..cfg.points).map(|_| unit()).collect();
    let normals: Vec<[f32; 3]> = (0..cfg.points)
        .map(|_| {
            let p = unit();
            let n = (p[0] * p[0] + p[1] * p[1] + p[2] * p[2]).sqrt();
            p.map(|x| x / n)
        })
        .collect();
    let grasp_direction = normals[..cfg.seeds].to_vec();
    let (v, ad) = (cfg.approach_classes, cfg.grasp_logits());
    let mut coin = |n: usize, p: f64| -> Vec<f32> {
        (0..n).map(|_| rng.random_bool(p) as u8 as f32).collect()
    };
    Example {
        gcs: coin(cfg.points, 0.5).iter().map(|x| x * 0.7).collect(),
        gcs_known: coin(cfg.points, 0.8),
        instances: vec![1; cfg.points],
        seeds: (0..cfg.seeds as u32)
            .map(|s| s * (cfg.points / cfg.seeds) as u32)
            .collect(),
        grasp_class: vec![0; cfg.seeds],
        approach: coin(cfg.seeds * v, 0.1),
        approach_known: coin(cfg.seeds * v, 0.8),
        grasp: coin(cfg.seeds * ad, 0.3),
        grasp_known: coin(cfg.seeds * ad, 0.8),
        points,
        normals,
        grasp_direction,
        centre_points: Vec::new(),
        centre_gcs: Vec::new(),
    }
}

fn main() -> std::io::Result<()> {
    let mut args = std::env::args().skip(1);
    let out = PathBuf::from(
        args.next()
            .expect("usage: step_dump OUT [--preset cpu|paper|tiny] [--batch B] [--steps K]"),
    );
    let (mut preset, mut batch, mut steps) = ("cpu".to_string(), 4usize, 10usize);
    while let Some(a) = args.next() {
        let v = args.next().expect("a value after each flag");
        match a.as_str() {
            "--preset" => preset = v,
            "--batch" => batch = v.parse().expect("--batch N"),
            "--steps" => steps = v.parse().expect("--steps K"),
            _ => panic!("unknown flag {a}"),
        }
    }
    let cfg = match preset.as_str() {
        "paper" => NetConfig::paper(),
        "tiny" => NetConfig::tiny(),
        _ => NetConfig::cpu(),
    };
    std::fs::create_dir_all(&out)?;
    let dev = Device::flex().autodiff();
    let examples: Vec<Example> = (0..batch as u64)
        .map(|i| synthetic(&cfg, 100 + i))
        .collect();
    let refs: Vec<&Example> = examples.iter().collect();
    let t0 = Instant::now();
    let b = make_batch(&cfg, &refs, &dev);
    let index_seconds = t0.elapsed().as_secs_f64();
    let w = LossWeights::default();
    let model = SimGraspNet::new(&cfg, 1, &dev);
    // The inputs, exactly as the step sees them.
    let ix = &b.ix;
    for (l, (g, r)) in ix.sa_group.iter().zip(&ix.sa_rel).enumerate() {
        i32s(&out.join(format!("sa_group{l}.npy")), g)?;
        f32s(&out.join(format!("sa_rel{l}.npy")), &[r.len() / 3, 3], r)?;
    }
    for (j, (i, wt)) in ix.fp_idx.iter().zip(&ix.fp_w).enumerate() {
        i32s(&out.join(format!("fp_idx{j}.npy")), i)?;
        f32s(&out.join(format!("fp_w{j}.npy")), &[wt.len(), 1], wt)?;
    }
    i32s(&out.join("seeds.npy"), &ix.seeds)?;
    i32s(&out.join("cyl_idx.npy"), &ix.cyl_idx)?;
    f32s(
        &out.join("cyl_local.npy"),
        &[ix.cyl_local.len() / 3, 3],
        &ix.cyl_local,
    )?;
    let t = &b.targets;
    for (name, x) in [
        ("normals", &b.normals),
        ("gcs", &t.gcs),
        ("gcs_known", &t.gcs_known),
        ("approach", &t.approach),
        ("approach_known", &t.approach_known),
        ("grasp", &t.grasp),
        ("grasp_known", &t.grasp_known),
    ] {
        let (dims, v) = values(x);
        f32s(&out.join(format!("{name}.npy")), &dims, &v)?;
    }
    let weights = model.weights();
    for (i, (_, shape, v)) in weights.iter().enumerate() {
        f32s(&out.join(format!("w{i}.npy")), shape, v)?;
    }
    let names: Vec<(&str, &Vec<usize>)> = weights.iter().map(|w| (w.0.as_str(), &w.1)).collect();
    std::fs::write(
        out.join("weights.json"),
        serde_json::to_vec_pretty(&names).expect("json"),
    )?;
    let loss0 = evaluate(
        &model.valid(),
        &cfg,
        &{
            let plain = dev.clone().without_autodiff();
            make_batch(&cfg, &refs, &plain)
        },
        &w,
    );
    // Two steps to warm up, then `steps` timed ones on the same batch.
    let mut optim = adam();
    let mut model = model;
    let mut losses = Vec::new();
    for _ in 0..2 {
        let (m, v) = step(model, &mut optim, &cfg, &b, &w, 1e-3);
        model = m;
        losses.push(v.total);
    }
    let t0 = Instant::now();
    for _ in 0..steps {
        let (m, v) = step(model, &mut optim, &cfg, &b, &w, 1e-3);
        model = m;
        losses.push(v.total);
    }
    let step_seconds = t0.elapsed().as_secs_f64() / steps as f64;
    let config = serde_json::json!({
        "net": cfg,
        "batch": batch,
        "loss_weights": w,
        "lr": 1e-3,
        "steps": steps,
        "burn": {
            "loss0": loss0,
            "losses": losses,
            "step_seconds": step_seconds,
            "index_seconds": index_seconds,
        },
    });
    std::fs::write(
        out.join("config.json"),
        serde_json::to_vec_pretty(&config).expect("json"),
    )?;
    println!(
        "burn: {:.1} ms per step (batch {batch}, preset {preset}), grouping indices {:.1} ms, loss {:.4}",
        step_seconds * 1e3,
        index_seconds * 1e3,
        loss0.total
    );
    Ok(())
}
