//! Tables of the `scores` stage: the Sim-Grasp training targets.

use super::*;

pub const CENTRE_SCORES: &str = "centre_scores";
pub const APPROACH_SCORES: &str = "approach_scores";
pub const DIRECTION_SCORES: &str = "direction_scores";
pub const GRASP_SCORES: &str = "grasp_scores";

fn key(n: &'static str, t: DataType, doc: &'static str) -> Field {
    field(n, t, false, "", doc)
}

/// The counts a score rests on (scores' module doc: how unknown candidates are estimated).
fn tally() -> Vec<Field> {
    let c = |n: &str, doc: &str| field(n, DataType::UInt32, false, "", doc);
    vec![
        c("candidates", "candidates in the group"),
        c(
            "checked",
            "of those, checked by collision (the rest stopped at collision.object_cap)",
        ),
        c("passed", "of those checked, passed collision"),
        c(
            "simulated",
            "of those passed, simulated to a decided outcome (the rest beyond simulate.max_trials_per_object, or unstable)",
        ),
        c("successes", "of those simulated, successes"),
    ]
}

/// (scene_id, instance_id, centre_id), joining centres, then `more` key fields.
fn centre_key(more: Vec<Field>) -> Vec<Field> {
    let mut k = vec![
        key("scene_id", DataType::Utf8, "joins centres"),
        key("instance_id", DataType::UInt32, "joins centres"),
        key("centre_id", DataType::UInt32, "joins centres"),
    ];
    k.extend(more);
    k
}

fn with_tally(keys: Vec<Field>, rest: Vec<Field>) -> Vec<Field> {
    keys.into_iter().chain(tally()).chain(rest).collect()
}

table! {
    pub fn centre_scores() {
        name: CENTRE_SCORES,
        version: 2,
        doc: "One row per grasp centre with candidates: the Grasp Center Score. Key: (scene_id, instance_id, centre_id), joins centres.",
        fields: with_tally(centre_key(vec![]), vec![field("gcs", DataType::Float64, true, "", "GCS_k: successes over the centre's grid, unknown candidates estimated from the centre's rates (exact when passed = simulated and checked = candidates); null when a needed rate is unknown"), field("gcs_normalised", DataType::Float64, true, "", "min-max normalised across the scene's centres with a known gcs; null when gcs is, or when the scene's range is zero (see gcs_range_zero)"), field("gcs_range_zero", DataType::Boolean, false, "", "max − min of the known gcs over the scene is 0: no normalisation is defined (the released data dropped such scenes)")]),
    }
}

table! {
    pub fn approach_scores() {
        name: APPROACH_SCORES,
        version: 2,
        doc: "One row per (grasp centre, approach class of the 800-direction Fibonacci lattice) with candidates: the paper's Approach Direction Score, a dense K × V tensor of which the unlisted pairs are 0. Key: (scene_id, instance_id, centre_id, approach_class).",
        fields: with_tally(centre_key(vec![key("approach_class", DataType::UInt16, "index into schemas::lattice (joins candidates.approach_class)")]), vec![field("ads", DataType::Float64, true, "", "ADS_{k,v}: successes of the centre's candidates in this class, estimated as gcs is; null when a needed rate is unknown"), field("ads_normalised", DataType::Float64, true, "", "min-max normalised over the scene's centres k for this class v, a centre without the class counting 0; 0 where the class scores 0 at every centre; null when ads is, or when every centre has the same positive value")]),
    }
}

table! {
    pub fn direction_scores() {
        name: DIRECTION_SCORES,
        version: 1,
        doc: "One row per (grasp centre, sampled approach direction): the released loader's Approach Direction Score. Key: (scene_id, instance_id, centre_id, direction_index).",
        fields: with_tally(centre_key(vec![key("direction_index", DataType::UInt8, "joins candidates.direction_index"), field("approach_class", DataType::UInt16, false, "", "the direction's lattice class (two directions of a centre may share one)")]), vec![field("ads_released", DataType::Float64, true, "", "sum over the direction's angle × depth grid of (scores.success_weight if success else collision quality), unknown candidates at their expected term; null when a needed rate is unknown"), field("ads_released_normalised", DataType::Float64, true, "", "min-max normalised over the centre's directions; null when ads_released is, or the range is zero"), field("ads_binary", DataType::Boolean, true, "", "the released loader's training target: ads_released_normalised > scores.binary_threshold (null when that is null)")]),
    }
}

table! {
    pub fn grasp_scores() {
        name: GRASP_SCORES,
        version: 2,
        doc: "One row per candidate: the Individual Grasp Score. Key: (scene_id, instance_id, centre_id, direction_index, angle_index, depth_index), as candidates.",
        fields: vec![
            key("scene_id", DataType::Utf8, "joins candidates"),
            key("instance_id", DataType::UInt32, "joins candidates"),
            key("centre_id", DataType::UInt32, "joins candidates"),
            key("direction_index", DataType::UInt8, "joins candidates"),
            key("angle_index", DataType::UInt8, "joins candidates"),
            key("depth_index", DataType::UInt8, "joins candidates"),
            field("approach_class", DataType::UInt16, false, "", "as candidates.approach_class"),
            field("igs", DataType::UInt8, true, "", "IGS_{k,v,a,d}: the simulation score (1/0); 0 for candidates that failed collision; null (unknown) for candidates that passed but were not simulated (simulate.max_trials_per_object), whose trial was unstable, or that were never checked (collision.object_cap)"),
            field("collision_quality", DataType::Float32, true, "", "as collisions.quality (null where collision did not check the candidate)"),
        ],
    }
}
