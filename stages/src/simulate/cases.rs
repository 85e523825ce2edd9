//! The known-answer trials: each scene, grasp and the outcome physics must give. The unit
//! tests assert them at the default parameters; `examples/physics_settings.rs` runs them over
//! a grid of time steps and solver iterations to show which settings keep them right.

use std::sync::Arc;

use graspforge_datasets::gripper::Gripper;
use parry3d::math::{Pose, Vector as Vec3};
use rapier3d::glamx::Mat3;
use rapier3d::prelude::SharedShape;

use super::SimulateParams;
use super::trial::*;
use crate::common::gripper_frame::gripper_rotation;
use crate::common::inputs::SceneSupport;

pub struct Case {
    pub name: &'static str,
    pub scene: TrialScene,
    pub pose: Pose,
    pub procedure: Procedure,
    /// Friction override for this case (negative = the objects' own).
    pub object_friction: f64,
    /// What the label must be.
    pub expect: &'static str,
    pub holds: fn(&TrialResult) -> bool,
}

pub fn block(instance: u32, half: [f32; 3], mass: f32, friction: f32, at: Vec3) -> Arc<TrialBody> {
    let [a, b, c] = half.map(|h| 2.0 * h);
    let inertia = Mat3::from_diagonal(Vec3::new(
        mass / 12.0 * (b * b + c * c),
        mass / 12.0 * (a * a + c * c),
        mass / 12.0 * (a * a + b * b),
    ));
    Arc::new(TrialBody {
        instance,
        shapes: vec![SharedShape::cuboid(half[0], half[1], half[2])],
        mass,
        inertia,
        friction,
        pose: Pose::from_translation(at),
    })
}

pub fn fetch() -> GripperModel {
    GripperModel::from_gripper(&Gripper::load("fetch").expect("built in"))
        .expect("fetch has dynamics")
}

/// From above: fingertips `depth` below the top face at height `top`, closing along x.
pub fn from_above(top: f32, depth: f32) -> Pose {
    Pose::from_parts(
        Vec3::new(0.0, 0.0, top - depth),
        gripper_rotation(Vec3::Z, 0.0),
    )
}

fn cube(mass: f32) -> TrialScene {
    sized_cube(0.025, mass)
}

fn sized_cube(half: f32, mass: f32) -> TrialScene {
    TrialScene {
        bodies: vec![block(1, [half; 3], mass, 1.0, Vec3::new(0.0, 0.0, half))],
        support: SceneSupport::default(),
    }
}

/// A convex part through `pts` (object frame, centre of mass at the origin) resting at `at`.
fn hull(pts: &[Vec3], mass: f32, inertia: Vec3, friction: f32, at: Vec3) -> TrialScene {
    TrialScene {
        bodies: vec![Arc::new(TrialBody {
            instance: 1,
            shapes: vec![SharedShape::convex_hull(pts).expect("a convex hull")],
            mass,
            inertia: Mat3::from_diagonal(inertia),
            friction,
            pose: Pose::from_translation(at),
        })],
        support: SceneSupport::default(),
    }
}

/// A faceted sphere of radius `r` (16 × 8 latitude-longitude points) on the table.
fn sphere(r: f32, mass: f32, friction: f32) -> TrialScene {
    let mut pts = vec![Vec3::new(0.0, 0.0, r), Vec3::new(0.0, 0.0, -r)];
    for i in 1..8 {
        let th = i as f32 * std::f32::consts::PI / 8.0;
        for j in 0..16 {
            let ph = j as f32 * std::f32::consts::TAU / 16.0;
            pts.push(Vec3::new(th.sin() * ph.cos(), th.sin() * ph.sin(), th.cos()) * r);
        }
    }
    let i = 0.4 * mass * r * r;
    hull(&pts, mass, Vec3::splat(i), friction, Vec3::new(0.0, 0.0, r))
}

/// An upright cone (base radius `r`, height `h`, 24 sides) on the table; its half-angle is
/// atan(r / h).
fn cone(r: f32, h: f32, mass: f32, friction: f32) -> TrialScene {
    // The centre of mass is h/4 above the base.
    let mut pts = vec![Vec3::new(0.0, 0.0, 0.75 * h)];
    for j in 0..24 {
        let ph = j as f32 * std::f32::consts::TAU / 24.0;
        pts.push(Vec3::new(r * ph.cos(), r * ph.sin(), -0.25 * h));
    }
    let side = mass * (3.0 * r * r / 20.0 + 3.0 * h * h / 80.0);
    let axial = 0.3 * mass * r * r;
    hull(
        &pts,
        mass,
        Vec3::new(side, side, axial),
        friction,
        Vec3::new(0.0, 0.0, 0.25 * h),
    )
}

/// An upright square pyramid (base half-width `a`, height `h`) on the table, its faces
/// towards ±x and ±y; a face is atan(a / h) from vertical.
fn square_pyramid(a: f32, h: f32, mass: f32, friction: f32) -> TrialScene {
    // The centre of mass is h/4 above the base.
    let mut pts = vec![Vec3::new(0.0, 0.0, 0.75 * h)];
    for (x, y) in [(1.0, 1.0), (-1.0, 1.0), (-1.0, -1.0), (1.0, -1.0)] {
        pts.push(Vec3::new(a * x, a * y, -0.25 * h));
    }
    let s2 = 4.0 * a * a;
    let side = mass * (s2 / 20.0 + 3.0 * h * h / 80.0);
    hull(
        &pts,
        mass,
        Vec3::new(side, side, mass * s2 / 10.0),
        friction,
        Vec3::new(0.0, 0.0, 0.25 * h),
    )
}

/// A 6 cm × 10 cm tall 32-sided prism (a convex part, as `objects` gives) of 2 kg.
pub fn cylinder() -> TrialScene {
    let pts: Vec<Vec3> = (0..64)
        .map(|i| {
            let a = (i / 2) as f32 * std::f32::consts::TAU / 32.0;
            let z = if i % 2 == 0 { -0.05 } else { 0.05 };
            Vec3::new(0.03 * a.cos(), 0.03 * a.sin(), z)
        })
        .collect();
    let (m, r, h) = (2.0f32, 0.03f32, 0.1f32);
    let side = m * (3.0 * r * r + h * h) / 12.0;
    TrialScene {
        bodies: vec![Arc::new(TrialBody {
            instance: 1,
            shapes: vec![SharedShape::convex_hull(&pts).expect("a prism")],
            mass: m,
            inertia: Mat3::from_diagonal(Vec3::new(side, side, m * r * r / 2.0)),
            friction: 1.0,
            pose: Pose::from_translation(Vec3::new(0.0, 0.0, 0.05)),
        })],
        support: SceneSupport::default(),
    }
}

/// The bottom of a two-object stack, grasped from the side.
pub fn stack() -> (TrialScene, Pose) {
    let s = TrialScene {
        bodies: vec![
            block(1, [0.03, 0.03, 0.05], 0.2, 0.8, Vec3::new(0.0, 0.0, 0.05)),
            block(2, [0.025; 3], 0.1, 0.8, Vec3::new(0.0, 0.0, 0.125)),
        ],
        support: SceneSupport::default(),
    };
    // Approach along −y (V = +y, the +y face's outward normal), fingers closing along
    // world x (in-plane angle π/2), fingertips 3 cm past the face.
    let v = Vec3::Y;
    let pose = Pose::from_parts(
        Vec3::new(0.0, 0.03, 0.05) - v * 0.03,
        gripper_rotation(v, std::f32::consts::FRAC_PI_2),
    );
    (s, pose)
}

pub fn all() -> Vec<Case> {
    let g = fetch();
    // Two fingers at friction 1.0 hold at most 2·μ·F against gravity.
    let holdable = 2.0 * 1.0 * g.finger_force / 9.81;
    let success = |r: &TrialResult| r.outcome == Outcome::Success;
    let mut v = Vec::new();
    for procedure in [Procedure::Tug, Procedure::Released] {
        v.push(Case {
            name: "5 cm box, friction 1.0, centrally from above",
            scene: cube(0.1),
            pose: from_above(0.05, 0.03),
            procedure,
            object_friction: -1.0,
            expect: "success",
            holds: success,
        });
        v.push(Case {
            name: "closing 3 cm above the box",
            scene: cube(0.1),
            pose: from_above(0.05, -0.03),
            procedure,
            object_friction: -1.0,
            expect: "empty",
            holds: |r| r.outcome == Outcome::Empty,
        });
        v.push(Case {
            name: "a box wider than the opening, forced into simulation",
            scene: TrialScene {
                bodies: vec![block(
                    1,
                    [0.05, 0.025, 0.025],
                    0.1,
                    1.0,
                    Vec3::new(0.0, 0.0, 0.025),
                )],
                support: SceneSupport::default(),
            },
            pose: from_above(0.05, 0.03),
            procedure,
            object_friction: -1.0,
            expect: "not success",
            holds: |r| r.score() == Some(0),
        });
    }
    v.push(Case {
        name: "the box at 20x the mass the grip can hold",
        scene: cube(20.0 * holdable),
        pose: from_above(0.05, 0.03),
        procedure: Procedure::Tug,
        object_friction: -1.0,
        expect: "slipped or dropped",
        holds: |r| matches!(r.outcome, Outcome::Slipped | Outcome::Dropped),
    });
    v.push(Case {
        name: "a 2 kg cylinder at friction 0.05",
        scene: cylinder(),
        pose: from_above(0.10, 0.04),
        procedure: Procedure::Tug,
        object_friction: 0.05,
        expect: "slipped",
        holds: |r| r.outcome == Outcome::Slipped,
    });
    v.push(Case {
        name: "the same cylinder at friction 1.0",
        scene: cylinder(),
        pose: from_above(0.10, 0.04),
        procedure: Procedure::Tug,
        object_friction: 1.0,
        expect: "success",
        holds: success,
    });
    // The masses the data has: at the released density (50 kg/m³) most objects weigh a
    // few grams, where a solver that has not converged ejects them from a grip that holds.
    for procedure in [Procedure::Tug, Procedure::Released] {
        v.push(Case {
            name: "a 1 g cube (2.7 cm), centrally from above",
            scene: sized_cube(0.0135, 0.001),
            pose: from_above(0.027, 0.015),
            procedure,
            object_friction: -1.0,
            expect: "success",
            holds: success,
        });
        v.push(Case {
            name: "a 6 g cube (4.9 cm), centrally from above",
            scene: sized_cube(0.0245, 0.006),
            pose: from_above(0.049, 0.03),
            procedure,
            object_friction: -1.0,
            expect: "success",
            holds: success,
        });
        v.push(Case {
            name: "a 1.3 g sphere (r 1.8 cm) across its equator",
            scene: sphere(0.018, 0.0013, 0.5),
            pose: from_above(0.036, 0.028),
            procedure,
            object_friction: -1.0,
            expect: "success",
            holds: success,
        });
        // The finger faces meet the cone along their bottom edges, at a point each: the
        // pinch axis must pass above the centre of mass (h/4) for the cone to hang from it,
        // so the fingertips sit at half height. The friction angle decides a vertical lift
        // (`released`) only: two point contacts leave the cone free to swing about the pinch
        // axis, and `tug`'s lateral pulls swing it by up to 63°, so its `tug` label flips
        // with the integrator: with nothing asleep it is dropped at the defaults and at a
        // quarter of the step, and held at half the step, at 16 iterations and at the fine
        // reference (docs/reference.md, "Known answers"). The square pyramid below meets each
        // finger along a line, which holds the swing (it turns 2–12°), and is the `tug` case
        // of a light wedge.
        if procedure == Procedure::Released {
            v.push(Case {
                name: "a 2 g cone (half-angle 18°, below the friction angle 39°) pinched above its centre of mass",
                scene: cone(0.02, 0.06, 0.002, 0.8),
                pose: from_above(0.06, 0.03),
                procedure,
                object_friction: -1.0,
                expect: "success",
                holds: success,
            });
        }
        v.push(Case {
            name: "a 2 g square pyramid (faces 18° from vertical, below the friction angle 39°) pinched on two faces above its centre of mass",
            scene: square_pyramid(0.0195, 0.06, 0.002, 0.8),
            pose: from_above(0.06, 0.03),
            procedure,
            object_friction: -1.0,
            expect: "success",
            holds: success,
        });
    }
    let (scene, pose) = stack();
    v.push(Case {
        name: "bottom of a stack, from the side",
        scene,
        pose,
        procedure: Procedure::Tug,
        object_friction: -1.0,
        expect: "the upper object moves",
        holds: |r| r.max_other_displacement > 0.01,
    });
    v
}

/// Run a case under `p` (with the case's friction override).
pub fn run_case(c: &Case, p: &SimulateParams) -> TrialResult {
    let p = SimulateParams {
        object_friction: c.object_friction,
        ..p.clone()
    };
    run(
        &c.scene,
        1,
        &fetch(),
        &c.pose,
        c.procedure,
        &p,
        &mut NoObserver,
    )
    .expect("the target is in the scene")
}
