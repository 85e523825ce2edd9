//! What several stages share: reading columns and arrays, reading upstream inputs, object
//! bodies, scene geometry, the camera and renderer, the gripper frame, and the training
//! targets a scene's scores give. Nothing here
//! belongs to one stage.

pub mod arrays;
pub mod bodies;
pub(crate) mod bounds;
pub mod bvh;
pub mod camera;
pub mod choices;
pub mod columns;
pub mod geometry;
pub mod gripper_frame;
pub mod inputs;
pub mod render;
pub mod split_rule;
pub mod targets;
