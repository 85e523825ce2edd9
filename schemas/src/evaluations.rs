//! Tables of the `evaluate` and `eval_summary` stages.

use super::*;

pub const EVALUATIONS: &str = "evaluations";
pub const EVALUATION_CLOUDS: &str = "evaluation_clouds";
pub const EVALUATION_SUMMARY: &str = "evaluation_summary";
pub const GRASPS: &str = "grasps";

/// One row of `evaluation_summary`, as `eval_summary` writes it and `eval-report` reads it.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct SummaryRow {
    pub task: String,
    pub method: String,
    pub split: String,
    pub cloud_kind: String,
    pub metric: String,
    /// Percent; None when nothing was evaluated.
    pub value: Option<f64>,
    pub clouds: u32,
    pub empty_clouds: u32,
    pub grasps: u32,
    pub mean_kept: f64,
}

/// The grasp policies an evaluation compares, in report order.
pub const METHODS: [&str; 3] = ["model", "gpd", "random"];

table! {
    pub fn evaluations() {
        name: EVALUATIONS,
        version: 1,
        doc: "One row per grasp executed in simulation by an evaluation: the AP task (a test scene's cloud, its top-ranked kept grasps) or the clutter-removal task (a fresh scene, the best grasp of each round). Key: (scene_id, task, method, cloud_id, round, rank).",
        fields: vec![
            field("scene_id", DataType::Utf8, false, "", "ap: joins scenes.scene_id; clutter: `clutter-<k>`, a scene dropped fresh by the evaluation"),
            field("task", DataType::Utf8, false, "", "`ap` or `clutter`"),
            field("split", DataType::Utf8, false, "", "`similar` or `novel` (clutter scenes are of novel objects)"),
            field("method", DataType::Utf8, false, "", "`model` (the trained Sim-GraspNet), `gpd` (antipodal sampling baseline) or `random` (random collision-free grasps)"),
            field("cloud_id", DataType::UInt32, false, "", "ap: clouds.cloud_id; clutter: 0"),
            field("cloud_kind", DataType::Utf8, false, "", "`sv` or `mv`"),
            field("round", DataType::UInt32, false, "", "clutter: 0-based round of the scene; ap: 0"),
            field("rank", DataType::UInt32, false, "", "0-based rank among the method's kept grasps for this cloud, best first"),
            field("kept", DataType::UInt32, false, "count", "grasps the method kept for this cloud (after collision check, NMS and the score threshold); AP's top k% are of this count"),
            field("score", DataType::Float32, false, "", "the method's score of the grasp (model: predicted IGS, sigmoid of the grasp logit)"),
            field("position", fixed_list_of(DataType::Float32, 3), false, "m", "gripper origin, world frame (the `candidates` convention: centre − D·V)"),
            field("orientation", fixed_list_of(DataType::Float32, 4), false, "", "gripper frame (z approach, y closing) as a unit quaternion x, y, z, w"),
            field("target_instance", DataType::UInt32, true, "", "the instance with the most cloud points between the fingers, the object the trial must lift; null when no object point lies between them (outcome `no_target`, not simulated)"),
            field("outcome", DataType::Utf8, false, "", "the `tug` trial's outcome (simulations.tug_outcome), or `no_target` when no object point lies between the fingers (a failure, not simulated)"),
            field("success", DataType::Boolean, false, "", "outcome = success"),
        ],
    }
}

table! {
    pub fn evaluation_clouds() {
        name: EVALUATION_CLOUDS,
        version: 1,
        doc: "One row per (cloud, method) an evaluation ran a policy on, whether or not it kept a grasp: what AP averages over (a cloud with no kept grasp counts as a failed pick) and, for clutter removal, the objects left at each round. Key: (scene_id, task, method, cloud_id, round).",
        fields: vec![
            field("scene_id", DataType::Utf8, false, "", "as in evaluations"),
            field("task", DataType::Utf8, false, "", "`ap` or `clutter`"),
            field("split", DataType::Utf8, false, "", "`similar` or `novel`"),
            field("method", DataType::Utf8, false, "", "`model`, `gpd` or `random`"),
            field("cloud_id", DataType::UInt32, false, "", "ap: clouds.cloud_id; clutter: 0"),
            field("cloud_kind", DataType::Utf8, false, "", "`sv` or `mv`"),
            field("round", DataType::UInt32, false, "", "clutter: 0-based round; ap: 0"),
            field("points", DataType::UInt32, false, "count", "points in the cloud"),
            field("kept", DataType::UInt32, false, "count", "grasps the method kept"),
            field("executed", DataType::UInt32, false, "count", "of them executed (ap: the top 10%, at least 1; clutter: the best one)"),
            field("successes", DataType::UInt32, false, "count", "executed grasps that succeeded"),
            field("objects", DataType::UInt32, false, "count", "objects on the table when the cloud was taken"),
        ],
    }
}

table! {
    pub fn evaluation_summary() {
        name: EVALUATION_SUMMARY,
        version: 1,
        doc: "One row per (task, method, split, cloud kind, metric): the AP at Top-1 and Top-k% (per cloud, successes ÷ executed among the top 1 or top k% of the kept grasps, averaged over clouds), and for clutter removal the grasp success rate and declutter rate. Key: (task, method, split, cloud_kind, metric).",
        fields: vec![
            field("task", DataType::Utf8, false, "", "`ap` or `clutter`"),
            field("method", DataType::Utf8, false, "", "`model`, `gpd` or `random`"),
            field("split", DataType::Utf8, false, "", "`similar` or `novel`"),
            field("cloud_kind", DataType::Utf8, false, "", "`sv` or `mv`"),
            field("metric", DataType::Utf8, false, "", "ap: `top1`, `top1pct`, `top5pct`, `top10pct`; clutter: `gsr` (successes ÷ attempts), `dr` (objects removed ÷ objects)"),
            field("value", DataType::Float64, true, "%", "the metric in percent; null when no cloud or scene was evaluated"),
            field("clouds", DataType::UInt32, false, "count", "ap: clouds averaged over (a cloud where the method kept no grasp counts 0: a robot would fail its pick); clutter: scenes"),
            field("empty_clouds", DataType::UInt32, false, "count", "ap: clouds where the method kept no grasp; clutter: 0"),
            field("grasps", DataType::UInt32, false, "count", "grasps executed for the metric"),
            field("mean_kept", DataType::Float64, false, "count", "grasps the method kept per cloud, on average (AP's Top-k% are of these)"),
        ],
    }
}

table! {
    pub fn grasps() {
        name: GRASPS,
        version: 1,
        doc: "What `graspforge infer` writes: one row per kept grasp of a cloud, best first. Key: rank.",
        fields: vec![
            field("rank", DataType::UInt32, false, "", "0-based, best first"),
            field("score", DataType::Float32, false, "", "predicted IGS (sigmoid of the grasp logit)"),
            field("position", fixed_list_of(DataType::Float32, 3), false, "m", "gripper origin (fingertips), world frame: centre − depth·approach"),
            field("orientation", fixed_list_of(DataType::Float32, 4), false, "", "gripper frame as a unit quaternion x, y, z, w (z the approach, x the closing axis)"),
            field("approach", fixed_list_of(DataType::Float32, 3), false, "", "approach vector V (gripper z, around the outward normal; the gripper moves along −V)"),
            field("angle", DataType::Float32, false, "rad", "in-plane rotation A"),
            field("depth", DataType::Float32, false, "m", "standoff D past the grasp point"),
            field("centre", fixed_list_of(DataType::Float32, 3), false, "m", "the grasp point: the cloud point the grasp was made at"),
            field("point_index", DataType::UInt32, false, "", "that point's index in the input cloud"),
        ],
    }
}
