//! Tables of the `train` stage.

use super::*;

pub const TRAINING_METRICS: &str = "training_metrics";
pub const MODEL_WEIGHTS: &str = "model_weights";
pub const MODEL_CONFIG: &str = "model_config";

/// The key, in the `train` commit's provenance `timings`, of the seconds an epoch's pass over
/// a split (`train` or `val`) took: `epoch.0003.train_seconds`.
pub fn epoch_seconds_key(epoch: u32, split: &str) -> String {
    format!("epoch.{epoch:04}.{split}_seconds")
}

table! {
    pub fn training_metrics() {
        name: TRAINING_METRICS,
        version: 3,
        doc: "One row per (epoch, split): the loss terms averaged over the split's examples (train: during the epoch, as the weights moved; val: after it), with the learning rate. Key: (epoch, split). How long each pass took differs run to run, so it is not here: it sits in the commit's provenance (`timings`), which `train-report` reads.",
        fields: vec![
            field("epoch", DataType::UInt32, false, "", "0-based"),
            field("split", DataType::Utf8, false, "", "`train` or `val`"),
            field("examples", DataType::UInt32, false, "count", "examples the row averages over"),
            field("affordance", DataType::Float64, false, "", "masked Smooth L1 of the per-point affordance against the dense GCS"),
            field("approach", DataType::Float64, false, "", "masked BCE of the approach logits against the ADS targets"),
            field("grasp", DataType::Float64, false, "", "masked BCE of the grasp logits against the IGS"),
            field("total", DataType::Float64, false, "", "the weighted sum (train.affordance_weight, approach_weight, grasp_weight)"),
            field("lr", DataType::Float64, false, "", "learning rate of the epoch"),
            field("centre_spearman", DataType::Float64, true, "", "val rows: Spearman correlation of the predicted affordance vs the true GCS at the grasp centres a cloud sees, averaged over the val clouds that have at least 3 such centres and not all of one GCS (null on train rows, and when no cloud qualifies)"),
        ],
    }
}

table! {
    pub fn model_weights() {
        name: MODEL_WEIGHTS,
        version: 1,
        doc: "One row per weight tensor of the trained network, in a fixed order: the checkpoint, readable by any Parquet reader (a PyTorch state dict is `{name: tensor(values).reshape(shape)}`). Linear weights are [in, out]. Key: name.",
        fields: vec![
            field("name", DataType::Utf8, false, "", "layer path and `weight` or `bias`, e.g. `sa.0.1.weight`"),
            field("shape", list_of(DataType::UInt32), false, "", "tensor shape"),
            field("values", list_of(DataType::Float32), false, "", "row-major values"),
        ],
    }
}

table! {
    pub fn model_config() {
        name: MODEL_CONFIG,
        version: 1,
        doc: "One row: the resolved network configuration, loss weights and example options, as JSON. Key: none (one row).",
        fields: vec![
            field("preset", DataType::Utf8, false, "", "the `train.preset` the configuration came from"),
            field("config", DataType::Utf8, false, "", "JSON: {net, loss, examples, inputs}: inputs gives the shape of each array of one example as the loader feeds the network"),
        ],
    }
}
