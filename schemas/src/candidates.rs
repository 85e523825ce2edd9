//! Tables of the `candidates` stage.

use super::*;

pub const CANDIDATES: &str = "candidates";

table! {
    pub fn candidates() {
        name: CANDIDATES,
        version: 1,
        doc: "One row per grasp candidate: a centre's approach direction × in-plane angle × standoff. Key: (scene_id, instance_id, centre_id, direction_index, angle_index, depth_index); within a centre, candidate j = direction·(angles·depths) + angle·depths + depth (the released loader's order).",
        fields: vec![
            field("scene_id", DataType::Utf8, false, "", "joins scenes.scene_id"),
            field("instance_id", DataType::UInt32, false, "", "joins scene_objects.instance_id"),
            field("centre_id", DataType::UInt32, false, "", "joins centres.centre_id"),
            field("direction_index", DataType::UInt8, false, "", "index of the approach direction V at this centre"),
            field("angle_index", DataType::UInt8, false, "", "in-plane rotation A = π·angle_index/angles"),
            field("depth_index", DataType::UInt8, false, "", "standoff D = depth_min + depth_index·depth_step"),
            field("approach", fixed_list_of(DataType::Float32, 3), false, "", "unit approach vector V (gripper z), world frame"),
            field("approach_class", DataType::UInt16, false, "", "nearest of the 800 Fibonacci-lattice directions (schemas::lattice)"),
            field("position", fixed_list_of(DataType::Float32, 3), false, "m", "gripper origin = centre − D·V, world frame"),
            field("orientation", fixed_list_of(DataType::Float32, 4), false, "", "gripper frame [x y z]·Rz(A) as a unit quaternion x, y, z, w"),
        ],
    }
}
