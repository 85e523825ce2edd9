//! A batch: examples stacked into tensors, with their grouping indices.

use burn::prelude::*;

use crate::example::Example;
use crate::loss::TargetTensors;
use crate::net::{BatchIndices, IndexInput, NetConfig, batch_indices};

/// What one training step consumes.
#[derive(Debug, Clone)]
pub struct Batch {
    /// Input normals `[B·N, 3]` (the backbone's input features).
    pub normals: Tensor<2>,
    pub ix: BatchIndices,
    pub targets: TargetTensors,
}

fn t2(v: Vec<f32>, cols: usize, device: &Device) -> Tensor<2> {
    let n = v.len() / cols;
    Tensor::from_data(TensorData::new(v, [n, cols]), device)
}

/// Stack `examples` (each of shape `cfg`) on `device`.
pub fn make_batch(cfg: &NetConfig, examples: &[&Example], device: &Device) -> Batch {
    let inputs: Vec<IndexInput> = examples
        .iter()
        .map(|e| IndexInput {
            points: &e.points,
            seeds: &e.seeds,
            approach: &e.grasp_direction,
        })
        .collect();
    let ix = batch_indices(cfg, &inputs);
    let cat = |f: &dyn Fn(&Example) -> &Vec<f32>| -> Vec<f32> {
        examples.iter().flat_map(|e| f(e).iter().copied()).collect()
    };
    let normals: Vec<f32> = examples
        .iter()
        .flat_map(|e| e.normals.iter().flatten().copied())
        .collect();
    let v = cfg.approach_classes;
    let ad = cfg.grasp_logits();
    Batch {
        normals: t2(normals, 3, device),
        ix,
        targets: TargetTensors {
            gcs: t2(cat(&|e| &e.gcs), 1, device),
            gcs_known: t2(cat(&|e| &e.gcs_known), 1, device),
            approach: t2(cat(&|e| &e.approach), v, device),
            approach_known: t2(cat(&|e| &e.approach_known), v, device),
            grasp: t2(cat(&|e| &e.grasp), ad, device),
            grasp_known: t2(cat(&|e| &e.grasp_known), ad, device),
        },
    }
}
