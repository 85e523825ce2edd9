//! The network: configuration and presets, layers, the PointNet++ backbone and the heads.

mod config;
mod indices;
mod layers;
mod model;

pub use config::{NetConfig, SaConfig};
pub use indices::{BatchIndices, IndexInput, approach_frame, batch_indices, cylinder};
pub use layers::Mlp;
pub use model::{Outputs, SimGraspNet};
