//! Tables of the `clouds` stage.

use super::*;

pub const VIEWS: &str = "views";
pub const CLOUDS: &str = "clouds";

table! {
    pub fn views() {
        name: VIEWS,
        version: 1,
        doc: "One row per virtual camera of a scene. Key: (scene_id, view_id). Camera axes: x right, y down, z forward (OpenCV).",
        let f = |n, doc| field(n, DataType::Float64, false, "px", doc);
        fields: vec![
            field("scene_id", DataType::Utf8, false, "", "joins scenes.scene_id"),
            field("view_id", DataType::UInt32, false, "", "0-based; multi-view cameras first"),
            field("kind", DataType::Utf8, false, "", "`mv` (fixed multi-view rig) or `sv` (random single view)"),
            field("position", fixed_list_of(DataType::Float64, 3), false, "m", "camera centre, world frame"),
            field("orientation", fixed_list_of(DataType::Float64, 4), false, "", "camera-to-world rotation, unit quaternion x, y, z, w"),
            field("width", DataType::UInt32, false, "px", "image width"),
            field("height", DataType::UInt32, false, "px", "image height"),
            f("fx", "focal length along x"),
            f("fy", "focal length along y"),
            f("cx", "principal point x"),
            f("cy", "principal point y"),
        ],
    }
}

table! {
    pub fn clouds() {
        name: CLOUDS,
        version: 1,
        doc: "One row per point cloud: the merged multi-view cloud (kind `mv`) and each single view (kind `sv`). Key: (scene_id, cloud_id).",
        fields: vec![
            field("scene_id", DataType::Utf8, false, "", "joins scenes.scene_id"),
            field("cloud_id", DataType::UInt32, false, "", "0 is the merged multi-view cloud; then one per single view"),
            field("kind", DataType::Utf8, false, "", "`mv` or `sv`"),
            field("view_ids", list_of(DataType::UInt32), false, "", "views (views.view_id) merged into this cloud"),
            field("num_points", DataType::UInt32, false, "", "points in the cloud"),
            field("points", list_of(DataType::Float32), false, "m", "flat x,y,z triples, world frame"),
            field("normals", list_of(DataType::Float32), false, "", "flat unit normals of the hit triangles, oriented towards the camera"),
            field("instance_ids", list_of(DataType::UInt32), false, "", "per point: scene_objects.instance_id hit, 0 for the table"),
        ],
    }
}
