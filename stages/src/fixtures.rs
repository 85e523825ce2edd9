//! The benchmarks' inputs, built once here so the criterion benches and the side-by-side peer
//! benchmark (`examples/peer_bench.rs`, `bench/peers/`) measure exactly the same work: a
//! 10k-triangle torus seen at 640×480, a dropped 15-object clutter scene seen by the released
//! top camera, 1,000 gripper poses around the torus, 100k points for FPS, and one top-down
//! grasp per clutter object.

use std::sync::Arc;

use graspforge_datasets::builtin;
use graspforge_datasets::gripper::Gripper;
use graspforge_datasets::mesh::RawMesh;
use graspforge_datasets::process::{Material, ProcessOptions, process};
use parry3d::math::{Pose, Vector as Vec3};
use parry3d::shape::TriMesh;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::common::bodies::Body;
use crate::common::camera::Camera;
use crate::common::geometry::{Instance, SceneGeometry};
use crate::common::gripper_frame::gripper_rotation;
use crate::scenes::{ScenesParams, assemble};
use crate::simulate::trial::TrialScene;

/// The 10k-triangle torus (R 0.06, r 0.02).
pub fn torus_mesh() -> RawMesh {
    builtin::torus(0.06, 0.02, 100, 50)
}

/// The torus with a 5 × 20 mm patch of its underside missing: a mesh that is not closed, whose
/// containment comes from a voxel fill.
pub fn holed_torus_mesh() -> RawMesh {
    let closed = torus_mesh();
    let mut open = closed.clone();
    open.triangles.retain(|t| {
        !t.iter().all(|&i| {
            let v = closed.vertices[i as usize];
            v[2] < -0.0195 && v[0] > 0.05 && v[1].abs() < 0.01
        })
    });
    open
}

/// A built-in mesh as parry3d's (`inputs::trimesh`, with the pseudo-normals containment needs).
pub fn parry_mesh(m: &RawMesh) -> TriMesh {
    crate::inputs::trimesh(m).expect("a valid built-in mesh")
}

/// The torus 3 cm above the table and a 640×480 camera close over it, so most rays hit the
/// mesh (the rest its hole and the table).
pub fn torus_view() -> (SceneGeometry, Camera) {
    let scene = SceneGeometry {
        instances: vec![Instance::new(
            1,
            Arc::new(parry_mesh(&torus_mesh())),
            Pose::from_translation(Vec3::new(0.0, 0.0, 0.03)),
        )],
        table_half: 0.6,
    };
    let cam = Camera::look_at(
        Vec3::new(0.0, 0.02, 0.13),
        Vec3::new(0.0, 0.0, 0.03),
        (640, 480, 500.0, 500.0, 320.0, 240.0),
    );
    (scene, cam)
}

/// A built-in object, processed as `objects` would (density 50 kg/m³, friction 0.5).
pub struct FixtureObject {
    pub kind: String,
    /// The processed mesh, about its centre of mass (the frame of a placed pose).
    pub vertices: Vec<[f32; 3]>,
    pub triangles: Vec<[u32; 3]>,
    pub body: Arc<Body>,
}

impl FixtureObject {
    pub fn trimesh(&self) -> TriMesh {
        TriMesh::new(
            self.vertices.iter().map(|v| Vec3::from(*v)).collect(),
            self.triangles.clone(),
        )
        .expect("a processed mesh")
    }
}

/// `n` built-in objects cycling through the kinds.
pub fn objects(n: usize) -> Vec<FixtureObject> {
    (0..n)
        .map(|i| {
            let kind = builtin::KINDS[i % builtin::KINDS.len()];
            let spec = builtin::draw(kind, 100 + i as u64).expect("a built-in kind");
            let mesh = builtin::mesh(&spec);
            let p = process(
                kind,
                &mesh,
                Material {
                    scale: 1.0,
                    density: 50.0,
                },
                &ProcessOptions::default(),
            )
            .expect("built-in meshes process");
            let hulls = p
                .hulls
                .iter()
                .map(|h| {
                    h.vertices
                        .iter()
                        .map(|v| Vec3::new(v[0], v[1], v[2]))
                        .collect()
                })
                .collect();
            FixtureObject {
                kind: kind.to_string(),
                vertices: p.vertices.clone(),
                triangles: p.triangles.clone(),
                body: Arc::new(Body {
                    mass: p.mass,
                    inertia: p.inertia,
                    friction: 0.5,
                    hulls,
                }),
            }
        })
        .collect()
}

/// The objects as `assemble` takes them.
pub fn assembly_input(objs: &[FixtureObject]) -> Vec<(String, Option<Arc<Body>>)> {
    objs.iter()
        .map(|o| (o.kind.clone(), Some(o.body.clone())))
        .collect()
}

/// The 15-object clutter scene: the objects dropped and settled (seed 2), those kept, each
/// with its instance id (index + 1) and pose.
pub struct Clutter {
    pub objects: Vec<FixtureObject>,
    /// (instance id, index into `objects`, pose) of each object left on the table.
    pub placed: Vec<(u32, usize, Pose)>,
}

pub fn clutter() -> Clutter {
    let objects = objects(15);
    let a = assemble(&ScenesParams::default(), 2, &assembly_input(&objects))
        .expect("the fixture scene settles");
    let placed = a
        .poses
        .iter()
        .enumerate()
        .filter_map(|(i, pose)| {
            let ((t, q), None) = (pose.as_ref()?, a.removed[i]) else {
                return None;
            };
            let pose = Pose::from_parts(
                Vec3::new(t[0] as f32, t[1] as f32, t[2] as f32),
                rapier3d::glamx::Quat::from_xyzw(
                    q[0] as f32,
                    q[1] as f32,
                    q[2] as f32,
                    q[3] as f32,
                ),
            );
            Some((i as u32 + 1, i, pose))
        })
        .collect();
    Clutter { objects, placed }
}

impl Clutter {
    /// The scene as the cameras see it (render meshes at their poses).
    pub fn geometry(&self) -> SceneGeometry {
        SceneGeometry {
            instances: self
                .placed
                .iter()
                .map(|(id, i, pose)| {
                    Instance::new(*id, Arc::new(self.objects[*i].trimesh()), *pose)
                })
                .collect(),
            table_half: 0.6,
        }
    }

    /// The released rig's top camera at 1280×720, as `clouds` renders view 0.
    pub fn top_camera() -> Camera {
        Camera::look_at(
            Vec3::new(0.0, 0.0, 2.2),
            Vec3::ZERO,
            (1280, 720, 1466.0, 1466.0, 640.0, 360.0),
        )
    }

    /// The scene as a trial sees it (collision hulls, masses) and a top-down grasp 3 cm
    /// below the top of each object in turn: a realistic mix of early exits and full trials.
    pub fn trials(&self) -> (TrialScene, Vec<(u32, Pose)>) {
        let mut scene = TrialScene {
            bodies: vec![],
            support: crate::inputs::SceneSupport::default(),
        };
        for (id, i, pose) in &self.placed {
            let mut tb = crate::simulate::trial_body(&self.objects[*i].body);
            tb.instance = *id;
            tb.pose = *pose;
            scene.bodies.push(Arc::new(tb));
        }
        let grasps = scene
            .bodies
            .iter()
            .map(|b| {
                let top = b
                    .shapes
                    .iter()
                    .map(|s| s.compute_aabb(&b.pose).maxs.z)
                    .fold(f32::MIN, f32::max);
                (
                    b.instance,
                    top_down(b.pose.translation.x, b.pose.translation.y, top),
                )
            })
            .collect();
        (scene, grasps)
    }
}

/// A 5 cm, 100 g cube alone on the table (friction 1), for a full trial grasped from above
/// at `top_down(0, 0, 0.05)`.
pub fn single_cube() -> TrialScene {
    let i = 1e-4 / 2.4;
    let mut cube = crate::simulate::trial_body(&Body {
        mass: 0.1,
        inertia: [i, 0.0, 0.0, 0.0, i, 0.0, 0.0, 0.0, i],
        friction: 1.0,
        hulls: vec![],
    });
    cube.instance = 1;
    cube.shapes = vec![rapier3d::prelude::SharedShape::cuboid(0.025, 0.025, 0.025)];
    cube.pose = Pose::from_translation(Vec3::new(0.0, 0.0, 0.025));
    TrialScene {
        bodies: vec![Arc::new(cube)],
        support: crate::inputs::SceneSupport::default(),
    }
}

/// A top-down grasp whose fingertips reach 3 cm below `top`.
pub fn top_down(x: f32, y: f32, top: f32) -> Pose {
    Pose::from_parts(Vec3::new(x, y, top - 0.03), gripper_rotation(Vec3::Z, 0.0))
}

/// 1,000 gripper poses around the torus: origins within its extent, approaches over the upper
/// hemisphere, any in-plane angle (a realistic mix of passes and collisions).
pub fn collision_poses() -> Vec<Pose> {
    let mut r = ChaCha8Rng::seed_from_u64(3);
    (0..1000)
        .map(|_| {
            let o = Vec3::new(
                r.random_range(-0.09..0.09),
                r.random_range(-0.09..0.09),
                r.random_range(0.0..0.06),
            );
            let v = Vec3::new(
                r.random_range(-1.0..1.0),
                r.random_range(-1.0..1.0),
                r.random_range(0.2..1.0),
            )
            .normalize();
            Pose::from_parts(
                o,
                gripper_rotation(v, r.random_range(0.0..std::f32::consts::PI)),
            )
        })
        .collect()
}

/// The torus placed for the collision benchmark, 2 cm above the table.
pub fn collision_torus_pose() -> Pose {
    Pose::from_translation(Vec3::new(0.0, 0.0, 0.02))
}

pub fn fetch() -> Gripper {
    Gripper::load("fetch").expect("the built-in Fetch gripper")
}

/// `n` points uniform in the cube [-1, 1]³, as x, y and z columns.
pub fn fps_points(n: usize) -> (Vec<f32>, Vec<f32>, Vec<f32>) {
    let mut r = ChaCha8Rng::seed_from_u64(1);
    let mut out = (
        Vec::with_capacity(n),
        Vec::with_capacity(n),
        Vec::with_capacity(n),
    );
    for _ in 0..n {
        out.0.push(r.random_range(-1.0..1.0f32));
        out.1.push(r.random_range(-1.0..1.0f32));
        out.2.push(r.random_range(-1.0..1.0f32));
    }
    out
}
