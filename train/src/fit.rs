//! Optimisation steps: forward, the masked loss, backward, Adam.

use burn::optim::{AdamConfig, GradientsParams, ModuleOptimizer};
use burn::prelude::*;
use serde::Serialize;

use crate::batch::Batch;
use crate::loss::{LossWeights, loss};
use crate::net::{NetConfig, SimGraspNet};

/// The loss terms of one step, as numbers.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct LossValues {
    pub affordance: f32,
    pub approach: f32,
    pub grasp: f32,
    pub total: f32,
}

/// Adam as released (β 0.9 / 0.999, no weight decay), with PyTorch's ε = 1e-8.
pub fn adam() -> ModuleOptimizer {
    AdamConfig::new().with_epsilon(1e-8).init()
}

/// The loss of `model` on `batch`, without a backward pass.
pub fn evaluate(
    model: &SimGraspNet,
    cfg: &NetConfig,
    batch: &Batch,
    w: &LossWeights,
) -> LossValues {
    evaluate_with_affordance(model, cfg, batch, w).0
}

/// The same, with the predicted affordance per point (`[B·N]`, batch-major).
pub fn evaluate_with_affordance(
    model: &SimGraspNet,
    cfg: &NetConfig,
    batch: &Batch,
    w: &LossWeights,
) -> (LossValues, Vec<f32>) {
    let out = model.forward(cfg, batch.normals.clone(), &batch.ix);
    let l = loss(&out, &batch.targets, w);
    let a = out
        .affordance
        .into_data()
        .convert::<f32>()
        .try_into_vec::<f32>()
        .expect("f32 affordance");
    (values(&l), a)
}

fn values(l: &crate::loss::LossParts) -> LossValues {
    let s = |t: &Tensor<1>| t.clone().into_scalar::<f32>();
    LossValues {
        affordance: s(&l.affordance),
        approach: s(&l.approach),
        grasp: s(&l.grasp),
        total: s(&l.total),
    }
}

/// One step on `batch` at learning rate `lr`; `model` must live on an autodiff device.
/// Returns the updated model and the loss before the update.
pub fn step(
    model: SimGraspNet,
    optim: &mut ModuleOptimizer,
    cfg: &NetConfig,
    batch: &Batch,
    w: &LossWeights,
    lr: f64,
) -> (SimGraspNet, LossValues) {
    let out = model.forward(cfg, batch.normals.clone(), &batch.ix);
    let l = loss(&out, &batch.targets, w);
    let v = values(&l);
    let grads = GradientsParams::from_grads(l.total.backward(), &model);
    (optim.step(lr, model, grads), v)
}
