//! One grasp trial in physics (rapier3d): the scene's objects at their settled poses, the table,
//! and a gripper built from its TOML description — a kinematic palm carrying the base boxes and
//! two dynamic fingers on prismatic joints with motors limited to the gripper's finger force.
//! Each finger closes at the gripper's closing speed until both touch something; then both
//! are held to one shared travel (`grip_compliance`), as a parallel gripper's controller holds
//! one width, so the fingers and what they hold cannot swing or drift along the closing axis
//! together. Stateless: `run` builds a fresh world from prebuilt shapes (`TrialScene`), so a
//! trial's label depends only on its inputs, never on the trials before it. Building the world
//! costs microseconds against the hundreds of steps a trial takes.
//!
//! Every trial starts the same way: the gripper at its start pose must be free (a gripper part
//! deeper than `penetration_tolerance` in an object or the table, or a finger pushed off its
//! slot, is `collided`), then the scene settles for `settle_time` in this integrator, so the
//! small penetrations scene assembly left are resolved before displacements are measured.
//!
//! Procedures:
//! - `tug` (default, at least as strict as GraspDataGen's test): the palm starts backed off
//!   `pregrasp_offset` along the gripper's +z (away from the fingertips) and approaches the
//!   grasp pose; it is `collided` if a part penetrates, a finger is deflected, or an object the
//!   gripper touches is pushed farther than `approach_displacement` (geometric tests, so the
//!   same for a 1 g and a 1 kg object). The fingers close until they stall or close fully, the
//!   palm lifts `lift_height`, then holds while the target is pulled 5 times for
//!   `tug_duration` along (0,0,1), (0,±2,1), (±2,0,1) (normalised) with `tug_g` × g × its mass.
//!   Success: both fingers touch the target at the end and it has risen with the palm to within
//!   `rise_tolerance`.
//! - `released` (the authors' test): the gripper closes at the grasp pose and stays there while
//!   the table is lowered 0.002 m per 0.01 s for 1 s; success if the target's height changes by
//!   at least −0.10 m. The descent is simulated in the table's frame (the gripper rises
//!   instead) and reported in the world's.
//!
//! The squeeze is the gripper's finger force, at most `grip_force_per_weight` × the target's
//! weight: a rigid Coulomb grip holds whatever the squeeze above μ · 2F ≥ the load, and 60 N on
//! a gram-scale object (10⁴ g) is beyond what the contact solver resolves — labels then change
//! with the solver's iteration count. docs/reference.md ("Physics") has the study behind every
//! default.
//!
//! A trial ends as soon as its outcome is decided, and a phase that only holds its loads (the
//! lift, each pull, the descent) ends as soon as the target is steady (`steady_speed`): the
//! gripper and a held target are then carried to where the palm ends the phase.
//!
//! A touch (two contact points closer than rapier's prediction distance) and a penetration are
//! read from the bodies' poses now (`World::gaps`), not from rapier's contact state, which a
//! recycled pair keeps from its last full update for up to 5 cm of drift.

use super::SimulateParams;
use crate::common::inputs::SceneSupport;
use std::sync::Arc;

use graspforge_datasets::gripper::{Gripper, Role};
use parry3d::bounding_volume::{Aabb, BoundingVolume};
use parry3d::math::{Pose, Vector as Vec3};
use rapier3d::glamx::Mat3;
use rapier3d::prelude::{
    CoefficientCombineRule, ColliderBuilder, ColliderHandle, ContactPair, Group,
    ImpulseJointHandle, InteractionGroups, InteractionTestMode, JointAxis, MassProperties,
    MotorModel, PhysicsWorld, PrismaticJointBuilder, QueryFilter, RigidBodyBuilder,
    RigidBodyHandle, SharedShape, SpringCoefficients,
};

pub use super::outcome::{Outcome, Phase, Procedure};

/// One object of the scene, ready for physics.
#[derive(Clone)]
pub struct TrialBody {
    pub instance: u32,
    /// Convex parts in the object frame (centre of mass at the origin).
    pub shapes: Vec<SharedShape>,
    pub mass: f32,
    pub inertia: Mat3,
    pub friction: f32,
    pub pose: Pose,
}

#[derive(Clone)]
pub struct TrialScene {
    pub bodies: Vec<Arc<TrialBody>>,
    /// The table the scene stands on, as `scenes` decided it.
    pub support: SceneSupport,
}

/// The gripper's dynamic description, from its TOML.
#[derive(Debug, Clone)]
pub struct GripperModel {
    /// Palm boxes (role `base`): half extents, centre in the gripper frame.
    pub palm: Vec<(Vec3, Vec3)>,
    /// The two fingers: half extents, centre, closing direction (unit, gripper frame).
    pub fingers: [(Vec3, Vec3, Vec3); 2],
    pub finger_force: f32,
    pub closing_speed: f32,
    pub finger_mass: f32,
    pub finger_friction: f32,
    /// How far each finger can travel inwards.
    pub stroke: f32,
}

impl GripperModel {
    pub fn from_gripper(g: &Gripper) -> Result<Self, String> {
        let d = g.dynamics.as_ref().ok_or_else(|| {
            format!(
                "gripper {}: no [dynamics] table (finger_force, closing_speed, finger_mass)",
                g.name
            )
        })?;
        let v = |a: [f64; 3]| Vec3::new(a[0] as f32, a[1] as f32, a[2] as f32);
        let palm = g
            .boxes
            .iter()
            .filter(|b| b.role == Role::Base)
            .map(|b| (v(b.size) * 0.5, v(b.centre)))
            .collect();
        let fingers: Vec<_> = g
            .boxes
            .iter()
            .filter(|b| b.role == Role::Finger)
            .map(|b| {
                let c = v(b.centre);
                (v(b.size) * 0.5, c, Vec3::new(-c.x.signum(), 0.0, 0.0))
            })
            .collect();
        let [a, b] = fingers[..] else {
            return Err(format!(
                "gripper {}: simulation needs exactly two finger boxes, found {}",
                g.name,
                fingers.len()
            ));
        };
        if a.2 == b.2 {
            return Err(format!(
                "gripper {}: the two fingers must sit on opposite sides of x = 0",
                g.name
            ));
        }
        Ok(GripperModel {
            palm,
            fingers: [a, b],
            finger_force: d.finger_force as f32,
            closing_speed: d.closing_speed as f32,
            finger_mass: d.finger_mass as f32,
            finger_friction: d.finger_friction as f32,
            stroke: (g.opening / 2.0) as f32,
        })
    }
}

/// What one trial measured.
#[derive(Debug, Clone, PartialEq)]
pub struct TrialResult {
    pub outcome: Outcome,
    pub steps: u32,
    /// Simulated time until the outcome was decided, s (a steady phase's carried time is
    /// not simulated, so not counted: `steady_speed`).
    pub decide_time: f32,
    /// Target displacement while the fingers closed, m.
    pub closing_displacement: f32,
    /// How far the target lagged behind the palm at the end of the lift, m (NaN if no lift).
    pub slip_distance: f32,
    /// Target height at the end minus at the start, m.
    pub height_change: f32,
    /// Largest displacement of any other object, m.
    pub max_other_displacement: f32,
}

impl TrialResult {
    /// The trial's label (`Outcome::score`): None for an `unstable` trial.
    pub fn score(&self) -> Option<u8> {
        self.outcome.score()
    }
}

/// Called after every step (rapier-style hook; no-op by default). `frame_drop`: how far the
/// simulation's frame has gone down in the world (`released` simulates the table's descent in
/// the table's frame), so a point of `world` is that much lower in the world. A steady phase
/// carried to its end (`steady_speed`) is not stepped: the next step an observer sees has the
/// gripper where the phase left it.
pub trait Observer {
    fn step(
        &mut self,
        _world: &PhysicsWorld,
        _phase: Phase,
        _target: RigidBodyHandle,
        _frame_drop: f32,
    ) {
    }
}

pub struct NoObserver;
impl Observer for NoObserver {}

/// Finger motor damping (N·s/m, force-based): the motor saturates at the finger force as soon
/// as a finger is held back by more than finger_force / damping of its speed.
const MOTOR_DAMPING: f32 = 1e5;
/// rapier 0.36's broad phase fattens each leaf's box by this fraction of its length unit
/// (`BroadPhaseBvh::CHANGE_DETECTION_FACTOR`, private to rapier).
const BROAD_PHASE_SKIN_PER_UNIT: f64 = 0.04;

/// Collision groups: observers tell the gripper and the table from objects by them.
pub const OBJECTS: Group = Group::GROUP_1;
pub const GRIPPER: Group = Group::GROUP_2;
pub const TABLE: Group = Group::GROUP_3;

/// How the fingers are driven (`grip_compliance`).
#[derive(Clone, Copy, PartialEq)]
enum FingerDrive {
    /// Each finger closes on its own: before the close, and throughout with no hold.
    Independent,
    /// The hold is set for this trial, but not both fingers have touched something yet, so
    /// each still closes on its own (a finger that lags its motor cannot stop the close short
    /// of the object).
    Waiting,
    /// Both fingers have touched something: both motors target this one travel, m.
    Held(f32),
}

/// How much nearer than rapier's prediction distance a sleeping body is woken before the
/// gripper could touch it (`World::wake_near_gripper`), m.
const WAKE_MARGIN: f32 = 0.001;

struct World {
    w: PhysicsWorld,
    table: RigidBodyHandle,
    palm: RigidBodyHandle,
    palm_colliders: Vec<ColliderHandle>,
    fingers: [RigidBodyHandle; 2],
    /// Each finger's reach, as in `dynamic` (its half diagonal), m.
    finger_reach: [f32; 2],
    finger_colliders: [ColliderHandle; 2],
    /// The palm's boxes (half extents, centre) and the table's half size, for the geometric
    /// palm-below-table test.
    palm_boxes: Vec<(Vec3, Vec3)>,
    table_half: f32,
    joints: [ImpulseJointHandle; 2],
    /// (instance, body, start pose), target first.
    objects: Vec<(u32, RigidBodyHandle, Vec3)>,
    /// Every dynamic body (objects and fingers) and its reach: the farthest any of its points
    /// is from its centre of mass, m, so that |v| + |ω| · reach bounds its points' speed.
    dynamic: Vec<(RigidBodyHandle, f32)>,
    steps: u32,
    /// The last step at which each finger touched the target, and how many steps a touch
    /// is remembered.
    last_touch: [Option<u32>; 2],
    memory_steps: u32,
    /// The fingers' drive: the shared-travel hold (`grip_compliance`) waits from the start
    /// of the close.
    drive: FingerDrive,
    /// How far the table has gone down (`released`), m. The world is simulated in the table's
    /// frame (`run` says why), where the table stands still: world heights are this much
    /// lower than the simulation's.
    frame_drop: f32,
    /// The bodies `wake_near_gripper` wakes this step and the gripper parts' boxes it
    /// grows (kept for their allocations).
    wake: Vec<RigidBodyHandle>,
    wake_parts: Vec<Aabb>,
}

/// Insert object `b` into `w` at its pose: dynamic with its mass properties (or fixed), one
/// collider per convex part with the object's friction (or `object_friction` when set),
/// colliding with everything. The trials and `evaluate`'s re-settling share it.
pub fn insert_object(
    w: &mut PhysicsWorld,
    b: &TrialBody,
    dynamic: bool,
    p: &SimulateParams,
) -> RigidBodyHandle {
    let rb = if dynamic {
        RigidBodyBuilder::dynamic()
            .pose(b.pose)
            .additional_mass_properties(MassProperties::with_inertia_matrix(
                Vec3::ZERO,
                b.mass,
                b.inertia,
            ))
    } else {
        RigidBodyBuilder::fixed().pose(b.pose)
    };
    let h = w.insert_body(rb);
    let friction = if p.object_friction >= 0.0 {
        p.object_friction as f32
    } else {
        b.friction
    };
    let groups = InteractionGroups::new(OBJECTS, Group::ALL, InteractionTestMode::And);
    for s in &b.shapes {
        w.insert_collider(
            ColliderBuilder::new(s.clone())
                .density(0.0)
                .friction(friction)
                .collision_groups(groups),
            Some(h),
        );
    }
    h
}

/// The objects a trial can move (`influence_margin`): the target; every object whose box
/// meets the gripper's swept box (its parts, fingers open, at the start, grasp and lifted
/// poses, with the target's box raised by the lift) grown by the margin; and every object
/// whose box touches one of those.
fn reachable(
    scene: &TrialScene,
    target: &TrialBody,
    g: &GripperModel,
    pose: &Pose,
    start: &Pose,
    p: &SimulateParams,
) -> std::collections::BTreeSet<u32> {
    use parry3d::bounding_volume::{Aabb, BoundingVolume};
    let body_box = |b: &TrialBody| {
        b.shapes
            .iter()
            .map(|s| s.compute_aabb(&b.pose))
            .reduce(|a, c| a.merged(&c))
            .unwrap_or_else(|| Aabb::new(b.pose.translation, b.pose.translation))
    };
    let lift = Vec3::Z * p.lift_height as f32;
    let lifted = Pose::from_parts(pose.translation + lift, pose.rotation);
    let mut swept = body_box(target);
    swept.merge(&Aabb::new(swept.mins + lift, swept.maxs + lift));
    let parts = g
        .palm
        .iter()
        .copied()
        .chain(g.fingers.iter().map(|&(half, c, _)| (half, c)));
    for (half, c) in parts {
        let local = Aabb::new(c - half, c + half);
        for at in [start, pose, &lifted] {
            swept.merge(&local.transform_by(at));
        }
    }
    let swept = swept.loosened(p.influence_margin as f32);
    let boxes: Vec<(u32, Aabb)> = scene
        .bodies
        .iter()
        .map(|b| (b.instance, body_box(b)))
        .collect();
    let first: std::collections::BTreeSet<u32> = boxes
        .iter()
        .filter(|(i, a)| *i == target.instance || a.intersects(&swept))
        .map(|(i, _)| *i)
        .collect();
    let touch = 0.002;
    boxes
        .iter()
        .filter(|(i, a)| {
            first.contains(i)
                || boxes
                    .iter()
                    .any(|(j, b)| first.contains(j) && a.loosened(touch).intersects(b))
        })
        .map(|(i, _)| *i)
        .collect()
}

fn build(
    scene: &TrialScene,
    target: u32,
    g: &GripperModel,
    pose: &Pose,
    start: &Pose,
    p: &SimulateParams,
) -> Option<World> {
    let mut w = PhysicsWorld::new();
    w.gravity = Vec3::new(0.0, 0.0, -9.81);
    let ip = &mut w.integration_parameters;
    ip.dt = p.dt as f32;
    ip.num_solver_iterations = p.solver_iterations as usize;
    ip.num_internal_pgs_iterations = p.pgs_iterations as usize;
    let (hz, zeta) = (p.contact_frequency as f32, p.contact_damping as f32);
    ip.contact_softness = SpringCoefficients::new(hz, zeta);
    ip.static_contact_softness = SpringCoefficients::new(2.0 * hz, zeta);
    ip.normalized_allowed_linear_error = p.contact_slop as f32;
    ip.contact_recycling = p.contact_recycling;
    if !p.ccd {
        ip.max_ccd_substeps = 0;
    }
    if p.coulomb_friction {
        ip.friction_model = rapier3d::dynamics::FrictionModel::Coulomb;
    }
    // rapier's default (0.02 m) makes speculative contacts push bodies centimetres apart.
    ip.normalized_prediction_distance = p.contact_prediction as f32;
    let groups = |m: Group, f: Group| InteractionGroups::new(m, f, InteractionTestMode::And);
    let th = scene.support.table_half as f32;
    let table = w.insert_body(RigidBodyBuilder::fixed().translation(Vec3::new(0.0, 0.0, -0.05)));
    w.insert_collider(
        ColliderBuilder::cuboid(th, th, 0.05)
            .friction(scene.support.table_friction as f32)
            .collision_groups(groups(TABLE, OBJECTS | GRIPPER)),
        Some(table),
    );
    let grasp_point = *pose * Vec3::new(0.0, 0.0, 0.03);
    let mut objects = Vec::new();
    let mut dynamic = Vec::new();
    let tb = scene.bodies.iter().find(|b| b.instance == target)?;
    let reach = (p.influence_margin > 0.0).then(|| reachable(scene, tb, g, pose, start, p));
    for b in std::iter::once(tb).chain(scene.bodies.iter().filter(|b| b.instance != target)) {
        let near = b.instance == target
            || match &reach {
                Some(r) => r.contains(&b.instance),
                None => {
                    p.dynamic_radius <= 0.0 || {
                        let d = b
                            .shapes
                            .iter()
                            .map(|s| {
                                let a = s.compute_aabb(&b.pose);
                                (grasp_point.clamp(a.mins, a.maxs) - grasp_point).length()
                            })
                            .fold(f32::MAX, f32::min);
                        d <= p.dynamic_radius as f32
                    }
                }
            };
        let h = insert_object(&mut w, b, near, p);
        objects.push((b.instance, h, b.pose.translation));
        if near {
            let reach = b
                .shapes
                .iter()
                .map(|s| {
                    let a = s.compute_local_aabb();
                    a.mins.abs().max(a.maxs.abs()).length()
                })
                .fold(0.0, f32::max);
            dynamic.push((h, reach));
        }
    }
    let palm = w.insert_body(RigidBodyBuilder::kinematic_position_based().pose(*start));
    let mut palm_colliders = Vec::new();
    for (half, c) in &g.palm {
        palm_colliders.push(
            w.insert_collider(
                ColliderBuilder::cuboid(half.x, half.y, half.z)
                    .translation(*c)
                    .collision_groups(groups(GRIPPER, OBJECTS | TABLE)),
                Some(palm),
            ),
        );
    }
    let mut fingers = Vec::new();
    let mut finger_reach = [0.0; 2];
    let mut finger_colliders = Vec::new();
    let mut joints = Vec::new();
    for (k, (half, c, dir)) in g.fingers.iter().enumerate() {
        let fb =
            w.insert_body(RigidBodyBuilder::dynamic().pose(*start * Pose::from_translation(*c)));
        let vol = 8.0 * half.x * half.y * half.z;
        finger_colliders.push(
            w.insert_collider(
                ColliderBuilder::cuboid(half.x, half.y, half.z)
                    .density(g.finger_mass / vol)
                    .friction(g.finger_friction)
                    .friction_combine_rule(CoefficientCombineRule::Min)
                    .collision_groups(groups(GRIPPER, OBJECTS | TABLE)),
                Some(fb),
            ),
        );
        let joint = PrismaticJointBuilder::new(*dir)
            .local_anchor1(*c)
            .local_anchor2(Vec3::ZERO)
            .limits([0.0, g.stroke])
            .motor_model(MotorModel::ForceBased)
            .motor_velocity(0.0, MOTOR_DAMPING)
            .motor_max_force(g.finger_force);
        joints.push(w.insert_impulse_joint(palm, fb, joint));
        fingers.push(fb);
        finger_reach[k] = half.length();
        dynamic.push((fb, finger_reach[k]));
    }
    // Sleeping (`sleep_time`, `sleep_speed`): the speed at rapier's unit of 1 m, which the
    // skin's unit then scales as it does every length. The fingers never sleep (a negative
    // threshold, which no drift is below), so neither does the island of the gripper and
    // what it touches: rapier would otherwise put it to sleep inside a step once the palm had
    // stood still for its half second (a long close), zeroing its velocities for that step.
    for (h, b) in w.bodies.iter_mut() {
        if b.is_dynamic() {
            let a = b.activation_mut();
            a.time_until_sleep = p.sleep_time as f32;
            a.normalized_linear_threshold = if fingers.contains(&h) {
                -1.0
            } else {
                p.sleep_speed as f32
            };
        }
    }
    set_broad_phase_skin(&mut w, p.broad_phase_skin);
    Some(World {
        w,
        table,
        palm,
        palm_colliders,
        fingers: [fingers[0], fingers[1]],
        finger_reach,
        finger_colliders: [finger_colliders[0], finger_colliders[1]],
        palm_boxes: g.palm.clone(),
        table_half: th,
        joints: [joints[0], joints[1]],
        objects,
        dynamic,
        steps: 0,
        last_touch: [None; 2],
        memory_steps: (p.contact_memory / p.dt).round() as u32,
        drive: FingerDrive::Independent,
        frame_drop: 0.0,
        wake: Vec::new(),
        wake_parts: Vec::new(),
    })
}

/// Set the broad phase's skin, 4% of rapier's length unit, through that unit, and set every
/// other length rapier scales by it back to its value at the unit of 1 m: the integration
/// parameters' and the sleep speed of every body that is not fixed (the dynamic ones and the
/// kinematic palm, which the island manager's speed test reads too). Called once the bodies
/// are in.
fn set_broad_phase_skin(w: &mut PhysicsWorld, skin: f64) {
    let unit = (skin / BROAD_PHASE_SKIN_PER_UNIT) as f32;
    if unit == 1.0 {
        return;
    }
    let ip = &mut w.integration_parameters;
    ip.length_unit = unit;
    ip.normalized_allowed_linear_error /= unit;
    ip.normalized_prediction_distance /= unit;
    ip.normalized_max_corrective_velocity /= unit;
    ip.normalized_max_linear_velocity /= unit;
    ip.normalized_contact_recycle_distance /= unit;
    for (_, b) in w.bodies.iter_mut() {
        if !b.is_fixed() {
            b.activation_mut().normalized_linear_threshold /= unit;
        }
    }
}

impl World {
    fn target(&self) -> RigidBodyHandle {
        self.objects[0].1
    }
    fn step(&mut self, p: &SimulateParams, obs: &mut dyn Observer, phase: Phase) -> bool {
        self.wake_near_gripper();
        self.w.step();
        self.steps += 1;
        let t = self.target();
        for k in 0..2 {
            if self.touches(self.finger_colliders[k], t) {
                self.last_touch[k] = Some(self.steps);
            }
        }
        obs.step(&self.w, phase, self.target(), self.frame_drop);
        // Stable: every dynamic body finite and slower than the explosion limit.
        self.w.bodies.iter().all(|(_, b)| {
            !b.is_dynamic()
                || (b.translation().is_finite() && b.linvel().length() < p.explode_speed as f32)
        })
    }
    /// Wake every sleeping body the gripper could touch this step, before the step. Rapier
    /// wakes a sleeping body only once a step's narrow phase has found its first contact, so
    /// that step would solve the body without its contacts; and a new contact of the
    /// kinematic palm with a sleeping body gets a solver mark that rapier keeps while it
    /// recycles the pair, which can leave the palm's contact out of the solver for the rest
    /// of the trial (docs/reference.md, "Physics", `sleep_time`). The narrow phase finds a
    /// step's contacts at the poses the step starts from, within rapier's prediction
    /// distance, and a sleeping body does not move, so the gripper can touch it this step
    /// only if their boxes are that near now. Every sleeping body whose box comes within the
    /// prediction distance and a millimetre of a gripper part's box is woken, each step (the
    /// palm's box swept to where it is sent this step, a finger's grown by twice the
    /// farthest its points move in a step and the palm's move: more than the contact needs).
    /// The bodies are found in the broad phase's tree, whose boxes hold a sleeping body's,
    /// not among the narrow phase's pairs, which miss a pair the step's broad phase adds.
    fn wake_near_gripper(&mut self) {
        let ip = &self.w.integration_parameters;
        let (dt, near) = (ip.dt, ip.prediction_distance() + WAKE_MARGIN);
        let palm = &self.w.bodies[self.palm];
        let palm_move = (palm.next_position().translation - palm.translation()).length();
        let mut parts = std::mem::take(&mut self.wake_parts);
        parts.clear();
        for &c in &self.palm_colliders {
            let co = &self.w.colliders[c];
            let local = co.position_wrt_parent().copied().unwrap_or(Pose::IDENTITY);
            let swept = co.compute_swept_aabb(&(*palm.next_position() * local));
            parts.push(swept.loosened(near));
        }
        for (k, &c) in self.finger_colliders.iter().enumerate() {
            let f = &self.w.bodies[self.fingers[k]];
            let step = (f.linvel().length() + f.angvel().length() * self.finger_reach[k]) * dt;
            let grown = near + palm_move + 2.0 * step;
            parts.push(self.w.colliders[c].compute_aabb().loosened(grown));
        }
        let all = parts.iter().fold(Aabb::new_invalid(), |a, b| a.merged(b));
        let mut asleep = std::mem::take(&mut self.wake);
        for (_, co) in self
            .w
            .intersect_aabb_conservative(all, QueryFilter::default())
        {
            if let Some(b) = co.parent()
                && self.w.bodies[b].is_sleeping()
            {
                let at = co.compute_aabb();
                if parts.iter().any(|r| at.intersects(r)) {
                    asleep.push(b);
                }
            }
        }
        for b in asleep.drain(..) {
            self.w.bodies[b].wake_up(true);
        }
        (self.wake, self.wake_parts) = (asleep, parts);
    }
    /// Whether the target is steady (`steady_speed`), and with what: `Some(true)` if the
    /// target and both fingers move rigidly with the palm (at `palm_vel`) and no contact joins
    /// them or the palm to anything else; `Some(false)` if the target rests in the
    /// simulation's frame (where the table stands still) among bodies at rest, and the
    /// gripper, rising, holding nothing, its fingers still, is wholly above it. No point of a
    /// body may be faster than `steady_speed` relative to its frame. The rest of the scene
    /// may still move: it is not touching the target.
    fn steady(&self, p: &SimulateParams, palm_vel: Vec3) -> Option<bool> {
        let eps = p.steady_speed as f32;
        let t = self.target();
        let reach =
            |h: RigidBodyHandle| self.dynamic.iter().find(|d| d.0 == h).map_or(0.0, |d| d.1);
        // How fast a point of `h` can move relative to a frame moving at `v`.
        let speed = |h: RigidBodyHandle, v: Vec3| {
            let b = &self.w.bodies[h];
            (b.linvel() - v).length() + b.angvel().length() * reach(h)
        };
        let gripper = |h: RigidBodyHandle| h == self.palm || self.fingers.contains(&h);
        let held = self.fingers.iter().any(|&f| self.touches_body(f, t));
        let parts = |h: RigidBodyHandle| self.w.bodies[h].colliders().iter().copied();
        // The bodies `h` touches, one per contact pair.
        let touching = |h: RigidBodyHandle| parts(h).flat_map(|c| self.partners(c));
        if held {
            let group = |b: Option<RigidBodyHandle>| b.is_some_and(|b| b == t || gripper(b));
            let steady = speed(t, palm_vel) <= eps
                && self.fingers.iter().all(|&f| speed(f, palm_vel) <= eps)
                && [t, self.palm, self.fingers[0], self.fingers[1]]
                    .into_iter()
                    .all(|h| touching(h).all(group));
            steady.then_some(true)
        } else {
            let at_rest = |b: Option<RigidBodyHandle>| {
                b.is_some_and(|b| {
                    let body = &self.w.bodies[b];
                    !gripper(b) && (!body.is_dynamic() || speed(b, Vec3::ZERO) <= eps)
                })
            };
            // The gripper must be clear of the target for good: rising (it only rises in the
            // phases that carry), wholly above the target, its fingers still on the palm, and
            // holding nothing (a body it carried would be left behind). Cheapest tests first.
            let above = || {
                let top = parts(t)
                    .map(|c| self.w.colliders[c].compute_aabb().maxs.z)
                    .fold(f32::NEG_INFINITY, f32::max);
                self.palm_colliders
                    .iter()
                    .chain(&self.finger_colliders)
                    .all(|&c| self.w.colliders[c].compute_aabb().mins.z > top)
            };
            let holds_nothing = || {
                [self.palm, self.fingers[0], self.fingers[1]]
                    .into_iter()
                    .all(|h| touching(h).all(|b| b.is_none_or(|b| !self.w.bodies[b].is_dynamic())))
            };
            let steady = palm_vel.z > 0.0
                && speed(t, Vec3::ZERO) <= eps
                && self.fingers.iter().all(|&f| speed(f, palm_vel) <= eps)
                && above()
                && holds_nothing()
                && touching(t).all(at_rest);
            steady.then_some(false)
        }
    }
    /// Whether a gripper body (finger or palm) has an active contact with body `b`.
    fn touches_body(&self, gripper: RigidBodyHandle, b: RigidBodyHandle) -> bool {
        self.w.bodies[gripper]
            .colliders()
            .iter()
            .any(|&c| self.touches(c, b))
    }
    /// Carry a steady state (`steady`) to its phase's end: the palm and the fingers go `ahead`
    /// farther, with the target if it is held; the rest stays.
    fn carry(&mut self, held: bool, ahead: Vec3) {
        let moved = [self.palm, self.fingers[0], self.fingers[1]]
            .into_iter()
            .chain(held.then_some(self.target()));
        for h in moved {
            let b = &mut self.w.bodies[h];
            let at = b.translation() + ahead;
            b.set_translation(at, true);
        }
    }
    /// Whether finger `k` touched the target within the contact memory.
    fn on_target(&self, k: usize) -> bool {
        self.last_touch[k].is_some_and(|s| self.steps - s <= self.memory_steps)
    }
    /// Drive both fingers at `speed` (inwards) with at most `force`.
    fn set_fingers(&mut self, speed: f32, force: f32) {
        for j in self.joints {
            if let Some(j) = self.w.impulse_joints.get_mut(j, true) {
                j.data
                    .set_motor_velocity(JointAxis::LinX, speed, MOTOR_DAMPING)
                    .set_motor_max_force(JointAxis::LinX, force);
            }
        }
    }
    /// Close the fingers at `speed` with a squeeze of `force` each. Independent fingers
    /// (`grip_compliance` 0) are each a velocity motor limited to `force`, and a finger ahead
    /// of the other is slowed by `finger_coupling` × the difference in travel (1/s). Under the
    /// shared-travel hold, once both fingers touch something, both motors target one travel,
    /// advancing at `speed` and at most `grip_compliance` past the fingers' mean travel, with a
    /// stiffness of `force` ÷ the compliance: the squeeze is `force`, and the pair's common
    /// motion meets twice that stiffness.
    fn close_fingers(&mut self, g: &GripperModel, p: &SimulateParams, speed: f32, force: f32) {
        let st = self.finger_state(g);
        let mean = (st[0].0 + st[1].0) * 0.5;
        if self.drive == FingerDrive::Waiting
            && self
                .finger_colliders
                .iter()
                .all(|&c| self.partners(c).next().is_some())
        {
            self.drive = FingerDrive::Held(mean);
        }
        if let FingerDrive::Held(last) = self.drive {
            let eps = p.grip_compliance as f32;
            let stiffness = force / eps;
            let damping = 2.0 * p.grip_damping_ratio as f32 * (stiffness * g.finger_mass).sqrt();
            let target = (last + speed * p.dt as f32).min(mean + eps).min(g.stroke);
            self.drive = FingerDrive::Held(target);
            for j in self.joints {
                if let Some(j) = self.w.impulse_joints.get_mut(j, true) {
                    j.data
                        .set_motor(JointAxis::LinX, target, 0.0, stiffness, damping)
                        .set_motor_max_force(JointAxis::LinX, p.grip_force_cap as f32 * force);
                }
            }
            return;
        }
        let coupling = p.finger_coupling as f32;
        for k in 0..2 {
            let ahead = st[k].0 - st[1 - k].0;
            let v = speed - coupling * ahead;
            if let Some(j) = self.w.impulse_joints.get_mut(self.joints[k], true) {
                j.data
                    .set_motor_velocity(JointAxis::LinX, v, MOTOR_DAMPING)
                    .set_motor_max_force(JointAxis::LinX, force);
            }
        }
    }
    /// Each finger's inward travel and inward speed.
    fn finger_state(&self, g: &GripperModel) -> [(f32, f32); 2] {
        let palm = &self.w.bodies[self.palm];
        let pp = *palm.position();
        [0, 1].map(|k| {
            let f = &self.w.bodies[self.fingers[k]];
            let (_, c, dir) = g.fingers[k];
            let axis = pp.rotation * dir;
            let travel = (f.translation() - pp * c).dot(axis);
            let speed = (f.linvel() - palm.linvel()).dot(axis);
            (travel, speed)
        })
    }
    /// The gap at each contact point of `pair` with the colliders where they are now, m
    /// (negative: penetration). Rapier recycles a pair that has barely moved since its last
    /// full contact update: it keeps that update's points and their gaps (`dist`) until the
    /// pair has drifted its recycle distance (5 cm) or a body has turned about 11°, so `dist`
    /// and `has_any_active_contact` can be centimetres out of date. The points stay as they
    /// are, fixed on each shape as the solver's are, and the gap along the manifold's normal is
    /// measured afresh, as parry's `ContactManifold::update_separations` does, less the
    /// colliders' contact skins as rapier counts them. A collider's pose is its body's pose now
    /// (rapier moves colliders only in a step, and `carry` moves bodies between steps).
    fn gaps<'a>(&'a self, pair: &'a ContactPair) -> impl Iterator<Item = f32> + 'a {
        let pose = |c: ColliderHandle, sub: Option<&Pose>| {
            let co = &self.w.colliders[c];
            let at = match (co.parent(), co.position_wrt_parent()) {
                (Some(b), Some(rel)) => *self.w.bodies[b].position() * *rel,
                _ => *co.position(),
            };
            sub.map_or(at, |s| at * *s)
        };
        let skins = self.w.colliders[pair.collider1].contact_skin()
            + self.w.colliders[pair.collider2].contact_skin();
        pair.manifolds().iter().flat_map(move |m| {
            let pos12 = pose(pair.collider1, m.subshape_pos1())
                .inv_mul(&pose(pair.collider2, m.subshape_pos2()));
            m.points
                .iter()
                .map(move |pt| (pos12 * pt.local_p2 - pt.local_p1).dot(m.local_n1) - skins)
        })
    }
    /// Whether `pair` touches now: one of its contact points is closer than rapier's
    /// prediction distance (what makes a point a solver contact) at the colliders' poses now.
    fn touching_now(&self, pair: &ContactPair) -> bool {
        let touch = self.w.integration_parameters.prediction_distance();
        self.gaps(pair).any(|gap| gap < touch)
    }
    /// The body of every collider that `collider` touches now (`touching_now`).
    fn partners(
        &self,
        collider: ColliderHandle,
    ) -> impl Iterator<Item = Option<RigidBodyHandle>> + '_ {
        self.w
            .contact_pairs_with(collider)
            .filter(|pair| self.touching_now(pair))
            .map(move |pair| {
                let other = if pair.collider1 == collider {
                    pair.collider2
                } else {
                    pair.collider1
                };
                self.w.colliders[other].parent()
            })
    }
    fn touches(&self, collider: ColliderHandle, body: RigidBodyHandle) -> bool {
        self.partners(collider).any(|b| b == Some(body))
    }
    /// Which of the fingers touch the target (within `contact_memory`); whether they touch
    /// another object.
    fn grip(&self) -> ([bool; 2], bool) {
        let on_target = [self.on_target(0), self.on_target(1)];
        // One pass over each finger's pairs, not one per object.
        let on_other = self.finger_colliders.iter().any(|&c| {
            self.partners(c)
                .flatten()
                .any(|b| self.objects[1..].iter().any(|o| o.1 == b))
        });
        (on_target, on_other)
    }
    /// The gap now (`gaps`) at every contact point of a gripper part with an object or the
    /// table, m.
    fn gripper_gaps(&self) -> impl Iterator<Item = f32> + '_ {
        self.palm_colliders
            .iter()
            .chain(self.finger_colliders.iter())
            .flat_map(|&c| self.w.contact_pairs_with(c))
            .flat_map(|pair| self.gaps(pair))
    }
    /// Deepest penetration of a gripper part into an object or the table, m. The palm is
    /// kinematic and the table fixed, and rapier computes no contacts between two such bodies,
    /// so the palm boxes' depth below the table top is measured geometrically.
    fn gripper_penetration(&self) -> f32 {
        let contacts = self.gripper_gaps().map(|gap| -gap).fold(0.0, f32::max);
        let table = &self.w.bodies[self.table];
        let top = table.translation().z + 0.05;
        let palm = *self.w.bodies[self.palm].position();
        let below = self
            .palm_boxes
            .iter()
            .flat_map(|&(half, c)| {
                [-1.0f32, 1.0].into_iter().flat_map(move |sx| {
                    [-1.0f32, 1.0].into_iter().flat_map(move |sy| {
                        [-1.0f32, 1.0]
                            .into_iter()
                            .map(move |sz| c + Vec3::new(sx * half.x, sy * half.y, sz * half.z))
                    })
                })
            })
            .map(|corner| palm * corner)
            .filter(|w| w.x.abs() <= self.table_half && w.y.abs() <= self.table_half)
            .map(|w| top - w.z)
            .fold(0.0, f32::max);
        contacts.max(below)
    }
    /// How far a finger has been pushed off its slot on the palm (the prismatic joint gives
    /// way under a blocked finger instead of the finger penetrating), m.
    fn finger_deflection(&self, g: &GripperModel) -> f32 {
        let pp = *self.w.bodies[self.palm].position();
        (0..2)
            .map(|k| {
                let (_, c, dir) = g.fingers[k];
                let axis = pp.rotation * dir;
                let at = self.w.bodies[self.fingers[k]].translation();
                let slot = pp * c;
                let travel = (at - slot).dot(axis);
                (at - (slot + axis * travel)).length()
            })
            .fold(0.0, f32::max)
    }
    /// Where body `b` is in the world (the simulation's frame is `frame_drop` higher). Every
    /// measurement of where objects are goes through it.
    fn world_at(&self, b: RigidBodyHandle) -> Vec3 {
        self.w.bodies[b].translation() - Vec3::Z * self.frame_drop
    }
    fn target_z(&self) -> f32 {
        self.world_at(self.target()).z
    }
    /// Measure displacements from where the objects are now.
    fn rebase(&mut self) {
        for k in 0..self.objects.len() {
            self.objects[k].2 = self.world_at(self.objects[k].1);
        }
    }
    /// Largest displacement of an object a gripper part touches now (an object that creeps
    /// on its own, untouched, is not the gripper's doing).
    fn pushed_displacement(&self) -> f32 {
        // The bodies the gripper touches, read once, not once per object.
        let touched: Vec<RigidBodyHandle> = self
            .palm_colliders
            .iter()
            .chain(self.finger_colliders.iter())
            .flat_map(|&c| self.partners(c).flatten())
            .collect();
        self.objects
            .iter()
            .filter(|&&(_, b, _)| touched.contains(&b))
            .map(|&(_, b, p0)| (self.world_at(b) - p0).length())
            .fold(0.0, f32::max)
    }
    fn max_other_displacement(&self) -> f32 {
        self.objects[1..]
            .iter()
            .map(|&(_, b, p0)| (self.world_at(b) - p0).length())
            .fold(0.0, f32::max)
    }
}

/// Counts the steps in a row at which a phase's state was steady (`World::steady`).
struct Steady {
    need: u32,
    run: u32,
    last: Option<bool>,
}

impl Steady {
    fn new(p: &SimulateParams) -> Self {
        Steady {
            need: (p.steady_time / p.dt).ceil().max(1.0) as u32,
            run: 0,
            last: None,
        }
    }
    /// After a step: once the target has been steady the same way for `steady_time`, whether
    /// it is held (`World::steady`), else None (always None when `steady_speed` is 0).
    fn check(&mut self, s: &World, p: &SimulateParams, palm_vel: Vec3) -> Option<bool> {
        if p.steady_speed <= 0.0 {
            return None;
        }
        let now = s.steady(p, palm_vel);
        self.run = match now {
            Some(_) if now == self.last => self.run + 1,
            Some(_) => 1,
            None => 0,
        };
        self.last = now;
        if self.run >= self.need { now } else { None }
    }
}

/// Run one trial of `procedure` with the gripper at `pose` (gripper frame → world) grasping
/// `target`. Returns None if `target` is not in the scene.
pub fn run(
    scene: &TrialScene,
    target: u32,
    g: &GripperModel,
    pose: &Pose,
    procedure: Procedure,
    p: &SimulateParams,
    obs: &mut dyn Observer,
) -> Option<TrialResult> {
    let dt = p.dt as f32;
    let released = procedure == Procedure::Released;
    let back = if released {
        0.0
    } else {
        p.pregrasp_offset as f32
    };
    let start = Pose::from_parts(
        pose.translation + pose.rotation * Vec3::Z * back,
        pose.rotation,
    );
    let mut s = build(scene, target, g, pose, &start, p)?;
    // Where the gripper starts must be free: contacts are only known after a step, so the
    // first step decides (nothing has moved much in one step). Then the scene settles in this
    // integrator for `settle_time` with the gripper at its start, so the small penetrations
    // left by scene assembly (another integrator) are resolved before anything is measured:
    // displacements count from here.
    s.set_fingers(0.0, g.finger_force);
    s.w.bodies[s.palm].set_next_kinematic_position(start);
    let first_phase = if released {
        Phase::Close
    } else {
        Phase::Approach
    };
    let settle_steps = (p.settle_time as f32 / dt).ceil().max(1.0) as u32;
    let mut decided = None;
    for i in 0..settle_steps {
        if !s.step(p, obs, first_phase) {
            decided = Some(Outcome::Unstable);
            break;
        }
        if i == 0
            && (s.gripper_penetration() > p.penetration_tolerance as f32
                || s.finger_deflection(g) > p.penetration_tolerance as f32)
        {
            decided = Some(Outcome::Collided);
            break;
        }
    }
    s.rebase();
    let z0 = s.target_z();
    let p0 = s.world_at(s.target());
    let mut res = TrialResult {
        outcome: Outcome::Success,
        steps: 0,
        decide_time: 0.0,
        closing_displacement: 0.0,
        slip_distance: f32::NAN,
        height_change: 0.0,
        max_other_displacement: 0.0,
    };
    let finish = |s: &World, mut r: TrialResult, o: Outcome| {
        r.outcome = o;
        r.steps = s.steps;
        r.decide_time = s.steps as f32 * dt;
        r.height_change = s.target_z() - z0;
        r.max_other_displacement = s.max_other_displacement();
        Some(r)
    };
    macro_rules! step {
        ($phase:expr) => {
            if !s.step(p, obs, $phase) {
                return finish(&s, res, Outcome::Unstable);
            }
        };
    }
    if let Some(o) = decided {
        return finish(&s, res, o);
    }
    // Approach.
    if back > 0.0 {
        let n = (back / (p.approach_speed as f32 * dt)).ceil().max(1.0) as u32;
        for i in 1..=n {
            let f = i as f32 / n as f32;
            let at = Pose::from_parts(start.translation.lerp(pose.translation, f), pose.rotation);
            s.w.bodies[s.palm].set_next_kinematic_position(at);
            step!(Phase::Approach);
            if s.gripper_penetration() > p.penetration_tolerance as f32
                || s.finger_deflection(g) > p.penetration_tolerance as f32
                || s.pushed_displacement() > p.approach_displacement as f32
            {
                return finish(&s, res, Outcome::Collided);
            }
        }
    }
    // Close until both fingers stall or reach the end of their stroke.
    s.w.bodies[s.palm].set_next_kinematic_position(*pose);
    if p.grip_compliance > 0.0 {
        s.drive = FingerDrive::Waiting;
    }
    let stall_steps = (p.stall_time as f32 / dt).ceil() as u32;
    let mut stalled = 0;
    let close_steps = (p.close_timeout as f32 / dt).ceil() as u32;
    let ramp_steps = (p.force_ramp as f32 / dt).ceil() as u32;
    // The squeeze: the gripper's force, or at most grip_force_per_weight × the target's weight.
    let squeeze = if p.grip_force_per_weight > 0.0 {
        g.finger_force
            .min(p.grip_force_per_weight as f32 * 9.81 * s.w.bodies[s.target()].mass())
    } else {
        g.finger_force
    };
    for i in 0..close_steps {
        let ramp = if i < ramp_steps {
            (i + 1) as f32 / ramp_steps as f32
        } else {
            1.0
        };
        s.close_fingers(g, p, g.closing_speed, squeeze * ramp);
        step!(Phase::Close);
        let st = s.finger_state(g);

        if st.iter().all(|&(travel, _)| travel >= g.stroke - 1e-4) {
            break;
        }
        if st.iter().all(|&(_, v)| v < p.stall_speed as f32) {
            stalled += 1;
            if stalled >= stall_steps {
                break;
            }
        } else {
            stalled = 0;
        }
    }
    res.closing_displacement = (s.world_at(s.target()) - p0).length();
    let (on, other) = s.grip();
    if !on[0] && !on[1] && !released {
        return finish(
            &s,
            res,
            if other {
                Outcome::OtherObject
            } else {
                Outcome::Empty
            },
        );
    }
    if released {
        // The table goes down and the gripper stays, simulated in the table's frame: there
        // the table stands still and the gripper rises at the table's speed, and every
        // dynamic body starts with that speed upwards (at rest in the world when the table
        // starts down). Physics is the same in a frame moving at constant velocity, and a
        // still table costs half as much to solve as a moving one, whose every contact
        // involves the one body. Objects `influence_margin` fixed stay where they are on the
        // table, so they go down with it in the world, as resting objects do.
        let n = (p.released_duration as f32 / dt).ceil() as u32;
        let v = p.released_table_speed as f32;
        let zs = s.target_z();
        let failed = match (on[0] || on[1], other) {
            (false, true) => Outcome::OtherObject,
            (false, false) => Outcome::Empty,
            (true, _) => Outcome::Dropped,
        };
        let handles: Vec<RigidBodyHandle> =
            s.w.bodies
                .iter()
                .filter(|(_, b)| b.is_dynamic())
                .map(|(h, _)| h)
                .collect();
        for h in handles {
            let b = &mut s.w.bodies[h];
            let up = b.linvel() + Vec3::Z * v;
            b.set_linvel(up, true);
        }
        let mut steady = Steady::new(p);
        for i in 1..=n {
            s.frame_drop = v * dt * i as f32;
            let at = Pose::from_parts(pose.translation + Vec3::Z * s.frame_drop, pose.rotation);
            s.w.bodies[s.palm].set_next_kinematic_position(at);
            // The shared-travel hold's target follows the fingers, and a hold not yet on can
            // still start (with `grip_compliance` 0 the motors keep what the close left them).
            if s.drive != FingerDrive::Independent {
                s.close_fingers(g, p, g.closing_speed, squeeze);
            }
            step!(Phase::LowerTable);
            if let Some(held) = steady.check(&s, p, Vec3::Z * v) {
                let rest = v * dt * (n - i) as f32;
                s.carry(held, Vec3::Z * rest);
                s.frame_drop += rest;
                break;
            }
            // Decided early: the target has fallen `released_decided_margin` past the
            // threshold and neither finger touches it (within `contact_memory`, as `grip`
            // counts a touch). A measured rule, not a proof: a body pushed by a held neighbour
            // could lift it, and an instability later in the descent would have read as
            // `unstable`; on 10,952 trials neither happened (docs/reference.md, "Physics").
            if p.released_decided_margin > 0.0
                && s.target_z() - zs < (p.released_threshold - p.released_decided_margin) as f32
                && !(s.on_target(0) || s.on_target(1))
            {
                return finish(&s, res, failed);
            }
        }
        let ok = s.target_z() - zs >= p.released_threshold as f32;
        return finish(&s, res, if ok { Outcome::Success } else { failed });
    }
    // Lift.
    let lift = p.lift_height as f32;
    let zl = s.target_z();
    let n = (lift / (p.lift_speed as f32 * dt)).ceil().max(1.0) as u32;
    let mut loose = 0;
    let mut steady = Steady::new(p);
    for i in 1..=n {
        let at = Pose::from_parts(
            pose.translation + Vec3::Z * (lift * i as f32 / n as f32),
            pose.rotation,
        );
        s.w.bodies[s.palm].set_next_kinematic_position(at);
        s.close_fingers(g, p, g.closing_speed, squeeze);
        step!(Phase::Lift);
        let (on, _) = s.grip();
        loose = if on[0] || on[1] { 0 } else { loose + 1 };
        if loose as f32 * dt > 0.1 {
            res.slip_distance = lift * i as f32 / n as f32 - (s.target_z() - zl);
            return finish(&s, res, Outcome::Slipped);
        }
        if steady.check(&s, p, Vec3::Z * (lift / n as f32 / dt)) == Some(true) {
            s.carry(true, Vec3::Z * (lift * (n - i) as f32 / n as f32));
            break;
        }
    }
    let risen = s.target_z() - zl;
    res.slip_distance = lift - risen;
    let (on, _) = s.grip();
    if res.slip_distance > p.rise_tolerance as f32 || !(on[0] && on[1]) {
        return finish(&s, res, Outcome::Slipped);
    }
    // Tug.
    let m = s.w.bodies[s.target()].mass();
    let pulls = [
        Vec3::new(0.0, 0.0, 1.0),
        Vec3::new(0.0, 2.0, 1.0),
        Vec3::new(0.0, -2.0, 1.0),
        Vec3::new(2.0, 0.0, 1.0),
        Vec3::new(-2.0, 0.0, 1.0),
    ];
    let n = (p.tug_duration as f32 / dt).ceil() as u32;
    for d in pulls {
        let f = d.normalize() * (p.tug_g as f32 * 9.81 * m);
        let mut steady = Steady::new(p);
        for _ in 0..n {
            let t = s.target();
            let b = &mut s.w.bodies[t];
            b.reset_forces(true);
            b.add_force(f, true);
            s.close_fingers(g, p, g.closing_speed, squeeze);
            step!(Phase::Tug);
            let (on, _) = s.grip();
            if !on[0] && !on[1] {
                return finish(&s, res, Outcome::Dropped);
            }
            if steady.check(&s, p, Vec3::ZERO) == Some(true) {
                break;
            }
        }
        let (on, _) = s.grip();
        if !(on[0] && on[1]) {
            return finish(&s, res, Outcome::Dropped);
        }
    }
    let t = s.target();
    s.w.bodies[t].reset_forces(true);
    let ok = s.target_z() - zl >= lift - p.rise_tolerance as f32;
    finish(
        &s,
        res,
        if ok {
            Outcome::Success
        } else {
            Outcome::Dropped
        },
    )
}

#[cfg(test)]
mod tests {
    use super::super::cases::*;
    use super::*;

    /// The known-answer cases whose trial under `p` does not give their label, described.
    fn wrong_answers(p: &SimulateParams) -> Vec<String> {
        all()
            .iter()
            .filter_map(|c| {
                let r = run_case(c, p);
                (!(c.holds)(&r)).then(|| {
                    format!(
                        "{} ({:?}): want {}, got {r:?}",
                        c.name, c.procedure, c.expect
                    )
                })
            })
            .collect()
    }

    #[test]
    fn every_known_answer_trial_gets_its_label() {
        let wrong = wrong_answers(&SimulateParams::default());
        assert!(wrong.is_empty(), "{}", wrong.join("\n"));
    }

    /// Every known answer holds with independent fingers (`grip_compliance` 0), at the other
    /// compliance measured in docs/reference.md (2 mm), and at a damping ratio of 0.2, whose
    /// motors lag their target: the hold starts only once both fingers touch, so a lagging
    /// finger cannot stall the close short of the object (the defaults are the test above).
    #[test]
    fn every_known_answer_holds_with_other_finger_drives() {
        for (compliance, zeta) in [(0.0, 1.0), (0.002, 1.0), (0.001, 0.2)] {
            let p = SimulateParams {
                grip_compliance: compliance,
                grip_damping_ratio: zeta,
                ..SimulateParams::default()
            };
            let wrong = wrong_answers(&p);
            assert!(
                wrong.is_empty(),
                "at {compliance} m, ζ {zeta}:\n{}",
                wrong.join("\n")
            );
        }
    }

    /// Every known answer holds at rapier's own broad-phase skin (4 cm) and at 5 mm, so the
    /// default's labels do not hang on which idle pairs the narrow phase looks at.
    #[test]
    fn every_known_answer_holds_at_other_broad_phase_skins() {
        for skin in [0.04, 0.005] {
            let p = SimulateParams {
                broad_phase_skin: skin,
                ..SimulateParams::default()
            };
            let wrong = wrong_answers(&p);
            assert!(wrong.is_empty(), "at {skin} m:\n{}", wrong.join("\n"));
        }
    }

    /// Held to one travel, the fingers and the box between them do not drift along the
    /// closing axis under the pulls along it: the pull (the box's weight, 1 N) meets twice the
    /// hold's stiffness (60 N ÷ 1 mm). Independent fingers, both at their force limit, hold
    /// nothing against such a pull, and the same measurement sees the pair drift.
    #[test]
    fn the_shared_travel_hold_keeps_a_held_box_on_the_closing_axis() {
        struct Drift {
            start: Option<Vec3>,
            most: f32,
        }
        impl Observer for Drift {
            fn step(&mut self, w: &PhysicsWorld, phase: Phase, t: RigidBodyHandle, _: f32) {
                if phase == Phase::Tug {
                    let x = w.bodies[t].translation();
                    let s = *self.start.get_or_insert(x);
                    self.most = self.most.max((x.x - s.x).abs());
                }
            }
        }
        let drift = |p: &SimulateParams| {
            let mut o = Drift {
                start: None,
                most: 0.0,
            };
            let pose = crate::fixtures::top_down(0.0, 0.0, 0.05);
            let r = run(
                &crate::fixtures::single_cube(),
                1,
                &fetch(),
                &pose,
                Procedure::Tug,
                p,
                &mut o,
            )
            .unwrap();
            assert_eq!(r.outcome, Outcome::Success, "{r:?}");
            o.most
        };
        let held = drift(&SimulateParams::default());
        assert!(SimulateParams::default().grip_compliance > 0.0);
        let free = drift(&SimulateParams {
            grip_compliance: 0.0,
            ..SimulateParams::default()
        });
        assert!(held < 0.0005, "held: {held} m along the closing axis");
        assert!(
            free > 10.0 * held.max(1e-5),
            "independent: {free} m, held: {held} m"
        );
    }

    /// `released` stops lowering the table once the target has fallen past the threshold clear
    /// of the fingers: every known-answer case gets the outcome the whole descent gives, no
    /// success is cut short, and the failures end sooner (with no steady phase cut short,
    /// which is tested on its own below).
    #[test]
    fn a_released_trial_decided_early_keeps_its_outcome() {
        let early = SimulateParams {
            steady_speed: 0.0,
            ..SimulateParams::default()
        };
        assert!(early.released_decided_margin > 0.0);
        let full = SimulateParams {
            released_decided_margin: 0.0,
            ..early.clone()
        };
        let mut cases: Vec<Case> = all()
            .into_iter()
            .filter(|c| c.procedure == Procedure::Released)
            .collect();
        // Held by both fingers, too slippery to stay: it slides out while they touch it.
        cases.push(Case {
            name: "a 2 kg cylinder at friction 0.05",
            scene: cylinder(),
            pose: from_above(0.10, 0.04),
            procedure: Procedure::Released,
            object_friction: 0.05,
            expect: "dropped",
            holds: |r| r.outcome == Outcome::Dropped,
        });
        let mut sooner = std::collections::BTreeSet::new();
        for c in &cases {
            let (a, b) = (run_case(c, &full), run_case(c, &early));
            assert_eq!(a.outcome, b.outcome, "{}: {a:?} / {b:?}", c.name);
            assert!(b.steps <= a.steps, "{}", c.name);
            if b.steps < a.steps {
                assert_ne!(b.outcome, Outcome::Success, "{}", c.name);
                sooner.insert(b.outcome.name());
            }
        }
        // Both failure kinds are decided early: a target never touched and one that slid out.
        assert!(
            sooner.contains("empty") && sooner.contains("dropped"),
            "decided early: {sooner:?}"
        );
    }

    /// A holding phase carried to its end once steady (`steady_speed`) gives every
    /// known-answer case the outcome the whole simulated phase gives (every step simulated, no
    /// early decision of any kind), to within a millimetre of the same heights, and the held
    /// ones take fewer steps under both procedures, in `tug`'s lift as well as its pulls.
    #[test]
    fn a_steady_phase_carried_to_its_end_keeps_its_outcome() {
        struct Phases(std::collections::BTreeMap<String, u32>);
        impl Observer for Phases {
            fn step(&mut self, _: &PhysicsWorld, phase: Phase, _: RigidBodyHandle, _: f32) {
                *self.0.entry(format!("{phase:?}")).or_default() += 1;
            }
        }
        let phases = |c: &Case, p: &SimulateParams| {
            let q = SimulateParams {
                object_friction: c.object_friction,
                ..p.clone()
            };
            let mut o = Phases(Default::default());
            run(&c.scene, 1, &fetch(), &c.pose, c.procedure, &q, &mut o).unwrap();
            o.0
        };
        let steady = SimulateParams::default();
        assert!(steady.steady_speed > 0.0);
        let full = SimulateParams {
            steady_speed: 0.0,
            released_decided_margin: 0.0,
            ..steady.clone()
        };
        let mut sooner = std::collections::BTreeSet::new();
        for c in all() {
            let (a, b) = (run_case(&c, &full), run_case(&c, &steady));
            assert_eq!(a.outcome, b.outcome, "{}: {a:?} / {b:?}", c.name);
            assert!(b.steps <= a.steps, "{}: {a:?} / {b:?}", c.name);
            assert!(
                (a.height_change - b.height_change).abs() < 1e-3,
                "{}: {a:?} / {b:?}",
                c.name
            );
            if b.outcome == Outcome::Success && b.steps < a.steps {
                sooner.insert(format!("{:?}", c.procedure));
                let (pa, pb) = (phases(&c, &full), phases(&c, &steady));
                for (phase, n) in pb {
                    if n < pa[&phase] {
                        sooner.insert(format!("phase {phase}"));
                    }
                }
            }
        }
        for carried in [
            "Tug",
            "Released",
            "phase Lift",
            "phase Tug",
            "phase LowerTable",
        ] {
            assert!(
                sooner.contains(carried),
                "{carried} never carried early: {sooner:?}"
            );
        }
    }

    /// `released` is simulated in the table's frame and reports in the world's: a held cube
    /// stays where it was while the table goes down, a fixed object far off on the table goes
    /// down with it, and a cube the fingers miss goes down too, decided early.
    #[test]
    fn a_released_trial_reports_world_heights() {
        let p = SimulateParams::default();
        let s = TrialScene {
            bodies: vec![
                block(1, [0.025; 3], 0.1, 1.0, Vec3::new(0.0, 0.0, 0.025)),
                block(2, [0.025; 3], 0.1, 1.0, Vec3::new(-0.4, 0.3, 0.025)),
            ],
            support: SceneSupport::default(),
        };
        let g = fetch();
        let held = run(
            &s,
            1,
            &g,
            &from_above(0.05, 0.03),
            Procedure::Released,
            &p,
            &mut NoObserver,
        )
        .unwrap();
        assert_eq!(held.outcome, Outcome::Success, "{held:?}");
        assert!(held.height_change.abs() < 0.01, "{held:?}");
        let descent = (p.released_table_speed * p.released_duration) as f32;
        assert!(
            (held.max_other_displacement - descent).abs() < 1e-3,
            "the far cube went down {} with the table's {descent}: {held:?}",
            held.max_other_displacement
        );
        // 10 cm to the side: the fingers close on air over the table.
        let mut beside = from_above(0.05, 0.03);
        beside.translation.y += 0.1;
        let missed = run(&s, 1, &g, &beside, Procedure::Released, &p, &mut NoObserver).unwrap();
        let whole = SimulateParams {
            steady_speed: 0.0,
            released_decided_margin: 0.0,
            ..p.clone()
        };
        let all_steps = run(
            &s,
            1,
            &g,
            &beside,
            Procedure::Released,
            &whole,
            &mut NoObserver,
        );
        assert_eq!(missed.outcome, Outcome::Empty, "{missed:?}");
        assert!(
            missed.height_change < p.released_threshold as f32
                && missed.steps < all_steps.unwrap().steps,
            "{missed:?}"
        );
    }

    #[test]
    fn the_box_rises_with_the_palm_and_a_stack_trial_repeats_exactly() {
        let p = SimulateParams::default();
        let s = TrialScene {
            bodies: vec![block(1, [0.025; 3], 0.1, 1.0, Vec3::new(0.0, 0.0, 0.025))],
            support: SceneSupport::default(),
        };
        let r = run(
            &s,
            1,
            &fetch(),
            &from_above(0.05, 0.03),
            Procedure::Tug,
            &p,
            &mut NoObserver,
        )
        .unwrap();
        assert!(
            (r.height_change - 0.10).abs() < p.rise_tolerance as f32,
            "{r:?}"
        );
        let (s, pose) = stack();
        let a = run(&s, 1, &fetch(), &pose, Procedure::Tug, &p, &mut NoObserver).unwrap();
        let b = run(&s, 1, &fetch(), &pose, Procedure::Tug, &p, &mut NoObserver).unwrap();
        assert_eq!(format!("{a:?}"), format!("{b:?}"));
        assert!(a.max_other_displacement > 0.01, "{a:?}");
    }

    /// The gripper collides with the table: a finger starting inside it is `collided`, as the
    /// parameter docs say, before anything moves.
    #[test]
    fn a_gripper_starting_inside_the_table_collides() {
        let p = SimulateParams::default();
        let s = TrialScene {
            bodies: vec![block(1, [0.025; 3], 0.1, 1.0, Vec3::new(0.0, 0.0, 0.025))],
            support: SceneSupport::default(),
        };
        // 20 cm from the box, only the table is in the way. `released` starts at the grasp
        // pose, fingertips 1 cm below the table top; `tug` starts 5 cm back, so its pose is
        // 6 cm below. Then the palm itself (kinematic, with no contacts against the fixed
        // table) reaching into the table: fingertips 9 cm down puts the base 3 cm in.
        for (procedure, z) in [
            (Procedure::Released, -0.01),
            (Procedure::Tug, -0.06),
            (Procedure::Released, -0.09),
        ] {
            let pose = Pose::from_parts(Vec3::new(0.2, 0.0, z), gripper_rotation_z());
            let r = run(&s, 1, &fetch(), &pose, procedure, &p, &mut NoObserver).unwrap();
            assert_eq!(r.outcome, Outcome::Collided, "{procedure:?} at {z}: {r:?}");
            assert!(r.steps <= 1, "decided at the first step: {r:?}");
        }
    }

    /// An approach that runs a finger into the top of a box is a collision whatever the box
    /// weighs: the test is a displacement or a penetration, not an impulse.
    #[test]
    fn an_approach_collision_does_not_depend_on_mass() {
        let p = SimulateParams::default();
        for mass in [0.001, 0.1, 2.0] {
            let s = TrialScene {
                bodies: vec![block(1, [0.025; 3], mass, 1.0, Vec3::new(0.0, 0.0, 0.025))],
                support: SceneSupport::default(),
            };
            // Shifted 4.6 cm in x: the left finger comes down on the box's top face, the
            // target is the box (the collision check would have refused this pose).
            let mut pose = from_above(0.05, 0.03);
            pose.translation.x -= 0.046;
            let r = run(&s, 1, &fetch(), &pose, Procedure::Tug, &p, &mut NoObserver).unwrap();
            assert_eq!(r.outcome, Outcome::Collided, "{mass} kg: {r:?}");
        }
    }

    /// The world of a trial on `scene` with the gripper at `pose`, every object dynamic, at a
    /// broad-phase skin of `skin`, after three steps (rapier finds the broad phase's pairs
    /// from the second step on).
    fn stepped(scene: &TrialScene, pose: &Pose, skin: f64) -> World {
        let p = SimulateParams {
            broad_phase_skin: skin,
            influence_margin: 0.0,
            ..SimulateParams::default()
        };
        let mut s = build(scene, 1, &fetch(), pose, pose, &p).unwrap();
        for _ in 0..3 {
            s.w.step();
        }
        s
    }

    /// The broad phase's skin only decides which pairs of colliders the narrow phase looks
    /// at: every length rapier scales by its length unit stays where it is, the pairs that
    /// touch are the same, and a tighter skin than rapier's drops the idle pairs of boxes 2 cm
    /// apart.
    #[test]
    fn the_broad_phase_skin_changes_only_the_idle_pairs() {
        let at = |x: f32, y: f32| Vec3::new(x, y, 0.025);
        let bodies = (0..6u32)
            .map(|k| {
                block(
                    k + 1,
                    [0.025; 3],
                    0.1,
                    1.0,
                    at(0.07 * k as f32, 0.07 * (k % 2) as f32),
                )
            })
            .collect();
        let s = TrialScene {
            bodies,
            support: SceneSupport::default(),
        };
        let pose = from_above(0.05, 0.03);
        let (wide, tight) = (stepped(&s, &pose, 0.04), stepped(&s, &pose, 0.004));
        let ip = |s: &World| {
            let i = &s.w.integration_parameters;
            [
                i.allowed_linear_error(),
                i.prediction_distance(),
                i.max_corrective_velocity(),
                i.max_linear_velocity(),
                i.contact_recycle_distance(),
            ]
        };
        let (a, b) = (ip(&wide), ip(&tight));
        for k in 0..a.len() {
            assert!(
                (a[k] - b[k]).abs() <= 1e-6 * a[k],
                "length {k}: {} and {}",
                a[k],
                b[k]
            );
        }
        assert!(tight.w.integration_parameters.length_unit < 0.2);
        let sleep = |s: &World| {
            let unit = s.w.integration_parameters.length_unit;
            s.w.bodies
                .iter()
                .filter(|(_, b)| !b.is_fixed())
                .map(|(_, b)| b.activation().normalized_linear_threshold * unit)
                .collect::<Vec<_>>()
        };
        let (a, b) = (sleep(&wide), sleep(&tight));
        assert_eq!(a.len(), 9, "six boxes, two fingers and the palm move");
        assert!(
            a.iter()
                .zip(&b)
                .all(|(x, y)| (x - y).abs() <= 1e-6 * x.abs()),
            "{a:?} {b:?}"
        );
        let pairs = |s: &World, active: bool| {
            let mut v: Vec<_> =
                s.w.narrow_phase
                    .contact_pairs()
                    .filter(|c| !active || c.has_any_active_contact())
                    .map(|c| {
                        let (a, b) = (c.collider1.into_raw_parts(), c.collider2.into_raw_parts());
                        (a.min(b), a.max(b))
                    })
                    .collect();
            v.sort();
            v
        };
        assert_eq!(pairs(&wide, true), pairs(&tight, true));
        assert!(pairs(&wide, true).len() >= 6, "each box rests on the table");
        assert!(
            pairs(&tight, false).len() < pairs(&wide, false).len(),
            "{} pairs with a 4 mm skin, {} with 4 cm",
            pairs(&tight, false).len(),
            pairs(&wide, false).len()
        );
        // The skin is the length asked for: two boxes 2.5 cm apart make a pair when each box
        // is fattened by 1.5 cm (and half the 2 mm prediction), not when by 1 cm.
        let apart = |skin: f64| {
            let s = TrialScene {
                bodies: vec![
                    block(1, [0.025; 3], 0.1, 1.0, at(0.0, 0.0)),
                    block(2, [0.025; 3], 0.1, 1.0, at(0.075, 0.0)),
                ],
                support: SceneSupport::default(),
            };
            let far = Pose::from_translation(Vec3::new(0.0, 0.4, 0.3));
            let s = stepped(&s, &far, skin);
            let (a, b) = (s.objects[0].1, s.objects[1].1);
            s.w.narrow_phase.contact_pairs().any(|c| {
                let body = |h: ColliderHandle| s.w.colliders[h].parent();
                let (p, q) = (body(c.collider1), body(c.collider2));
                (p, q) == (Some(a), Some(b)) || (p, q) == (Some(b), Some(a))
            })
        };
        assert!(apart(0.015), "a 1.5 cm skin pairs boxes 2.5 cm apart");
        assert!(!apart(0.01), "a 1 cm skin does not pair boxes 2.5 cm apart");
    }

    /// A touch is read from where the bodies are now, not from rapier's recycled contact
    /// state: a box lifted 1 cm off the table (inside rapier's 5 cm recycle window, so the pair
    /// keeps its old contact points) no longer touches it, and a box pushed 3 mm into the table
    /// reads as deep as it still is after the step's push back out, where rapier's recycled
    /// gaps still say it rests.
    #[test]
    fn a_touch_is_read_from_the_poses_now() {
        let s = TrialScene {
            bodies: vec![block(1, [0.025; 3], 0.1, 1.0, Vec3::new(0.0, 0.0, 0.025))],
            support: SceneSupport::default(),
        };
        let far = Pose::from_translation(Vec3::new(0.0, 0.4, 0.3));
        // Rapier's reading, ours, the deepest gap now, the height of the box's lowest corner
        // above the table (the true gap), and the deepest gap rapier kept.
        let on_table = |s: &World| {
            let c = s.w.bodies[s.target()].colliders()[0];
            let table = s.w.bodies[s.table].colliders()[0];
            let pair = s.w.narrow_phase.contact_pair(c, table).unwrap();
            let deepest = s.gaps(pair).fold(f32::MAX, f32::min);
            let kept = pair.manifolds().iter().flat_map(|m| &m.points);
            let kept = kept.map(|pt| pt.dist).fold(f32::MAX, f32::min);
            let gap = s.w.colliders[c].compute_aabb().mins.z;
            (
                pair.has_any_active_contact(),
                s.touching_now(pair),
                deepest,
                gap,
                kept,
            )
        };
        let shifted = |dz: f32| {
            let mut s = stepped(&s, &far, 0.04);
            for _ in 0..20 {
                s.w.step();
            }
            let (rapier, now, deepest, gap, _) = on_table(&s);
            assert!(rapier && now, "resting");
            assert!((deepest - gap).abs() < 1e-4, "resting: {deepest} {gap}");
            let t = s.target();
            let b = &mut s.w.bodies[t];
            let at = b.translation() + Vec3::Z * dz;
            b.set_translation(at, true);
            b.set_linvel(Vec3::ZERO, true);
            s.w.gravity = Vec3::ZERO;
            s.w.step();
            on_table(&s)
        };
        let (rapier, now, deepest, gap, kept) = shifted(0.01);
        assert!(
            rapier,
            "rapier recycles the pair and still reports the contact"
        );
        assert!(kept.abs() < 1e-3, "rapier's kept gap: {kept}");
        assert!(!now && gap > 0.009, "lifted: {gap}");
        assert!((deepest - gap).abs() < 1e-4, "lifted: {deepest} {gap}");
        let (_, now, deepest, gap, kept) = shifted(-0.003);
        assert!(kept.abs() < 1e-3, "rapier's kept gap: {kept}");
        assert!(now && gap < -5e-4, "pushed in: {gap}");
        assert!((deepest - gap).abs() < 1e-4, "pushed in: {deepest} {gap}");
    }

    /// A sleeping body is woken before the step in which the gripper could first touch it,
    /// and only then, and the gripper itself never sleeps: a small box asleep 1.2 cm below a
    /// fingertip (a pair, through the broad phase's skin, but out of reach) stays asleep
    /// while the gripper stands, past the palm's half second, with the gripper awake; with the palm
    /// sent 1.1 cm down this step, the finger it carries comes within reach and the box is
    /// woken before the step; and a box a millimetre from the finger never falls asleep.
    #[test]
    fn the_gripper_wakes_a_sleeping_body_before_it_can_touch_it() {
        let p = SimulateParams {
            influence_margin: 0.0,
            ..SimulateParams::default()
        };
        let g = fetch();
        let probe = from_above(0.5, 0.0);
        let lone = |at: Vec3| TrialScene {
            bodies: vec![block(1, [0.01; 3], 0.05, 1.0, at)],
            support: SceneSupport::default(),
        };
        // Where the first fingertip is, from the gripper's origin.
        let s = build(&lone(Vec3::new(0.3, 0.3, 0.01)), 1, &g, &probe, &probe, &p).unwrap();
        let tip = s.w.colliders[s.finger_colliders[0]].compute_aabb();
        let under = tip.center() - probe.translation;
        let (below, box_top) = (probe.translation.z - tip.mins.z, 0.02);
        let scene = lone(Vec3::new(under.x, under.y, 0.01));
        let at =
            |gap: f32| Pose::from_parts(Vec3::new(0.0, 0.0, box_top + gap + below), probe.rotation);
        let start = at(0.012);
        let mut s = build(&scene, 1, &g, &start, &start, &p).unwrap();
        let b = s.target();
        let steps = ((p.sleep_time + 0.1) / p.dt).ceil() as usize;
        for _ in 0..steps {
            s.w.step();
        }
        assert!(s.w.bodies[b].is_sleeping(), "the box rests and sleeps");
        // The gripper stands still for longer than the palm's half second, and its island
        // stays awake: the fingers never sleep.
        for _ in 0..(0.6 / p.dt).ceil() as usize {
            s.w.step();
        }
        let gripper = [s.palm, s.fingers[0], s.fingers[1]];
        assert!(
            gripper.iter().all(|&h| !s.w.bodies[h].is_sleeping()),
            "the gripper sleeps"
        );
        let finger = s.finger_colliders[0];
        let paired = s.w.contact_pairs_with(finger).any(|pair| {
            [pair.collider1, pair.collider2]
                .iter()
                .any(|&o| s.w.colliders[o].parent() == Some(b))
        });
        assert!(
            paired,
            "the skin pairs the finger with the box 1.2 cm below it"
        );
        s.wake_near_gripper();
        assert!(s.w.bodies[b].is_sleeping(), "out of reach: still asleep");
        let next = at(0.001);
        s.w.bodies[s.palm].set_next_kinematic_position(next);
        s.wake_near_gripper();
        assert!(
            !s.w.bodies[b].is_sleeping(),
            "the finger comes within reach: woken"
        );
        // A millimetre above the box, the finger keeps it awake step after step.
        for _ in 0..steps {
            s.w.bodies[s.palm].set_next_kinematic_position(next);
            s.wake_near_gripper();
            s.w.step();
            assert!(
                !s.w.bodies[b].is_sleeping(),
                "a body by the finger never sleeps"
            );
        }
    }

    /// A body at rest sleeps once it has been still for `sleep_time` (shorter than the
    /// settle), so a bystander costs nothing from the approach on, and a sleeping body is
    /// awake when the gripper reaches it: the target, asleep during the approach (the fingers
    /// start 5 cm back), is gripped and lifted. With a `sleep_time` longer than the trial
    /// nothing sleeps, and both give the same outcome.
    #[test]
    fn a_resting_object_sleeps_until_the_gripper_touches_it() {
        #[derive(Default)]
        struct Sleep {
            /// (phase, target asleep, bystander asleep) at each step.
            steps: Vec<(Phase, bool, bool)>,
            bystander: Option<RigidBodyHandle>,
        }
        impl Observer for Sleep {
            fn step(&mut self, w: &PhysicsWorld, phase: Phase, t: RigidBodyHandle, _: f32) {
                let other = *self.bystander.get_or_insert_with(|| {
                    w.bodies
                        .iter()
                        .find(|(_, b)| b.is_dynamic() && b.translation().x > 0.1)
                        .expect("the bystander is dynamic")
                        .0
                });
                self.steps.push((
                    phase,
                    w.bodies[t].is_sleeping(),
                    w.bodies[other].is_sleeping(),
                ));
            }
        }
        let at = |x: f32| Vec3::new(x, 0.0, 0.025);
        let scene = TrialScene {
            bodies: vec![
                block(1, [0.025; 3], 0.1, 1.0, at(0.0)),
                block(2, [0.025; 3], 0.1, 1.0, at(0.15)),
            ],
            support: SceneSupport::default(),
        };
        let trial = |sleep_time: f64| {
            let p = SimulateParams {
                sleep_time,
                influence_margin: 0.0,
                ..SimulateParams::default()
            };
            let mut o = Sleep::default();
            let r = run(
                &scene,
                1,
                &fetch(),
                &from_above(0.05, 0.03),
                Procedure::Tug,
                &p,
                &mut o,
            )
            .unwrap();
            (r, o.steps)
        };
        let p = SimulateParams::default();
        assert!(p.sleep_time > 0.0 && p.sleep_time <= p.settle_time);
        let (r, steps) = trial(p.sleep_time);
        assert_eq!(r.outcome, Outcome::Success, "{r:?}");
        let asleep_from = steps
            .iter()
            .position(|s| s.2)
            .expect("the bystander sleeps");
        let settle = (p.settle_time / p.dt).ceil() as usize;
        assert!(asleep_from <= settle + 1, "asleep from step {asleep_from}");
        assert!(steps[asleep_from..].iter().all(|s| s.2), "it stays asleep");
        assert!(
            steps.iter().any(|s| s.0 == Phase::Approach && s.1),
            "the target sleeps before the fingers reach it"
        );
        assert!(
            steps.iter().filter(|s| s.0 == Phase::Lift).all(|s| !s.1),
            "the gripped target is awake"
        );
        let (awake, steps) = trial(10.0);
        assert!(steps.iter().all(|s| !s.1 && !s.2), "nothing sleeps in 10 s");
        assert_eq!(awake.outcome, r.outcome, "{awake:?}");
        assert!((awake.height_change - r.height_change).abs() < 0.005);
    }

    /// The influence region on a row of touching boxes running away from the target along
    /// the closing axis: the target and its neighbour are dynamic, the row is dynamic from the
    /// target up to some box and fixed beyond it, a box far off on its own is fixed, and a
    /// wider margin reaches farther along the row.
    #[test]
    fn only_the_objects_a_trial_can_reach_are_dynamic() {
        let p = SimulateParams::default();
        assert!(p.influence_margin > 0.0);
        let at = |x: f32, y: f32| Vec3::new(x, y, 0.025);
        let mut bodies = vec![block(1, [0.025; 3], 0.1, 1.0, at(0.0, 0.0))];
        for k in 2..=11u32 {
            bodies.push(block(
                k,
                [0.025; 3],
                0.1,
                1.0,
                at(0.05 * (k - 1) as f32, 0.0),
            ));
        }
        bodies.push(block(20, [0.025; 3], 0.1, 1.0, at(-0.4, 0.3)));
        let s = TrialScene {
            bodies,
            support: SceneSupport::default(),
        };
        let pose = from_above(0.05, 0.03);
        let start = Pose::from_parts(
            pose.translation + pose.rotation * Vec3::Z * p.pregrasp_offset as f32,
            pose.rotation,
        );
        let reach = |margin: f64| {
            let q = SimulateParams {
                influence_margin: margin,
                ..p.clone()
            };
            reachable(&s, &s.bodies[0], &fetch(), &pose, &start, &q)
        };
        let r = reach(p.influence_margin);
        assert!(r.contains(&1) && r.contains(&2), "{r:?}");
        assert!(!r.contains(&20) && !r.contains(&11), "{r:?}");
        assert!(
            (3..=11).all(|k| !r.contains(&k) || r.contains(&(k - 1))),
            "{r:?}"
        );
        let wide = reach(0.2);
        assert!(
            wide.is_superset(&r) && wide.len() > r.len(),
            "{r:?} {wide:?}"
        );
    }

    fn gripper_rotation_z() -> rapier3d::glamx::Quat {
        crate::common::gripper_frame::gripper_rotation(Vec3::Z, 0.0)
    }

    #[test]
    fn a_missing_target_is_none() {
        let (s, pose) = stack();
        assert!(
            run(
                &s,
                9,
                &fetch(),
                &pose,
                Procedure::Tug,
                &SimulateParams::default(),
                &mut NoObserver
            )
            .is_none()
        );
    }
}
