//! A trained network read back from the `train` stage's tables (`model_config` and
//! `model_weights`), for inference: what `evaluate` and `graspforge infer` run.

use arrow_array::RecordBatch;
use burn::prelude::*;
use graspforge_schemas::train as schema;
use graspforge_stages::columns::Rows;

use crate::TrainError;
use crate::example::ExampleOptions;
use crate::net::{NetConfig, SimGraspNet};

/// The network with the configuration it was trained under.
#[derive(Debug)]
pub struct Trained {
    pub cfg: NetConfig,
    /// How its training examples were made (the crop margin inference repeats).
    pub examples: ExampleOptions,
    pub net: SimGraspNet,
}

fn bad(m: impl std::fmt::Display) -> TrainError {
    TrainError::Checkpoint(m.to_string())
}

/// Load the committed model from its `model_config` and `model_weights` batches onto
/// `device` (a plain one: inference needs no autodiff).
pub fn load_trained(
    config: &[RecordBatch],
    weights: &[RecordBatch],
    device: &Device,
) -> Result<Trained, TrainError> {
    let json = config
        .iter()
        .find(|b| b.num_rows() > 0)
        .ok_or_else(|| bad("model_config has no row"))
        .and_then(|b| {
            Rows::new(schema::MODEL_CONFIG, b)
                .str("config", 0)
                .map_err(bad)
        })?;
    let v: serde_json::Value =
        serde_json::from_str(&json).map_err(|e| bad(format!("model_config.config: {e}")))?;
    let cfg: NetConfig = serde_json::from_value(v["net"].clone())
        .map_err(|e| bad(format!("model_config.config.net: {e}")))?;
    cfg.check()?;
    let examples: ExampleOptions = serde_json::from_value(v["examples"].clone())
        .map_err(|e| bad(format!("model_config.config.examples: {e}")))?;
    let mut list = Vec::new();
    for b in weights {
        let r = Rows::new(schema::MODEL_WEIGHTS, b);
        for i in 0..r.len() {
            let shape = r.u32_list("shape", i).map_err(bad)?;
            list.push((
                r.str("name", i).map_err(bad)?,
                shape.iter().map(|&d| d as usize).collect(),
                r.f32_list("values", i).map_err(bad)?,
            ));
        }
    }
    let mut net = SimGraspNet::new(&cfg, 0, device);
    net.set_weights(&list, device)?;
    Ok(Trained { cfg, examples, net })
}
