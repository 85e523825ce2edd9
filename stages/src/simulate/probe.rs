//! The speed probe: a fixed workload that each `simulate` shard times in its own worker, next
//! to its own trials, so that a run's time can be read against the machine's speed at the time
//! (`graspforge timing-report`). The same code on this project's 2-core machine has taken
//! anywhere from 1× to 1.46× as long on the same scenes in different runs; a projection read
//! alone cannot tell faster code from a faster hour.
//!
//! The workload is the trial benchmark's (`scripts/bench.sh --only trials`, "ours"): the
//! 15-object clutter of `fixtures::clutter`, one top-down `tug` grasp per object, at the
//! default physics and the Fetch gripper. It never reads the recipe, so every run of every
//! recipe times the same work, and it never touches the shard's output: its figure goes to the
//! commit's provenance (`timings`), beside the shard's wall time.

use std::sync::LazyLock;
use std::time::Instant;

use parry3d::math::Pose;

use super::SimulateParams;
use super::trial::{GripperModel, NoObserver, Procedure, TrialResult, TrialScene, run};
use crate::fixtures;

struct Workload {
    scene: TrialScene,
    grasps: Vec<(u32, Pose)>,
    gripper: GripperModel,
    params: SimulateParams,
}

/// Built once per process (the clutter is settled in physics): only the trials are timed.
static WORKLOAD: LazyLock<Workload> = LazyLock::new(|| {
    let (scene, grasps) = fixtures::clutter().trials();
    Workload {
        scene,
        grasps,
        gripper: GripperModel::from_gripper(&fixtures::fetch())
            .expect("the built-in Fetch gripper has dynamics"),
        params: SimulateParams::default(),
    }
});

/// The workload's grasps (target instance, gripper pose), one per clutter object, in the
/// order `run_workload` runs them.
pub fn workload_grasps() -> &'static [(u32, Pose)] {
    &WORKLOAD.grasps
}

/// How many trials the workload has (one per clutter object left on the table).
pub fn workload_trials() -> usize {
    workload_grasps().len()
}

/// Runs each of the workload's trials once, in order.
pub fn run_workload() -> Vec<TrialResult> {
    let w = &*WORKLOAD;
    w.grasps
        .iter()
        .map(|(target, pose)| {
            run(
                &w.scene,
                *target,
                &w.gripper,
                pose,
                Procedure::Tug,
                &w.params,
                &mut NoObserver,
            )
            .expect("each grasp's target is in the clutter")
        })
        .collect()
}

/// Runs the workload once; returns its milliseconds per trial.
pub fn time_workload() -> f64 {
    // Built before the clock starts.
    let n = workload_trials();
    let t0 = Instant::now();
    std::hint::black_box(run_workload());
    t0.elapsed().as_secs_f64() * 1e3 / n.max(1) as f64
}
