//! Executing a grasp as the dataset's labels were made: the `tug` trial of `simulate`, with
//! the same physics parameters, scene state and gripper. A grasp whose pose is in collision
//! ends `collided` there, a failure as it would be on a robot; a grasp with no object
//! between its fingers is `no_target` and not simulated.

use graspforge_stages::scenes::ScenesParams;
use graspforge_stages::simulate::SimulateParams;
use graspforge_stages::trial::{self, GripperModel, NoObserver, Procedure, TrialScene};
use parry3d::math::Vector as Vec3;
use rapier3d::prelude::{ColliderBuilder, PhysicsWorld};

use crate::cloud::PointCloud;
use crate::grasp::{Grasp, GripperBoxes};

/// The outcome of a grasp with no object point between its fingers: a failure, not simulated
/// (the trial's own `empty` is a simulated grasp whose fingers closed on nothing).
pub const NO_TARGET: &str = "no_target";

/// What one executed grasp did.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Executed {
    pub target: Option<u32>,
    pub outcome: &'static str,
    pub success: bool,
}

/// Execute `g` in `scene`: its target is the object with the most `cloud` points between the
/// fingers. Err names an instance of the cloud that is not a body of the scene.
pub fn execute(
    scene: &TrialScene,
    model: &GripperModel,
    boxes: &GripperBoxes,
    g: &Grasp,
    cloud: &PointCloud,
    sim: &SimulateParams,
) -> Result<Executed, String> {
    let Some(target) = boxes.target(g, cloud) else {
        return Ok(Executed {
            target: None,
            outcome: NO_TARGET,
            success: false,
        });
    };
    let r = trial::run(
        scene,
        target,
        model,
        &g.pose(),
        Procedure::Tug,
        sim,
        &mut NoObserver,
    )
    .ok_or_else(|| format!("instance {target} of the cloud is not a body of the scene"))?;
    Ok(Executed {
        target: Some(target),
        outcome: r.outcome.name(),
        // An unstable execution is no success; evaluation counts every attempt it makes.
        success: r.score() == Some(1),
    })
}

/// Below this height (m) a body has fallen off the table.
const FELL_BELOW: f32 = -0.05;

/// Let `scene` come to rest for `seconds` under gravity (after an object was taken out of
/// it), stepped as `scenes` settles a drop (its time step and solver iterations; objects'
/// friction as the trials take it): the new poses, without the bodies that fell off the table.
pub fn settle(
    scene: &TrialScene,
    drop: &ScenesParams,
    sim: &SimulateParams,
    seconds: f32,
) -> TrialScene {
    let mut w = PhysicsWorld::new();
    w.gravity = Vec3::new(0.0, 0.0, -9.81);
    w.integration_parameters.dt = drop.dt as f32;
    w.integration_parameters.num_solver_iterations = drop.solver_iterations as usize;
    let th = scene.support.table_half as f32;
    w.insert_collider(
        ColliderBuilder::cuboid(th, th, 0.05)
            .translation(Vec3::new(0.0, 0.0, -0.05))
            .friction(scene.support.table_friction as f32)
            .build(),
        None,
    );
    let handles: Vec<_> = scene
        .bodies
        .iter()
        .map(|b| trial::insert_object(&mut w, b, true, sim))
        .collect();
    let steps = (seconds / drop.dt as f32).ceil() as u32;
    for _ in 0..steps {
        w.step();
    }
    let mut out = scene.clone();
    out.bodies = scene
        .bodies
        .iter()
        .zip(handles)
        .filter_map(|(b, h)| {
            let pose = *w.bodies[h].position();
            (pose.translation.is_finite() && pose.translation.z > FELL_BELOW).then(|| {
                let mut nb = (**b).clone();
                nb.pose = pose;
                std::sync::Arc::new(nb)
            })
        })
        .collect();
    out
}
