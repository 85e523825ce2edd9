//! Tables of the `scenes` stage.

use super::*;

pub const SCENES: &str = "scenes";
pub const SCENE_OBJECTS: &str = "scene_objects";

table! {
    pub fn scenes() {
        name: SCENES,
        version: 2,
        doc: "One row per assembled scene. Key: scene_id. World frame: z up, the table's top at z = 0. The support (table size and friction) is decided here once, and every later stage reads it from this row.",
        fields: vec![
            field("scene_id", DataType::Utf8, false, "", "stable id (zero-padded scene number)"),
            field("seed", DataType::UInt64, false, "", "the scene's own seed, derive_seed(recipe seed, scenes, scene_id)"),
            field("support", DataType::Utf8, false, "", "`table` or `bin`"),
            field("table_half", DataType::Float64, false, "m", "half size of the square table top"),
            field("table_friction", DataType::Float64, false, "", "friction of the table (and bin)"),
            field("split", DataType::Utf8, true, "", "`train`, `val` or `test`, from the `splits` rule (null without a splits stage)"),
            field("tag", DataType::Utf8, true, "", "`similar` or `novel` (test scenes of novel objects); null without a splits stage"),
            field("objects_drawn", DataType::UInt32, false, "", "instances drawn for the scene"),
            field("objects_kept", DataType::UInt32, false, "", "instances at rest in the workspace after settling"),
            field("steps", DataType::UInt32, false, "", "physics steps simulated (drops and settling)"),
            field("settled", DataType::Boolean, false, "", "every body slept or the kinetic energy stayed under the threshold before the step cap"),
            field("max_linvel", DataType::Float64, false, "m/s", "largest residual linear speed of a kept body"),
            field("max_angvel", DataType::Float64, false, "rad/s", "largest residual angular speed of a kept body"),
            field("kinetic_energy", DataType::Float64, false, "J", "total kinetic energy at the end"),
        ],
    }
}

table! {
    pub fn scene_objects() {
        name: SCENE_OBJECTS,
        version: 2,
        doc: "One row per instance drawn into a scene. Key: (scene_id, instance_id); object_id joins objects.object_id.",
        fields: vec![
            field("scene_id", DataType::Utf8, false, "", "joins scenes.scene_id"),
            field("instance_id", DataType::UInt32, false, "", "1-based, in drop order (0 is the table in clouds)"),
            field("object_id", DataType::Utf8, false, "", "joins objects.object_id"),
            field("position", fixed_list_of(DataType::Float64, 3), true, "m", "world position of the object frame's origin (its centre of mass); null if never simulated"),
            field("orientation", fixed_list_of(DataType::Float64, 4), true, "", "world orientation of the object frame, unit quaternion x, y, z, w; null if never simulated"),
            field("scale", DataType::Float64, false, "", "uniform scale of this instance's mesh (mass × scale³): 1, except the seeded draw of scenes.similar_scale for each instance of a similar-test scene"),
            field("removed", DataType::Boolean, false, "", "not part of the scene's final clutter"),
            field("removed_reason", DataType::Utf8, true, "", "why: `above_keep_height`, `outside_workspace`, `fell_off_table`, `object_rejected`"),
        ],
    }
}
