//! A clutter-removal shard, as VGN and GIGA run it: the scene's objects are dropped fresh
//! (the `scenes` drop, seeded per shard), a single view is rendered from a fixed camera, the
//! method's best grasp is executed, the lifted object is taken away and the rest settle, and
//! the view is rendered again; a scene ends after `clutter_failures` failures in a row, when
//! the table is empty, when the method keeps no grasp, or after `clutter_max_rounds` rounds.
//!
//! Between rounds the scene is the one before the grasp, without the removed object, settled
//! again with `scenes`' integrator: a failed grasp's disturbance of the other objects is not carried over (each trial
//! builds its own world, as the labels' trials do).

use std::collections::BTreeMap;
use std::sync::Arc;

use graspforge_pipeline::{Reject, ShardContext, StageError, derive_seed};
use graspforge_stages::clouds::images::decode;
use graspforge_stages::clouds::{render_view, thin};
use graspforge_stages::common::bodies::load_body;
use graspforge_stages::common::camera::Camera;
use graspforge_stages::common::geometry::{Hit, Instance, SceneGeometry};
use graspforge_stages::inputs::{MeshCache, SceneSupport};
use graspforge_stages::scenes::assemble;
use graspforge_stages::simulate::trial_body;
use graspforge_stages::trial::TrialScene;
use parry3d::math::{Pose, Vector as Vec3};
use rapier3d::glamx::Quat;

use super::evaluate::{Method, Setup};
use super::rows::{CloudKey, CloudRow, GraspRow};
use crate::cloud::PointCloud;
use crate::execute::{execute, settle};

/// A rendered view as a cloud with its instances.
fn cloud_of(hits: Vec<Hit>) -> PointCloud {
    PointCloud {
        points: hits.iter().flat_map(|h| h.point.to_array()).collect(),
        normals: hits.iter().flat_map(|h| h.normal.to_array()).collect(),
        instances: Some(hits.iter().map(|h| h.instance).collect()),
    }
}

pub type Output = (Vec<GraspRow>, Vec<CloudRow>, Vec<Reject>);

pub fn run(
    s: &Setup,
    ctx: &ShardContext,
    index: u32,
    objects: &[String],
    tag: &str,
) -> Result<Output, StageError> {
    let scene_id = format!("clutter-{index:03}");
    let mut bodies = BTreeMap::new();
    for id in objects {
        if !bodies.contains_key(id) {
            bodies.insert(id.clone(), load_body(ctx, id)?.map(Arc::new));
        }
    }
    let instances: Vec<(String, Option<Arc<_>>)> = objects
        .iter()
        .map(|o| (o.clone(), bodies[o].clone()))
        .collect();
    let drop = match assemble(
        &s.up.scenes,
        derive_seed(ctx.seed, "drop", &scene_id),
        &instances,
    ) {
        Ok(a) => a,
        Err(f) => {
            return Ok((
                Vec::new(),
                Vec::new(),
                vec![Reject {
                    item: scene_id,
                    file: None,
                    field: None,
                    reason: f.reason.to_string(),
                    detail: f.detail,
                }],
            ));
        }
    };
    let mut meshes = MeshCache::new(ctx, false);
    let mut mesh_of = BTreeMap::new();
    let mut start = Vec::new();
    for (k, (object, body)) in instances.iter().enumerate() {
        let (Some(body), Some((t, q)), None) = (body, drop.poses[k], drop.removed[k]) else {
            continue;
        };
        let instance = k as u32 + 1;
        let mut b = trial_body(body);
        b.instance = instance;
        b.pose = Pose::from_parts(
            Vec3::new(t[0] as f32, t[1] as f32, t[2] as f32),
            Quat::from_xyzw(q[0] as f32, q[1] as f32, q[2] as f32, q[3] as f32),
        );
        start.push(Arc::new(b));
        mesh_of.insert(instance, meshes.get(object)?);
    }
    let support = SceneSupport {
        table_half: s.up.scenes.table_half,
        table_friction: s.up.scenes.table_friction,
    };
    let c = s.params.clutter_camera;
    let cam = Camera::look_at(
        Vec3::new(c[0] as f32, c[1] as f32, c[2] as f32),
        Vec3::ZERO,
        s.up.clouds.intrinsics(),
    );
    let max_rounds = match s.params.clutter_max_rounds {
        0 => 2 * start.len().max(1),
        n => n as usize,
    };
    ctx.progress.items(Method::ALL.len() as u64);
    let (mut grasps, mut rows) = (Vec::new(), Vec::new());
    for m in Method::ALL {
        let mut world = TrialScene {
            bodies: start.clone(),
            support,
        };
        let mut failures = 0;
        for round in 0..max_rounds {
            if world.bodies.is_empty() {
                break;
            }
            let geometry = SceneGeometry {
                instances: world
                    .bodies
                    .iter()
                    .map(|b| Instance::new(b.instance, mesh_of[&b.instance].clone(), b.pose))
                    .collect(),
                table_half: support.table_half as f32,
            };
            // Rendered and stored as `clouds` renders a single view: depth noise, the
            // compressed images and their rebuilt points, then the voxel grid and the point
            // cap, each drawn from this shard's seed.
            let item = format!("{}/round-{round}", m.name());
            let img = render_view(
                &s.up.clouds,
                &geometry,
                &cam,
                derive_seed(ctx.seed, "noise", &item),
                &mut Vec::new(),
            );
            let hits = decode(&cam, &img).map_err(StageError::caused_by)?;
            let c = &s.up.clouds;
            let hits = thin(
                c.voxel_size,
                c.max_points,
                hits,
                derive_seed(ctx.seed, "thin", &item),
            );
            let cloud = cloud_of(hits);
            let key = CloudKey {
                scene: scene_id.clone(),
                task: "clutter",
                split: tag.to_string(),
                method: m,
                cloud_id: 0,
                cloud_kind: "sv".into(),
                round: round as u32,
            };
            let kept = if cloud.check(&scene_id).is_ok() {
                s.grasps(m, &cloud, Setup::seed(ctx, m, &format!("round-{round}")))
            } else {
                Vec::new()
            };
            let mut row = CloudRow {
                key: key.clone(),
                points: cloud.len() as u32,
                kept: kept.len() as u32,
                executed: 0,
                successes: 0,
                objects: world.bodies.len() as u32,
            };
            let Some(best) = kept.first() else {
                rows.push(row);
                break; // the method gives up on this scene
            };
            let e = execute(
                &world,
                &s.model_gripper,
                &s.policy.boxes,
                best,
                &cloud,
                &s.up.simulate,
            )
            .map_err(|m| StageError::new(format!("{scene_id}: {m}")))?;
            row.executed = 1;
            row.successes = e.success as u32;
            rows.push(row);
            grasps.push(GraspRow {
                key,
                rank: 0,
                kept: kept.len() as u32,
                grasp: *best,
                target: e.target,
                outcome: e.outcome,
                success: e.success,
            });
            if e.success {
                failures = 0;
                let target = e.target.expect("a success has a target");
                let left = TrialScene {
                    bodies: world
                        .bodies
                        .iter()
                        .filter(|b| b.instance != target)
                        .cloned()
                        .collect(),
                    support,
                };
                world = settle(
                    &left,
                    &s.up.scenes,
                    &s.up.simulate,
                    s.params.clutter_settle as f32,
                );
            } else {
                failures += 1;
                if failures >= s.params.clutter_failures {
                    break;
                }
            }
        }
        ctx.progress.done(1);
    }
    Ok((grasps, rows, Vec::new()))
}
