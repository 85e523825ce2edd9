//! What several stages share: reading columns and arrays, reading upstream inputs, object
//! bodies, scene geometry, the camera and renderer, and the gripper frame. Nothing here
//! belongs to one stage.

pub mod arrays;
pub mod bodies;
pub mod camera;
pub mod choices;
pub mod columns;
pub mod geometry;
pub mod gripper_frame;
pub mod inputs;
pub mod render;
pub mod split_rule;
