//! Tables of the `centres` stage.

use super::*;

pub const CENTRES: &str = "centres";

table! {
    pub fn centres() {
        name: CENTRES,
        version: 1,
        doc: "One row per grasp centre: points of an instance's multi-view cloud picked by farthest point sampling. Key: (scene_id, instance_id, centre_id).",
        fields: vec![
            field("scene_id", DataType::Utf8, false, "", "joins scenes.scene_id"),
            field("instance_id", DataType::UInt32, false, "", "joins scene_objects.instance_id"),
            field("centre_id", DataType::UInt32, false, "", "0-based pick order (0 is the deterministic start)"),
            field("point_index", DataType::UInt32, false, "", "index of the point in the scene's merged multi-view cloud (clouds.cloud_id 0)"),
            field("position", fixed_list_of(DataType::Float64, 3), false, "m", "world position"),
            field("normal", fixed_list_of(DataType::Float64, 3), false, "", "unit surface normal at the point (facing the camera that saw it)"),
        ],
    }
}
