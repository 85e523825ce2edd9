//! From a cloud to ranked grasps with a trained Sim-GraspNet, as the paper's policy does it.

mod decode;
mod policy;
mod predict;
mod prompt;

pub use decode::{Grid, best_classes, decode_cells, decode_seed, sigmoid};
pub use policy::{InferOptions, Policy, refine};
pub use predict::{ABOVE_TABLE, Crop, Prediction, predict, prepare};
pub use prompt::{BoxesFile, Detector, select_in_box};
