//! Object sets and meshes: reading OBJ / STL / PLY, cleaning and measuring meshes, convex
//! decomposition, the built-in procedural set, and folder sets with metadata. The recipes
//! shipped with graspforge live in `datasets/recipes/`.

pub mod builtin;
pub mod error;
pub mod fill;
pub mod folder;
pub mod gripper;
pub mod mesh;
pub mod process;

pub use error::{MeshError, SetError};

/// Metres per unit, for the unit names metadata may use.
pub fn unit_scale(units: &str) -> Option<f64> {
    match units {
        "m" => Some(1.0),
        "cm" => Some(0.01),
        "mm" => Some(0.001),
        "in" => Some(0.0254),
        _ => None,
    }
}
