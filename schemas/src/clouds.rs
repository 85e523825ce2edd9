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

pub const MV_IMAGES: &str = "mv_images";
pub const SV_IMAGES: &str = "sv_images";
/// The points form of a cloud (not stored by `clouds`): what `infer` reads from a Parquet file.
pub const CLOUD_POINTS: &str = "cloud_points";

table! {
    pub fn clouds() {
        name: CLOUDS,
        version: 2,
        doc: "One row per point cloud: the merged multi-view cloud (kind `mv`) and each single view (kind `sv`). Key: (scene_id, cloud_id). The points are not stored here: a cloud is its views' pixels (`mv_images` / `sv_images`) rebuilt into points in `view_ids` order, then thinned by the row's voxel_size and max_points (`graspforge_stages::clouds::SceneClouds` does both).",
        fields: vec![
            field("scene_id", DataType::Utf8, false, "", "joins scenes.scene_id"),
            field("cloud_id", DataType::UInt32, false, "", "0 is the merged multi-view cloud; then one per single view"),
            field("kind", DataType::Utf8, false, "", "`mv` or `sv`"),
            field("view_ids", list_of(DataType::UInt32), false, "", "views (views.view_id) merged into this cloud, in merge order"),
            field("num_points", DataType::UInt32, false, "", "points in the cloud after thinning"),
            field("voxel_size", DataType::Float64, false, "m", "voxel-grid thinning cell applied on rebuild (first point per voxel in merge order); 0 = none"),
            field("max_points", DataType::UInt32, false, "", "seeded subsample to at most this many points, applied on rebuild after the voxel grid; 0 = all"),
            field("thin_seed", DataType::UInt64, false, "", "seed of that subsample"),
        ],
    }
}

table! {
    /// A view's pixels, compressed (the layout `mv_images` and `sv_images` share).
    pub fn mv_images() {
        name: MV_IMAGES,
        version: 1,
        doc: "One row per view of the multi-view rig: its depth, normal and instance images, losslessly compressed after quantisation (what cloud 0 is rebuilt from). Key: (scene_id, view_id). Encoding `gfimg1`, per pixel in row-major order: `instances` holds varint(instance_id + 1), 0 where the ray hit nothing; for each hit pixel, `depth` holds the zigzag varint residual of round(ray length / depth_quantum) against a linear prediction from the two pixels to its left (the one left, or the one above, where those are not hits), and `normals` the residuals of the octahedral 16-bit encoding against the previous hit pixel in the row (or above); each stream is zstd-compressed. A point is the view's camera ray through the pixel centre at that length.",
        fields: image_fields(),
    }
}

table! {
    pub fn sv_images() {
        name: SV_IMAGES,
        version: 1,
        doc: "One row per single view: the `mv_images` layout and encoding. Kept in its own table so that a reader of the merged cloud (centres) reads none of the single views. Key: (scene_id, view_id).",
        fields: image_fields(),
    }
}

fn image_fields() -> Vec<Field> {
    vec![
        field(
            "scene_id",
            DataType::Utf8,
            false,
            "",
            "joins scenes.scene_id",
        ),
        field("view_id", DataType::UInt32, false, "", "views.view_id"),
        field(
            "encoding",
            DataType::Utf8,
            false,
            "",
            "`gfimg1` (see the table's doc)",
        ),
        field(
            "num_hits",
            DataType::UInt32,
            false,
            "",
            "pixels whose ray hit the table or an object",
        ),
        field(
            "depth_quantum",
            DataType::Float64,
            false,
            "m",
            "depth step: a rebuilt point lies within half of it of the rendered one, along the ray",
        ),
        field(
            "depth",
            DataType::Binary,
            false,
            "",
            "zstd stream of depth residuals, one per hit pixel",
        ),
        field(
            "normals",
            DataType::Binary,
            false,
            "",
            "zstd stream of octahedral normal residuals (2 per hit pixel, 16 bits each: at most 0.006° off)",
        ),
        field(
            "instances",
            DataType::Binary,
            false,
            "",
            "zstd stream of instance_id + 1 per pixel, 0 = no hit",
        ),
    ]
}

table! {
    pub fn cloud_points() {
        name: CLOUD_POINTS,
        version: 1,
        doc: "A cloud as points (not stored by `clouds`): the layout `graspforge infer` reads from a Parquet file, as the float-point form of a rebuilt cloud. Key: (scene_id, cloud_id).",
        fields: vec![
            field("scene_id", DataType::Utf8, false, "", "joins scenes.scene_id"),
            field("cloud_id", DataType::UInt32, false, "", "clouds.cloud_id"),
            field("kind", DataType::Utf8, false, "", "`mv` or `sv`"),
            field("view_ids", list_of(DataType::UInt32), false, "", "views merged into this cloud"),
            field("num_points", DataType::UInt32, false, "", "points in the cloud"),
            field("points", list_of(DataType::Float32), false, "m", "flat x,y,z triples, world frame"),
            field("normals", list_of(DataType::Float32), false, "", "flat unit normals of the hit triangles, oriented towards the camera"),
            field("instance_ids", list_of(DataType::UInt32), false, "", "per point: scene_objects.instance_id hit, 0 for the table"),
        ],
    }
}
