//! Layers: a shared MLP (a 1×1 convolution is a linear map over the channels of every point)
//! and a deterministic initialisation keyed by each layer's path.

use burn::module::{Param, ParamId};
use burn::nn::Linear;
use burn::prelude::*;
use burn::tensor::activation::relu;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// A linear layer `d_in → d_out` with PyTorch's default initialisation, U(−k, k) with
/// k = 1/√d_in for weights and bias, drawn from a stream seeded by (seed, path): the same
/// seed gives the same weights whatever the order layers are built or first used in.
pub fn linear(d_in: usize, d_out: usize, seed: u64, path: &str, device: &Device) -> Linear {
    let mut rng =
        ChaCha8Rng::seed_from_u64(graspforge_pipeline::derive_seed(seed, "train.init", path));
    let k = 1.0 / (d_in as f32).sqrt();
    let mut draw = |n: usize| -> Vec<f32> { (0..n).map(|_| rng.random_range(-k..k)).collect() };
    let w = draw(d_in * d_out);
    let b = draw(d_out);
    Linear {
        weight: param(
            TensorData::new(w, [d_in, d_out]),
            &format!("{path}.weight"),
            device,
        ),
        bias: Some(param(
            TensorData::new(b, [d_out]),
            &format!("{path}.bias"),
            device,
        )),
    }
}

/// A trainable parameter whose id is derived from its path, not drawn at random: the
/// optimizer's state is keyed by parameter id, so a checkpoint's Adam moments find their
/// weights again in a network built afresh (`checkpoint`).
pub fn param<const D: usize>(data: TensorData, path: &str, device: &Device) -> Param<Tensor<D>> {
    let mut p = Param::from_data(data, device);
    p.id = ParamId::from(graspforge_pipeline::derive_seed(0, "train.param", path));
    p
}

/// Linear layers with a ReLU after each (and after the last unless `last_linear`).
#[derive(Module, Debug)]
pub struct Mlp {
    pub layers: Vec<Linear>,
    pub last_linear: bool,
}

impl Mlp {
    /// `d_in → widths[0] → … → widths[last]`.
    pub fn new(
        d_in: usize,
        widths: &[usize],
        last_linear: bool,
        seed: u64,
        path: &str,
        device: &Device,
    ) -> Self {
        let mut layers = Vec::with_capacity(widths.len());
        let mut d = d_in;
        for (i, &w) in widths.iter().enumerate() {
            layers.push(linear(d, w, seed, &format!("{path}.{i}"), device));
            d = w;
        }
        Mlp {
            layers,
            last_linear,
        }
    }

    /// Over the last dimension of `[rows, d_in]`.
    pub fn forward(&self, mut x: Tensor<2>) -> Tensor<2> {
        let n = self.layers.len();
        for (i, l) in self.layers.iter().enumerate() {
            x = l.forward(x);
            if !(self.last_linear && i + 1 == n) {
                x = relu(x);
            }
        }
        x
    }
}
