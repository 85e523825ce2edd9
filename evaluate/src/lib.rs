//! Grasps from a trained Sim-GraspNet and their evaluation in simulation.
//!
//! - `infer/`: the network's predictions on a cloud (`predict`), decoded into 6-DOF gripper
//!   poses (`decode`), refined as the paper's policy refines them (`refine`: a model-free
//!   collision check of the gripper's boxes against the cloud, NMS, a score threshold), and
//!   restricted to a prompted target (`prompt`: a 2-D box in a view; `Detector`, the hook for
//!   a user's open-vocabulary detector).
//! - `baselines`: the GPD-like antipodal sampler and random collision-free grasps.
//! - `execute`: a grasp executed by the `tug` trial that labels the dataset, and the scene
//!   re-settled after an object is removed (clutter removal).
//! - `stage/`: the `evaluate` stage (AP on the test scenes, clutter removal on fresh scenes of
//!   novel objects) and `eval_summary` (the AP, GSR and DR table).
//! - `cloud`: point clouds from PLY, Parquet (the `clouds` schema) or npz files, checked.

pub mod baselines;
pub mod cloud;
pub mod error;
pub mod execute;
pub mod grasp;
pub mod infer;
pub mod stage;

pub use cloud::PointCloud;
pub use error::EvalError;
pub use grasp::{Grasp, GripperBoxes};
pub use stage::{EvalSummary, Evaluate, EvaluateParams};
