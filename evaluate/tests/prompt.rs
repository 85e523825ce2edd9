//! A box prompt over one object: the box selects that object's points through the view's
//! intrinsics and pose, and the policy returns grasps on those points only.

use graspforge_evaluate::GripperBoxes;
use graspforge_evaluate::cloud::PointCloud;
use graspforge_evaluate::infer::{Crop, InferOptions, Policy, select_in_box};
use graspforge_stages::common::camera::Camera;
use graspforge_train::{ExampleOptions, NetConfig, SimGraspNet, Trained};
use parry3d::math::Vector as Vec3;

/// The top faces of two boxes (instances 1 and 2, 4 cm apart in x) on a table (instance 0),
/// as a camera above sees them, normals up.
fn scene() -> PointCloud {
    let mut c = PointCloud {
        instances: Some(Vec::new()),
        ..Default::default()
    };
    let mut add = |x: f32, y: f32, z: f32, id: u32| {
        c.points.extend([x, y, z]);
        c.normals.extend([0.0, 0.0, 1.0]);
        c.instances.as_mut().unwrap().push(id);
    };
    for i in 0..60 {
        for j in 0..60 {
            let (x, y) = (-0.15 + 0.005 * i as f32, -0.15 + 0.005 * j as f32);
            let id = if (-0.09..=-0.03).contains(&x) && y.abs() <= 0.03 {
                1
            } else if (0.03..=0.09).contains(&x) && y.abs() <= 0.03 {
                2
            } else {
                0
            };
            add(x, y, if id == 0 { 0.0 } else { 0.05 }, id);
        }
    }
    c
}

fn camera() -> Camera {
    Camera::look_at(
        Vec3::new(0.0, 0.0, 1.0),
        Vec3::ZERO,
        (320, 240, 400.0, 400.0, 160.0, 120.0),
    )
}

/// The pixel of a world point, written out here (not with the code under test).
fn pixel(cam: &Camera, p: [f32; 3]) -> (f32, f32) {
    let l = cam.rotation.inverse() * (Vec3::from(p) - cam.position);
    (cam.fx * l.x / l.z + cam.cx, cam.fy * l.y / l.z + cam.cy)
}

#[test]
fn a_box_over_one_object_selects_it_and_grasps_land_only_on_it() {
    let cloud = scene();
    let cam = camera();
    let ids = cloud.instances.clone().unwrap();
    // The box of object 1 in the image, from its points' pixels.
    let (mut lo, mut hi) = ((f32::MAX, f32::MAX), (f32::MIN, f32::MIN));
    for i in (0..cloud.len()).filter(|&i| ids[i] == 1) {
        let (u, v) = pixel(&cam, cloud.point(i));
        lo = (lo.0.min(u), lo.1.min(v));
        hi = (hi.0.max(u), hi.1.max(v));
    }
    let sel = select_in_box(&cam, &cloud, [lo.0, lo.1, hi.0, hi.1], 4.0, 0.01);
    let picked: Vec<usize> = (0..cloud.len()).filter(|&i| sel[i]).collect();
    assert!(picked.len() > 100, "{}", picked.len());
    assert!(
        picked.iter().all(|&i| ids[i] == 1),
        "the box selected points of other instances"
    );
    assert_eq!(
        picked.len(),
        (0..cloud.len()).filter(|&i| ids[i] == 1).count(),
        "every point of object 1 is selected"
    );

    // An untrained tiny network: which grasps it prefers does not matter here, only where
    // they may be. Collisions and scores are not filtered, so some grasps come back.
    let cfg = NetConfig::tiny();
    let dev = burn::prelude::Device::flex();
    let policy = Policy {
        model: Trained {
            net: SimGraspNet::new(&cfg, 3, &dev),
            cfg,
            examples: ExampleOptions::default(),
        },
        boxes: GripperBoxes::from_gripper(
            &graspforge_datasets::gripper::Gripper::load("fetch").unwrap(),
        )
        .unwrap(),
        opts: InferOptions {
            crop: Crop::None,
            collision_tolerance: usize::MAX,
            min_score: 0.0,
            ..Default::default()
        },
    };
    let all = policy.grasps(&cloud, None, 1);
    assert!(
        all.iter().any(|g| ids[g.point as usize] != 1),
        "without a prompt grasps land elsewhere too"
    );
    let on = policy.grasps(&cloud, Some(&sel), 1);
    assert!(!on.is_empty());
    assert!(
        on.iter().all(|g| ids[g.point as usize] == 1),
        "a grasp off the prompted object"
    );
}
