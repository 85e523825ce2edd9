//! Sim-GraspNet: PointNet++ (set abstraction down, feature propagation back up to every
//! point), then the affordance head per point, and at each seed the approach head (one logit
//! per approach class) and the grasp head (angles × depths logits at the seed's approach,
//! from the seeds inside a cylinder about that approach axis), as the released code has them.

use burn::module::Param;
use burn::nn::Linear;
use burn::prelude::*;

use super::NetConfig;
use super::indices::BatchIndices;
use super::layers::Mlp;
use crate::TrainError;

/// The network's raw outputs for a batch (flattened over the batch).
#[derive(Debug, Clone)]
pub struct Outputs {
    /// Predicted GCS per point, `[B·N]` (regression, no sigmoid).
    pub affordance: Tensor<1>,
    /// Approach logits per seed, `[B·M, classes]`.
    pub approach: Tensor<2>,
    /// Grasp logits per seed at its approach, `[B·M, angles·depths]`, index `a·depths + d`.
    pub grasp: Tensor<2>,
}

#[derive(Module, Debug)]
pub struct SimGraspNet {
    pub sa: Vec<Mlp>,
    pub fp: Vec<Mlp>,
    pub affordance: Mlp,
    pub approach_res: Mlp,
    pub approach_out: Mlp,
    pub cylinder: Mlp,
    pub grasp: Mlp,
}

fn ints(v: &[i32], device: &Device) -> Tensor<1, Int> {
    Tensor::from_data(TensorData::new(v.to_vec(), [v.len()]), device)
}

fn rows(v: &[f32], cols: usize, device: &Device) -> Tensor<2> {
    Tensor::from_data(TensorData::new(v.to_vec(), [v.len() / cols, cols]), device)
}

/// Push (path, layer) for every linear layer of `$net` into `$out`, using `$iter` (`iter` or
/// `iter_mut`) over the layer vectors.
macro_rules! for_each_linear {
    ($net:expr, $out:ident, $iter:ident) => {{
        let net = $net;
        for (l, m) in net.sa.$iter().enumerate() {
            for (i, x) in m.layers.$iter().enumerate() {
                $out.push((format!("sa.{l}.{i}"), x));
            }
        }
        for (j, m) in net.fp.$iter().enumerate() {
            for (i, x) in m.layers.$iter().enumerate() {
                $out.push((format!("fp.{j}.{i}"), x));
            }
        }
        for (i, x) in net.affordance.layers.$iter().enumerate() {
            $out.push((format!("affordance.{i}"), x));
        }
        for (i, x) in net.approach_res.layers.$iter().enumerate() {
            $out.push((format!("approach_res.{i}"), x));
        }
        for (i, x) in net.approach_out.layers.$iter().enumerate() {
            $out.push((format!("approach_out.{i}"), x));
        }
        for (i, x) in net.cylinder.layers.$iter().enumerate() {
            $out.push((format!("cylinder.{i}"), x));
        }
        for (i, x) in net.grasp.layers.$iter().enumerate() {
            $out.push((format!("grasp.{i}"), x));
        }
    }};
}

impl SimGraspNet {
    /// A network of shape `cfg` with weights drawn from `seed` (see `layers::linear`).
    pub fn new(cfg: &NetConfig, seed: u64, device: &Device) -> Self {
        let widths = cfg.sa_widths();
        let sa = cfg
            .sa
            .iter()
            .enumerate()
            .map(|(l, s)| {
                Mlp::new(
                    3 + widths[l],
                    &s.mlp,
                    false,
                    seed,
                    &format!("sa.{l}"),
                    device,
                )
            })
            .collect();
        let nl = cfg.sa.len();
        let mut coarse = widths[nl];
        let fp = cfg
            .fp
            .iter()
            .enumerate()
            .map(|(j, f)| {
                let skip = widths[nl - j - 1];
                let m = Mlp::new(coarse + skip, f, false, seed, &format!("fp.{j}"), device);
                coarse = *f.last().expect("checked");
                m
            })
            .collect();
        let p = cfg.point_width();
        let c = *cfg.cylinder_mlp.last().expect("checked");
        SimGraspNet {
            sa,
            fp,
            affordance: Mlp::new(p, &[cfg.head_width, 1], true, seed, "affordance", device),
            approach_res: Mlp::new(p, &[p], false, seed, "approach_res", device),
            approach_out: Mlp::new(
                p,
                &[cfg.approach_classes],
                true,
                seed,
                "approach_out",
                device,
            ),
            cylinder: Mlp::new(3 + p, &cfg.cylinder_mlp, false, seed, "cylinder", device),
            grasp: Mlp::new(
                c,
                &[cfg.head_width, cfg.grasp_logits()],
                true,
                seed,
                "grasp",
                device,
            ),
        }
    }

    /// Forward pass. `normals` is `[B·N, 3]`, the input points' normals (the backbone's
    /// input features; positions enter through `ix`).
    pub fn forward(&self, cfg: &NetConfig, normals: Tensor<2>, ix: &BatchIndices) -> Outputs {
        let x = self.backbone(cfg, normals, ix);
        let affordance = self.affordance_of(cfg, x.clone(), ix.batch);
        let (approach, seed) = self.approach_of(x, &ix.seeds);
        Outputs {
            affordance,
            approach,
            grasp: self.grasp_of(cfg, seed, &ix.cyl_idx, &ix.cyl_local),
        }
    }

    /// The backbone: per-point features `[B·N, point_width]`.
    pub fn backbone(&self, cfg: &NetConfig, normals: Tensor<2>, ix: &BatchIndices) -> Tensor<2> {
        let dev = normals.device();
        let b = ix.batch;
        let mut feats = vec![normals];
        for (l, sa) in cfg.sa.iter().enumerate() {
            let g = feats[l].clone().select(0, ints(&ix.sa_group[l], &dev));
            let x = Tensor::cat(vec![rows(&ix.sa_rel[l], 3, &dev), g], 1);
            let y = self.sa[l].forward(x);
            let c = y.dims()[1];
            let y = y
                .reshape([b * sa.npoint, sa.nsample, c])
                .max_dim(1)
                .reshape([b * sa.npoint, c]);
            feats.push(y);
        }
        let nl = cfg.sa.len();
        let mut x = feats[nl].clone();
        for j in 0..nl {
            let n = b * ix.levels[nl - j - 1];
            let g = x.select(0, ints(&ix.fp_idx[j], &dev));
            let c = g.dims()[1];
            let w = rows(&ix.fp_w[j], 1, &dev);
            let interp = (g * w).reshape([n, 3, c]).sum_dim(1).reshape([n, c]);
            x = self.fp[j].forward(Tensor::cat(vec![interp, feats[nl - j - 1].clone()], 1));
        }
        x
    }

    /// The affordance head over the backbone's features: `[B·N]`.
    pub fn affordance_of(&self, cfg: &NetConfig, x: Tensor<2>, batch: usize) -> Tensor<1> {
        self.affordance.forward(x).reshape([batch * cfg.points])
    }

    /// The approach head at `seeds` (flat point indices): the logits `[seeds, classes]`, and
    /// the seed features the grasp head groups (the features plus the approach residual).
    pub fn approach_of(&self, x: Tensor<2>, seeds: &[i32]) -> (Tensor<2>, Tensor<2>) {
        let dev = x.device();
        let seed = x.select(0, ints(seeds, &dev));
        let res = self.approach_res.forward(seed.clone());
        (self.approach_out.forward(res.clone()), seed + res)
    }

    /// The grasp head: each seed's cylinder (`cyl_idx` into the seeds, `cyl_local` their
    /// coordinates in its approach frame; `batch_indices` or `cylinder` computes them) gives
    /// its angle × depth logits `[seeds, angles·depths]`.
    pub fn grasp_of(
        &self,
        cfg: &NetConfig,
        seed: Tensor<2>,
        cyl_idx: &[i32],
        cyl_local: &[f32],
    ) -> Tensor<2> {
        let dev = seed.device();
        let m = seed.dims()[0];
        let g = seed.select(0, ints(cyl_idx, &dev));
        let y = self
            .cylinder
            .forward(Tensor::cat(vec![rows(cyl_local, 3, &dev), g], 1));
        let c = y.dims()[1];
        let y = y
            .reshape([m, cfg.cylinder_nsample, c])
            .max_dim(1)
            .reshape([m, c]);
        self.grasp.forward(y)
    }

    /// Every linear layer with its path, in a fixed order (the checkpoint's order).
    pub fn linears(&self) -> Vec<(String, &Linear)> {
        let mut out = Vec::new();
        for_each_linear!(self, out, iter);
        out
    }

    /// The same, mutably (to load a checkpoint).
    pub fn linears_mut(&mut self) -> Vec<(String, &mut Linear)> {
        let mut out = Vec::new();
        for_each_linear!(self, out, iter_mut);
        out
    }

    /// Every weight with its path and shape, in `linears` order: a canonical checkpoint
    /// (burn's own record stores random parameter ids, so its bytes differ run to run).
    pub fn weights(&self) -> Vec<(String, Vec<usize>, Vec<f32>)> {
        let mut out = Vec::new();
        for (path, l) in self.linears() {
            let w = l.weight.val();
            out.push((format!("{path}.weight"), w.dims().to_vec(), floats(w)));
            if let Some(b) = &l.bias {
                let b = b.val();
                out.push((format!("{path}.bias"), b.dims().to_vec(), floats(b)));
            }
        }
        out
    }

    /// Replace every weight from `weights` (as `weights()` gives them), on `device`. Every
    /// layer must be present with its shape.
    pub fn set_weights(
        &mut self,
        weights: &[(String, Vec<usize>, Vec<f32>)],
        device: &Device,
    ) -> Result<(), TrainError> {
        let by: std::collections::HashMap<&str, (&Vec<usize>, &Vec<f32>)> = weights
            .iter()
            .map(|(n, s, v)| (n.as_str(), (s, v)))
            .collect();
        let get = |name: &str, dims: &[usize]| -> Result<Vec<f32>, TrainError> {
            let (shape, v) = by
                .get(name)
                .ok_or_else(|| TrainError::Checkpoint(format!("no weight {name}")))?;
            if shape.as_slice() != dims || v.len() != dims.iter().product::<usize>() {
                return Err(TrainError::Checkpoint(format!(
                    "{name}: shape {shape:?} with {} values, the network has {dims:?}",
                    v.len()
                )));
            }
            Ok(v.to_vec())
        };
        for (path, l) in self.linears_mut() {
            let dims = l.weight.val().dims();
            let w = get(&format!("{path}.weight"), &dims)?;
            // The ids stay: the optimizer's state is keyed by them (`checkpoint`).
            let id = l.weight.id;
            l.weight = Param::from_data(TensorData::new(w, dims), device);
            l.weight.id = id;
            if let Some(b) = &l.bias {
                let (id, dims) = (b.id, b.val().dims());
                let v = get(&format!("{path}.bias"), &dims)?;
                let mut p = Param::from_data(TensorData::new(v, dims), device);
                p.id = id;
                l.bias = Some(p);
            }
        }
        Ok(())
    }
}

fn floats<const D: usize>(t: Tensor<D>) -> Vec<f32> {
    t.into_data()
        .convert::<f32>()
        .try_into_vec::<f32>()
        .expect("f32 weights")
}
