//! The trainer-ready view `graspforge export --training` writes (outside the store).

use super::*;

pub const TRAINING: &str = "training";

table! {
    pub fn training() {
        name: TRAINING,
        version: 2,
        doc: "One row per point cloud (MV or SV), everything a grasp network trains on, in the world frame. Files: OUT/split=<split>/scene-<id>.parquet. Centre, approach and grasp targets are the scene's (the same for all its clouds); approach and grasp targets are sparse: a (centre, class[, angle, depth]) pair not listed scores 0 (a grasp not listed failed collision); listed pairs whose score is unknown have known = 0.",
        let l = |n: &'static str, t: DataType, unit: &'static str, doc: &'static str| { field(n, list_of(t), false, unit, doc) };
        fields: vec![
            field("scene_id", DataType::Utf8, false, "", "joins scenes"),
            field("cloud_id", DataType::UInt32, false, "", "joins clouds"),
            field("kind", DataType::Utf8, false, "", "`mv` or `sv`"),
            field("split", DataType::Utf8, false, "", "`train`, `val`, `test`, or `all` without a splits stage"),
            field("tag", DataType::Utf8, false, "", "`similar` or `novel`"),
            field("num_points", DataType::UInt32, false, "", "points kept (at most --points; a cloud with fewer keeps all)"),
            l("points", DataType::Float32, "m", "x, y, z per point, flattened; a seeded uniform subset of the cloud"),
            l("normals", DataType::Float32, "", "unit normal per point, flattened"),
            l("instance_ids", DataType::UInt32, "", "object instance per point (0 = table)"),
            l("gcs", DataType::Float32, "", "dense GCS target per point: mean normalised GCS of the 2 nearest grasp centres, those with an unknown GCS left out (0 on the table, and where gcs_known is 0)"),
            l("gcs_known", DataType::UInt8, "", "1 where the point's gcs rests on a known centre GCS (always on the table); 0: mask it"),
            l("centre_positions", DataType::Float32, "m", "grasp centres, x, y, z flattened"),
            l("centre_instances", DataType::UInt32, "", "object instance per centre"),
            l("centre_gcs", DataType::Float32, "", "normalised GCS per centre (0 where centre_gcs_known is 0)"),
            l("centre_gcs_known", DataType::UInt8, "", "1 where the centre's normalised GCS is known (a centre without candidates scores a known 0); 0 where it is null (a centre with passing candidates and no trial, or a zero range)"),
            l("approach_centre", DataType::UInt32, "", "index into the centre lists"),
            l("approach_class", DataType::UInt16, "", "approach class (schemas::lattice)"),
            l("approach_score", DataType::Float32, "", "released-loader ADS, normalised over the centre's directions (two directions in one class: the larger); 0 where approach_known is 0"),
            l("approach_binary", DataType::UInt8, "", "1 where approach_score > scores.binary_threshold"),
            l("approach_known", DataType::UInt8, "", "1 where the pair's score is known; 0 where it is null: mask it (unlisted pairs are 0)"),
            l("grasp_centre", DataType::UInt32, "", "grasps but the collision failures: index into the centre lists"),
            l("grasp_class", DataType::UInt16, "", "approach class"),
            l("grasp_angle", DataType::UInt8, "", "angle index (A = π·a/12)"),
            l("grasp_depth", DataType::UInt8, "", "depth index (D = 0.01·(d+1))"),
            l("grasp_igs", DataType::UInt8, "", "IGS (1 success, 0 failure; 0 where grasp_known is 0)"),
            l("grasp_known", DataType::UInt8, "", "1 for a grasp simulated to a decided outcome; 0 for one that passed collision but was not simulated or whose trial was unstable, or that collision never checked: mask it"),
        ],
    }
}
