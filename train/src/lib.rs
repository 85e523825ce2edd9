//! Sim-GraspNet in burn: a PointNet++ backbone with the affordance, approach and grasp heads
//! of the released Sim-Grasp code, its masked losses, and training examples assembled from a
//! graspforge dataset's shards (the same targets `export --training` writes).
//!
//! Grouping indices (farthest point sampling, ball and cylinder queries, 3-NN interpolation
//! weights) are computed on the CPU from the input points and carry no gradient; every gather,
//! MLP and reduction after them is a burn tensor operation, so gradients flow to every weight.
//!
//! Kept out of the engine's and the physics' crates: only this crate compiles burn.

pub mod batch;
pub mod checkpoint;
pub mod error;
pub mod example;
pub mod fit;
pub mod loss;
pub mod metrics;
pub mod net;
pub mod stage;
pub mod trained;

pub use error::TrainError;
pub use example::{Example, ExampleOptions, build_example, crop_xy, normalisation};
pub use loss::{LossParts, LossWeights};
pub use net::{NetConfig, SimGraspNet};
pub use stage::{Train, TrainParams};
pub use trained::{Trained, load_trained};
