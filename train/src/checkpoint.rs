//! Epoch checkpoints: everything a training run needs to go on from the end of an epoch as if
//! it had never stopped. The weights, Adam's moments and step count, and the metric rows so
//! far. The epoch order and every augmentation draw are derived from (seed, epoch), so no
//! random state is saved. A resumed run ends with the same weights, bit for bit, as one that
//! was never interrupted (train/tests/learning.rs).
//!
//! Layout: a JSON header line, then the weights as little-endian f32 in header order, then
//! the optimizer record (burn's burnpack bytes, keyed by the parameter ids that
//! `net::layers` derives from each layer's path).

use burn::optim::{ModuleOptimizer, OptimizerRecord};
use burn::tensor::Bytes;
use serde::{Deserialize, Serialize};

use crate::TrainError;
use crate::net::SimGraspNet;

const FORMAT: u32 = 1;

/// One row of `training_metrics`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MetricRow {
    pub epoch: u32,
    pub split: String,
    pub examples: u32,
    /// affordance, approach, grasp, total.
    pub losses: [f64; 4],
    pub lr: f64,
    pub wall_seconds: f64,
    /// Spearman correlation of predicted vs true GCS at the grasp centres (val rows only).
    pub centre_spearman: Option<f64>,
}

/// A `MetricRow` with its floats as their bits: exact, and NaN or ∞ survive (JSON has
/// neither), so a resumed run's rows equal an uninterrupted one's.
#[derive(Serialize, Deserialize)]
struct RowBits {
    epoch: u32,
    split: String,
    examples: u32,
    losses: [u64; 4],
    lr: u64,
    wall_seconds: u64,
    centre_spearman: Option<u64>,
}

impl From<&MetricRow> for RowBits {
    fn from(r: &MetricRow) -> Self {
        RowBits {
            epoch: r.epoch,
            split: r.split.clone(),
            examples: r.examples,
            losses: r.losses.map(f64::to_bits),
            lr: r.lr.to_bits(),
            wall_seconds: r.wall_seconds.to_bits(),
            centre_spearman: r.centre_spearman.map(f64::to_bits),
        }
    }
}

impl From<RowBits> for MetricRow {
    fn from(r: RowBits) -> Self {
        MetricRow {
            epoch: r.epoch,
            split: r.split,
            examples: r.examples,
            losses: r.losses.map(f64::from_bits),
            lr: f64::from_bits(r.lr),
            wall_seconds: f64::from_bits(r.wall_seconds),
            centre_spearman: r.centre_spearman.map(f64::from_bits),
        }
    }
}

#[derive(Serialize, Deserialize)]
struct Header {
    format: u32,
    /// Epochs finished (the next one to run).
    epochs_done: u32,
    rows: Vec<RowBits>,
    weights: Vec<(String, Vec<usize>)>,
    optimizer_bytes: usize,
}

/// The state at the end of an epoch.
pub struct Checkpoint {
    pub epochs_done: u32,
    pub rows: Vec<MetricRow>,
    pub weights: Vec<(String, Vec<usize>, Vec<f32>)>,
    pub optimizer: Vec<u8>,
}

impl Checkpoint {
    /// Capture `model` and `optim` after `epochs_done` epochs.
    pub fn capture(
        epochs_done: u32,
        rows: &[MetricRow],
        model: &SimGraspNet,
        optim: &ModuleOptimizer,
    ) -> Result<Self, TrainError> {
        let optimizer = optim
            .to_record()
            .into_bytes()
            .map_err(|e| TrainError::Checkpoint(format!("optimizer state: {e}")))?
            .to_vec();
        Ok(Checkpoint {
            epochs_done,
            rows: rows.to_vec(),
            weights: model.weights(),
            optimizer,
        })
    }

    /// The optimizer state, for `ModuleOptimizer::load_record`.
    pub fn optimizer_record(&self) -> Result<OptimizerRecord, TrainError> {
        OptimizerRecord::from_bytes(Bytes::from_bytes_vec(self.optimizer.clone()))
            .map_err(|e| TrainError::Checkpoint(format!("optimizer state: {e}")))
    }

    pub fn to_bytes(&self) -> Vec<u8> {
        let header = Header {
            format: FORMAT,
            epochs_done: self.epochs_done,
            rows: self.rows.iter().map(RowBits::from).collect(),
            weights: self
                .weights
                .iter()
                .map(|(n, s, _)| (n.clone(), s.clone()))
                .collect(),
            optimizer_bytes: self.optimizer.len(),
        };
        let mut out = serde_json::to_vec(&header).expect("a header serialises");
        out.push(b'\n');
        for (_, _, v) in &self.weights {
            for x in v {
                out.extend_from_slice(&x.to_le_bytes());
            }
        }
        out.extend_from_slice(&self.optimizer);
        out
    }

    pub fn from_bytes(b: &[u8]) -> Result<Self, TrainError> {
        let bad = |m: String| TrainError::Checkpoint(m);
        let nl = b
            .iter()
            .position(|&c| c == b'\n')
            .ok_or_else(|| bad("no header line".into()))?;
        let h: Header =
            serde_json::from_slice(&b[..nl]).map_err(|e| bad(format!("header: {e}")))?;
        if h.format != FORMAT {
            return Err(bad(format!(
                "format {} (this build reads {FORMAT})",
                h.format
            )));
        }
        let mut at = nl + 1;
        let mut weights = Vec::with_capacity(h.weights.len());
        for (name, shape) in h.weights {
            let n: usize = shape.iter().product();
            let end = at + 4 * n;
            let raw = b
                .get(at..end)
                .ok_or_else(|| bad(format!("{name}: truncated")))?;
            let v = raw
                .chunks_exact(4)
                .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
                .collect();
            weights.push((name, shape, v));
            at = end;
        }
        if b.len() != at + h.optimizer_bytes {
            return Err(bad(format!(
                "{} bytes after the weights, the header says {}",
                b.len() - at,
                h.optimizer_bytes
            )));
        }
        Ok(Checkpoint {
            epochs_done: h.epochs_done,
            rows: h.rows.into_iter().map(MetricRow::from).collect(),
            weights,
            optimizer: b[at..].to_vec(),
        })
    }
}
