//! The training loss, as released: Smooth L1 on the per-point affordance against the dense
//! GCS, BCE-with-logits on the approach logits against the ADS targets, and on the grasp
//! logits against the IGS, each averaged over the entries whose target is known (an unknown
//! target is masked out, never read as a failure), weighted 45 / 95 / 70 by default.

use burn::prelude::*;
use burn::tensor::activation::log_sigmoid;
use serde::{Deserialize, Serialize};

use crate::net::Outputs;

/// Weights of the three terms.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct LossWeights {
    pub affordance: f32,
    pub approach: f32,
    pub grasp: f32,
}

impl Default for LossWeights {
    /// The released code's 45 / 95 / 70.
    fn default() -> Self {
        LossWeights {
            affordance: 45.0,
            approach: 95.0,
            grasp: 70.0,
        }
    }
}

/// The batch's targets and their known-masks, flattened as the outputs are.
#[derive(Debug, Clone)]
pub struct TargetTensors {
    pub gcs: Tensor<2>,
    pub gcs_known: Tensor<2>,
    pub approach: Tensor<2>,
    pub approach_known: Tensor<2>,
    pub grasp: Tensor<2>,
    pub grasp_known: Tensor<2>,
}

/// The loss terms (each a masked mean) and their weighted sum.
#[derive(Debug, Clone)]
pub struct LossParts {
    pub affordance: Tensor<1>,
    pub approach: Tensor<1>,
    pub grasp: Tensor<1>,
    pub total: Tensor<1>,
}

/// Smooth L1 (β = 1), elementwise.
pub fn smooth_l1(pred: Tensor<2>, target: Tensor<2>) -> Tensor<2> {
    let e = pred - target;
    let a = e.clone().abs();
    (a.clone() - 0.5).mask_where(a.lower_elem(1.0), e.square() * 0.5)
}

/// BCE with logits, elementwise and stable: (1 − t)·x − log σ(x).
pub fn bce_logits(x: Tensor<2>, t: Tensor<2>) -> Tensor<2> {
    (t.neg() + 1.0) * x.clone() - log_sigmoid(x)
}

/// Σ(x·mask) / max(Σ mask, 1), summed row by row first (a fixed reduction order, so the value
/// does not depend on the thread count).
pub fn masked_mean(x: Tensor<2>, mask: Tensor<2>) -> Tensor<1> {
    let num = (x * mask.clone()).sum_dim(1).sum();
    let den = mask.sum_dim(1).sum().clamp_min(1.0);
    num / den
}

pub fn loss(out: &Outputs, t: &TargetTensors, w: &LossWeights) -> LossParts {
    let n = out.affordance.dims()[0];
    let aff = out.affordance.clone().reshape([n, 1]);
    let affordance = masked_mean(smooth_l1(aff, t.gcs.clone()), t.gcs_known.clone());
    let approach = masked_mean(
        bce_logits(out.approach.clone(), t.approach.clone()),
        t.approach_known.clone(),
    );
    let grasp = masked_mean(
        bce_logits(out.grasp.clone(), t.grasp.clone()),
        t.grasp_known.clone(),
    );
    let total =
        affordance.clone() * w.affordance + approach.clone() * w.approach + grasp.clone() * w.grasp;
    LossParts {
        affordance,
        approach,
        grasp,
        total,
    }
}
