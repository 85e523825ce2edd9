//! Tables of the `collision` stage.

use super::*;

pub const COLLISIONS: &str = "collisions";

table! {
    pub fn collisions() {
        name: COLLISIONS,
        version: 2,
        doc: "One row per candidate: the four-box gripper check. Key: (scene_id, instance_id, centre_id, direction_index, angle_index, depth_index), as candidates.",
        fields: vec![
            field("scene_id", DataType::Utf8, false, "", "joins candidates"),
            field("instance_id", DataType::UInt32, false, "", "joins candidates"),
            field("centre_id", DataType::UInt32, false, "", "joins candidates"),
            field("direction_index", DataType::UInt8, false, "", "joins candidates"),
            field("angle_index", DataType::UInt8, false, "", "joins candidates"),
            field("depth_index", DataType::UInt8, false, "", "joins candidates"),
            field("pass", DataType::Boolean, true, "", "fingers and base free, closing region on the target: goes on to simulation; null if not checked (object_cap)"),
            field("quality", DataType::Float32, true, "", "checks passed / boxes (the released collision quality); null if not checked (object_cap)"),
            field("reason", DataType::Utf8, false, "", "`pass`, the first failing check (`<box>_collision`, `<box>_empty`), or `object_cap` (not checked: the object had reached collision.object_cap passes in its seeded check order)"),
            field("overlap", list_of(DataType::Float32), false, "", "per gripper box, in the gripper file's order: fraction of its volume inside the target (empty if not checked)"),
        ],
    }
}
