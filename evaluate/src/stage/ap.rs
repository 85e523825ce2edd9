//! An AP shard: every evaluated cloud of one test scene, each method's kept grasps ranked, the
//! top 10% of them (at least one) executed in the scene as `scenes` settled it.

use graspforge_pipeline::{ShardContext, StageError};
use graspforge_stages::clouds::SceneClouds;
use graspforge_stages::simulate::trial_scene;

use super::evaluate::{Method, Setup};
use super::rows::{CloudKey, CloudRow, GraspRow};
use crate::cloud::PointCloud;
use crate::execute::execute;

/// The largest k of AP Top-k% (the others are prefixes of it).
pub const TOP_FRACTION: f64 = 0.10;

/// How many of `kept` grasps AP executes: the top 10%, at least one, at most `cap` (0: no
/// cap).
pub fn executed_count(kept: usize, cap: usize) -> usize {
    if kept == 0 {
        return 0;
    }
    let n = ((kept as f64 * TOP_FRACTION).ceil() as usize).max(1);
    if cap == 0 { n } else { n.min(cap) }
}

pub fn run(
    s: &Setup,
    ctx: &ShardContext,
    scene: &str,
    tag: &str,
) -> Result<(Vec<GraspRow>, Vec<CloudRow>), StageError> {
    let opened = SceneClouds::open(ctx.inputs, scene, s.params.clouds.which())?;
    let mut clouds: Vec<(u32, String, PointCloud)> = Vec::new();
    for m in &opened.clouds {
        let c = opened.points(m.cloud_id)?;
        clouds.push((
            m.cloud_id,
            m.kind.clone(),
            PointCloud {
                points: c.points,
                normals: c.normals,
                instances: Some(c.instance_ids),
            },
        ));
    }
    // The first `max_sv_views` single views by cloud id.
    clouds.sort_by_key(|c| c.0);
    let mut sv = 0u32;
    clouds.retain(|c| {
        let keep = c.1 != "sv" || s.params.max_sv_views == 0 || sv < s.params.max_sv_views;
        sv += (c.1 == "sv") as u32;
        keep
    });
    if clouds.is_empty() {
        // `scenes` rejected the scene: it has no clouds to grasp from.
        return Ok((Vec::new(), Vec::new()));
    }
    let world = trial_scene(ctx, scene)?;
    ctx.progress
        .items((clouds.len() * Method::ALL.len()) as u64);
    let (mut grasps, mut rows) = (Vec::new(), Vec::new());
    for (id, kind, cloud) in &clouds {
        // A view that saw nothing gives no grasp: a failed pick for every method.
        let usable = cloud.check(&format!("clouds/{scene}/{id}")).is_ok();
        for m in Method::ALL {
            let key = CloudKey {
                scene: scene.to_string(),
                task: "ap",
                split: tag.to_string(),
                method: m,
                cloud_id: *id,
                cloud_kind: kind.clone(),
                round: 0,
            };
            let kept = if usable {
                s.grasps(m, cloud, Setup::seed(ctx, m, &id.to_string()))
            } else {
                Vec::new()
            };
            let n = executed_count(kept.len(), s.params.max_executed as usize);
            let mut successes = 0;
            for (rank, g) in kept.iter().take(n).enumerate() {
                let e = execute(
                    &world,
                    &s.model_gripper,
                    &s.policy.boxes,
                    g,
                    cloud,
                    &s.up.simulate,
                )
                .map_err(|m| StageError::new(format!("scene {scene}: {m}")))?;
                successes += e.success as u32;
                grasps.push(GraspRow {
                    key: key.clone(),
                    rank: rank as u32,
                    kept: kept.len() as u32,
                    grasp: *g,
                    target: e.target,
                    outcome: e.outcome,
                    success: e.success,
                });
            }
            rows.push(CloudRow {
                key,
                points: cloud.len() as u32,
                kept: kept.len() as u32,
                executed: n as u32,
                successes,
                objects: world.bodies.len() as u32,
            });
            ctx.progress.done(1);
        }
    }
    Ok((grasps, rows))
}
