//! Replaying one trial for a person: the same trial `simulate` ran (same inputs, same
//! parameters, so the same outcome), watched from a fixed camera every few steps. Frames are
//! ray-cast from the physics world itself (so what you see is what was simulated): the target
//! red, other objects in their instance colours, the palm dark and the fingers light grey, the
//! table beige; a strip along the top shows the phase (approach, close, lift, tug, table down).

use graspforge_pipeline::{ShardContext, StageError};
use parry3d::math::{Pose, Vector as Vec3};
use rapier3d::prelude::{PhysicsWorld, QueryFilter, RigidBodyHandle};

use super::trial::{GRIPPER, GripperModel, Observer, Phase, Procedure, TABLE, TrialResult, run};
use super::{SimulateParams, passed_candidates, trial_scene};
use crate::common::camera::Camera;
use crate::common::inputs::CandidateKey;
use crate::common::render::{colour, encode_png};

/// One rendered frame (RGB, `width × height`).
pub struct Frame {
    pub step: u32,
    pub phase: Phase,
    pub rgb: Vec<u8>,
}

pub struct Recorder {
    pub camera: Camera,
    pub every: u32,
    pub frames: Vec<Frame>,
    steps: u32,
}

impl Recorder {
    /// A camera 0.5 m from `focus`, 30° up, looking at it from the −x, −y side.
    pub fn new(focus: Vec3, width: u32, height: u32, every: u32) -> Self {
        let (az, el, dist) = (-2.2f32, 0.5f32, 0.5f32);
        let eye = focus + Vec3::new(el.cos() * az.cos(), el.cos() * az.sin(), el.sin()) * dist;
        let f = width as f32 / (2.0 * (25f32.to_radians()).tan());
        let camera = Camera::look_at(
            eye,
            focus,
            (width, height, f, f, width as f32 / 2.0, height as f32 / 2.0),
        );
        Recorder {
            camera,
            every: every.max(1),
            frames: Vec::new(),
            steps: 0,
        }
    }

    /// The world as the fixed camera sees it: `frame_drop` (the `Observer`'s) moves the
    /// camera up in the simulation's frame by as much as that frame went down.
    fn render(
        &self,
        w: &PhysicsWorld,
        phase: Phase,
        target: RigidBodyHandle,
        frame_drop: f32,
    ) -> Vec<u8> {
        let (cw, ch) = (self.camera.width, self.camera.height);
        let light = Vec3::new(-0.3, -0.5, 0.8).normalize();
        let mut rgb = vec![0u8; (cw * ch * 3) as usize];
        let qp = w.query_pipeline_with_filter(QueryFilter::default());
        for v in 0..ch {
            for u in 0..cw {
                let mut ray = self.camera.ray(u, v);
                ray.origin.z += frame_drop;
                let px = ((v * cw + u) * 3) as usize;
                let Some((h, hit)) = qp.cast_ray_and_get_normal(&ray, 5.0, true) else {
                    rgb[px..px + 3].copy_from_slice(&[235, 238, 242]);
                    continue;
                };
                let c = &w.colliders[h];
                let groups = c.collision_groups().memberships;
                let base = if groups.contains(GRIPPER) {
                    if c.parent().is_some_and(|b| w.bodies[b].is_kinematic()) {
                        [70, 72, 82]
                    } else {
                        [160, 162, 172]
                    }
                } else if groups.contains(TABLE) {
                    [205, 190, 160]
                } else if c.parent() == Some(target) {
                    [220, 50, 40]
                } else {
                    colour(c.parent().map_or(1, |b| b.into_raw_parts().0 + 1))
                };
                let shade = 0.35 + 0.65 * hit.normal.dot(light).abs();
                for k in 0..3 {
                    rgb[px + k] = (base[k] as f32 * shade).min(255.0) as u8;
                }
            }
        }
        let strip = match phase {
            Phase::Approach => [90, 140, 230],
            Phase::Close => [240, 180, 40],
            Phase::Lift => [60, 180, 90],
            Phase::Tug => [200, 70, 200],
            Phase::LowerTable => [120, 120, 120],
        };
        for px in 0..(cw * 6) as usize {
            rgb[px * 3..px * 3 + 3].copy_from_slice(&strip);
        }
        rgb
    }
}

impl Observer for Recorder {
    fn step(
        &mut self,
        world: &PhysicsWorld,
        phase: Phase,
        target: RigidBodyHandle,
        frame_drop: f32,
    ) {
        self.steps += 1;
        if (self.steps - 1).is_multiple_of(self.every) {
            let rgb = self.render(world, phase, target, frame_drop);
            self.frames.push(Frame {
                step: self.steps,
                phase,
                rgb,
            });
        }
    }
}

/// Re-run the trial of candidate `key` in `scene` with the recipe's `simulate` parameters,
/// recording frames. The candidate must have passed `collision` (only those are simulated).
pub fn replay(
    ctx: &ShardContext,
    p: &SimulateParams,
    model: &GripperModel,
    scene: &str,
    key: CandidateKey,
    procedure: Procedure,
    rec: &mut dyn FnMut(&Pose) -> Recorder,
) -> Result<(TrialResult, Recorder), StageError> {
    let world = trial_scene(ctx, scene)?;
    let (_, pose) = passed_candidates(ctx, scene)?
        .into_iter()
        .find(|(k, _)| *k == key)
        .ok_or_else(|| {
            StageError::new(format!(
                "scene {scene}: candidate {} did not pass collision (or does not exist), so it was never simulated",
                format_key(key)
            ))
        })?;
    let mut r = rec(&pose);
    let result = run(&world, key.0, model, &pose, procedure, p, &mut r)
        .ok_or_else(|| StageError::new(format!("scene {scene}: no instance {}", key.0)))?;
    Ok((result, r))
}

/// `instance:centre:direction:angle:depth`.
pub fn format_key(k: CandidateKey) -> String {
    format!("{}:{}:{}:{}:{}", k.0, k.1, k.2, k.3, k.4)
}

pub fn parse_key(s: &str) -> Option<CandidateKey> {
    let v: Vec<&str> = s.split(':').collect();
    let [a, b, c, d, e] = v[..] else {
        return None;
    };
    Some((
        a.parse().ok()?,
        b.parse().ok()?,
        c.parse().ok()?,
        d.parse().ok()?,
        e.parse().ok()?,
    ))
}

/// Frames side by side, `cols` per row, as one PNG (for documents).
pub fn filmstrip(frames: &[&Frame], w: u32, h: u32, cols: usize) -> Result<Vec<u8>, StageError> {
    let cols = cols.max(1).min(frames.len().max(1));
    let rows = frames.len().div_ceil(cols).max(1);
    let (w, h) = (w as usize, h as usize);
    let (sw, sh) = (cols * w + (cols - 1) * 4, rows * h + (rows - 1) * 4);
    let mut img = vec![255u8; sw * sh * 3];
    for (n, f) in frames.iter().enumerate() {
        let (ox, oy) = ((n % cols) * (w + 4), (n / cols) * (h + 4));
        for y in 0..h {
            let src = &f.rgb[y * w * 3..(y + 1) * w * 3];
            let d = ((oy + y) * sw + ox) * 3;
            img[d..d + w * 3].copy_from_slice(src);
        }
    }
    encode_png(sw, sh, &img)
}

pub fn frame_png(f: &Frame, w: u32, h: u32) -> Result<Vec<u8>, StageError> {
    encode_png(w as usize, h as usize, &f.rgb)
}

/// What `graspforge replay` does: find the recipe's `simulate` parameters, read the committed
/// inputs of `scene` and re-run the trial of `key`, recording a frame every `every` steps.
pub fn replay_from_store(
    engine: &graspforge_pipeline::Engine,
    recipe: &graspforge_pipeline::Recipe,
    scene: &str,
    key: CandidateKey,
    procedure: Procedure,
    (width, height, every): (u32, u32, u32),
) -> Result<(TrialResult, Recorder), graspforge_pipeline::PipelineError> {
    use graspforge_pipeline::PipelineError;
    let stage = recipe
        .stages
        .iter()
        .find(|s| s.name == super::NAME)
        .ok_or_else(|| PipelineError::Usage("the recipe has no simulate stage".into()))?;
    let p: SimulateParams = serde_json::from_value(stage.params_json.clone())
        .map_err(|e| PipelineError::Usage(format!("simulate parameters: {e}")))?;
    let gripper = crate::common::inputs::recipe_gripper(
        recipe
            .stages
            .iter()
            .map(|s| (s.name.as_str(), &s.params_json)),
    )
    .and_then(|g| super::gripper_model(&g))
    .map_err(|e| PipelineError::Usage(e.to_string()))?;
    let out = engine.with_inputs(recipe, |inputs| {
        let ctx = ShardContext {
            recipe_seed: recipe.seed,
            seed: graspforge_pipeline::derive_seed(recipe.seed, super::NAME, scene),
            inputs,
            progress: &graspforge_pipeline::NoProgress,
            scratch: &graspforge_pipeline::NoScratch,
        };
        replay(&ctx, &p, &gripper, scene, key, procedure, &mut |pose| {
            Recorder::new(*pose * Vec3::new(0.0, 0.0, 0.03), width, height, every)
        })
    })?;
    out.map_err(|e| PipelineError::Stage {
        stage: "replay".into(),
        shard: scene.into(),
        message: e.to_string(),
    })
}
