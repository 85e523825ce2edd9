//! Tables of the `simulate` stage.

use super::*;

pub const SIMULATIONS: &str = "simulations";

/// The key, in a `simulate` commit's provenance `timings`, of the speed probe's figure: the
/// milliseconds a trial of its fixed workload took in the shard's worker (the mean of its
/// probes), which `timing-report` reads the run's speed from.
pub const PROBE_MS_PER_TRIAL: &str = "probe_ms_per_trial";

/// Outcome values, in the order `outcome` columns use.
pub const OUTCOMES: [&str; 7] = [
    "success",
    "empty",
    "slipped",
    "dropped",
    "collided",
    "other_object",
    "unstable",
];

table! {
    pub fn simulations() {
        name: SIMULATIONS,
        version: 1,
        doc: "One row per simulated candidate (those that passed `collision`, up to simulate.max_trials_per_object per object): the trial outcome and metrics for each procedure computed. Key: (scene_id, instance_id, centre_id, direction_index, angle_index, depth_index), as candidates. Columns of a procedure not computed are null, and so is the score of an unstable trial.",
        let f32n = |n: &'static str, unit: &'static str, doc: &'static str| { field(n, DataType::Float32, true, unit, doc) };
        fields: [candidate_key("joins candidates and collisions"), vec![
            field("tug_score", DataType::UInt8, true, "", "`tug` procedure: 1 success, 0 any other decided outcome; null when the trial was unstable (the integrator failed: unknown, never a failure)"),
            field("tug_outcome", DataType::Utf8, true, "", "`tug`: success, empty, slipped, dropped, collided, other_object or unstable"),
            field("tug_steps", DataType::UInt32, true, "", "`tug`: physics steps until the outcome was decided"),
            f32n("tug_decide_time", "s", "`tug`: simulated time until the outcome was decided"),
            f32n("tug_closing_displacement", "m", "`tug`: how far the target moved while the fingers closed"),
            f32n("tug_slip_distance", "m", "`tug`: how far the target lagged behind the palm at the end of the lift (null if no lift)"),
            f32n("tug_height_change", "m", "`tug`: target height at the end minus at the start"),
            f32n("tug_max_other_displacement", "m", "`tug`: largest displacement of any other object"),
            field("released_score", DataType::UInt8, true, "", "`released` procedure (table lowered under a static closed gripper): 1 if the target's height changed by ≥ released_threshold, else 0; null when the trial was unstable"),
            field("released_outcome", DataType::Utf8, true, "", "`released`: success, empty, dropped, other_object or unstable"),
            field("released_steps", DataType::UInt32, true, "", "`released`: physics steps until the outcome was decided"),
            f32n("released_height_change", "m", "`released`: target height at the end (the table's full descent, or the step a failure was decided) minus at the start"),
            f32n("released_max_other_displacement", "m", "`released`: largest displacement of any other object, at the same end"),
        ]].concat(),
    }
}
