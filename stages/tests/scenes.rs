//! `scenes` sanity on real drops: no two kept objects interpenetrate (measured with parry3d on
//! the render meshes), every kept object rests on the table, and poses are bit-identical across
//! runs and thread counts.

use std::collections::BTreeMap;

use graspforge_pipeline::{Engine, Recipe, RecipeFile, RunOptions, Store};
use graspforge_stages::clouds::{SceneClouds, Which};
use graspforge_stages::columns::Rows;
use parry3d::math::{Pose, Vector as Vec3};
use parry3d::query::PointQuery;
use parry3d::shape::{TriMesh, TriMeshFlags};
use rapier3d::glamx::Quat;

/// Largest allowed depth of one render mesh's vertex inside another's, and below the table.
/// Measured on this recipe (seed 3, 6 scenes): 2.3 mm between objects and 0.6 mm into the
/// table with the default 8 solver iterations at dt 0.01 (6.1 mm and 2.2 mm with 4 iterations;
/// 0.6 mm with dt 0.005). Vertex depth misses edge-edge overlap, so this is a lower bound.
const PENETRATION_TOL: f32 = 0.003;
const TABLE_TOL: f32 = 0.002;

fn recipe(text: &str) -> Recipe {
    Recipe::resolve(
        &RecipeFile::parse(text, "test").unwrap(),
        &graspforge_stages::registry(),
    )
    .unwrap()
}

const RECIPE: &str = "seed = 3\n[stages.objects]\nbuiltin_count = 24\n[stages.scenes]\ncount = 6\n";

struct Placed {
    object: String,
    mesh: TriMesh,
    pose: Pose,
}

fn placed(engine: &Engine, r: &Recipe) -> BTreeMap<String, Vec<Placed>> {
    let mut meshes: BTreeMap<String, (Vec<Vec3>, Vec<[u32; 3]>)> = BTreeMap::new();
    for b in engine.read_table(r, "objects", "object_meshes").unwrap() {
        let rows = Rows::new("object_meshes", &b);
        for i in 0..rows.len() {
            let v = rows.f32_list("vertices", i).unwrap();
            let t = rows.u32_list("triangles", i).unwrap();
            meshes.insert(
                rows.str("object_id", i).unwrap(),
                (
                    v.chunks_exact(3)
                        .map(|c| Vec3::new(c[0], c[1], c[2]))
                        .collect(),
                    t.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect(),
                ),
            );
        }
    }
    let mut out: BTreeMap<String, Vec<Placed>> = BTreeMap::new();
    for b in engine.read_table(r, "scenes", "scene_objects").unwrap() {
        let rows = Rows::new("scene_objects", &b);
        for i in 0..rows.len() {
            if rows.bool("removed", i).unwrap() {
                continue;
            }
            let p = rows.f64s("position", i).unwrap().unwrap();
            let q = rows.f64s("orientation", i).unwrap().unwrap();
            let object = rows.str("object_id", i).unwrap();
            let (v, t) = meshes[&object].clone();
            let mesh = TriMesh::with_flags(v, t, TriMeshFlags::ORIENTED).unwrap();
            let pose = Pose::from_parts(
                Vec3::new(p[0] as f32, p[1] as f32, p[2] as f32),
                Quat::from_xyzw(q[0] as f32, q[1] as f32, q[2] as f32, q[3] as f32),
            );
            out.entry(rows.str("scene_id", i).unwrap())
                .or_default()
                .push(Placed { object, mesh, pose });
        }
    }
    out
}

#[test]
fn dropped_objects_do_not_interpenetrate_and_rest_on_the_table() {
    let r = recipe(RECIPE);
    let engine = Engine::new(Store::memory(), graspforge_stages::registry());
    let rep = engine.run(&r, &RunOptions::default()).unwrap();
    assert!(!rep.failed());
    assert_eq!(rep.stages[1].built, 6);
    let scenes = placed(&engine, &r);
    assert!(
        scenes.len() >= 5,
        "at most one scene may be rejected: {:?}",
        rep.stages[1].rejects_by_reason
    );
    let (mut worst, mut lowest, mut pairs) = (0.0f32, f32::MAX, 0);
    for (scene, objs) in &scenes {
        for a in objs {
            let world: Vec<Vec3> = a.mesh.vertices().iter().map(|v| a.pose * *v).collect();
            let low = world.iter().map(|v| v.z).fold(f32::MAX, f32::min);
            lowest = lowest.min(low);
            assert!(
                low > -TABLE_TOL,
                "scene {scene}: {} sinks {low} m into the table",
                a.object
            );
            assert!(
                a.pose.translation.z > 0.0,
                "scene {scene}: {} rests below the table",
                a.object
            );
            for b in objs {
                if std::ptr::eq(a, b) {
                    continue;
                }
                pairs += 1;
                for v in &world {
                    let local = b.pose.inverse() * *v;
                    let proj = b.mesh.project_local_point(local, false);
                    if proj.is_inside {
                        let depth = (proj.point - local).length();
                        worst = worst.max(depth);
                        assert!(
                            depth < PENETRATION_TOL,
                            "scene {scene}: a vertex of {} is {depth} m inside {}",
                            a.object,
                            b.object
                        );
                    }
                }
            }
        }
    }
    assert!(
        pairs > 20,
        "too few object pairs ({pairs}) to test anything"
    );
    eprintln!(
        "deepest interpenetration {worst} m over {pairs} ordered pairs; lowest vertex {lowest} m"
    );
}

#[test]
fn same_seed_same_poses_bit_for_bit_at_any_thread_count() {
    let r = recipe(RECIPE);
    let poses = |threads| {
        let engine = Engine::new(Store::memory(), graspforge_stages::registry());
        engine
            .run(
                &r,
                &RunOptions {
                    threads,
                    ..Default::default()
                },
            )
            .unwrap();
        let mut out = Vec::new();
        for b in engine.read_table(&r, "scenes", "scene_objects").unwrap() {
            let rows = Rows::new("scene_objects", &b);
            for i in 0..rows.len() {
                let bits = |v: Option<Vec<f64>>| {
                    v.map(|v| v.iter().map(|x| x.to_bits()).collect::<Vec<u64>>())
                };
                out.push((
                    rows.str("scene_id", i).unwrap(),
                    rows.str("object_id", i).unwrap(),
                    bits(rows.f64s("position", i).unwrap()),
                    bits(rows.f64s("orientation", i).unwrap()),
                ));
            }
        }
        out
    };
    let one = poses(1);
    assert!(one.len() > 20);
    assert_eq!(one, poses(2));
    assert_eq!(one, poses(1));
    // A different seed gives different scenes.
    let other = recipe(&RECIPE.replace("seed = 3", "seed = 4"));
    let engine = Engine::new(Store::memory(), graspforge_stages::registry());
    engine.run(&other, &RunOptions::default()).unwrap();
    let b = engine
        .read_table(&other, "scenes", "scene_objects")
        .unwrap();
    let first = Rows::new("scene_objects", &b[0])
        .f64s("position", 0)
        .unwrap();
    assert_ne!(
        Some(one[0].2.clone().unwrap()),
        first.map(|v| v.iter().map(|x| x.to_bits()).collect())
    );
}

/// A failed drop is a reject with its reason, not a crash: the other scenes go on, and
/// `clouds` records the scene as rejected upstream.
#[test]
fn failed_drops_become_rejects_and_the_run_goes_on() {
    let text = "seed = 3\n[stages.objects]\nbuiltin_count = 12\n[stages.scenes]\ncount = 3\nexplode_speed = 0.5\n[stages.clouds]\nsv_views = 0\nresolution_scale = 0.05\n";
    let r = recipe(text);
    let engine = Engine::new(Store::memory(), graspforge_stages::registry());
    let rep = engine.run(&r, &RunOptions::default()).unwrap();
    assert!(!rep.failed(), "rejects are not failures");
    assert_eq!(
        rep.stages[1].rejects, 3,
        "every scene's falling objects exceed 0.5 m/s: {:?}",
        rep.stages[1]
    );
    assert_eq!(rep.stages[1].rejects_by_reason.get("exploded"), Some(&3));
    assert_eq!(
        rep.stages[2].rejects_by_reason.get("scene_rejected"),
        Some(&3)
    );
    let rejects = engine.read_table(&r, "scenes", "rejects").unwrap();
    let rows = Rows::new("rejects", &rejects[0]);
    assert!(rows.str("detail", 0).unwrap().contains("m/s"));
    assert!(
        rows.opt_str("field", 0)
            .unwrap()
            .unwrap()
            .starts_with("instance ")
    );

    // A step cap too short to settle, with bodies still moving: not_settled.
    let r = recipe(&text.replace(
        "explode_speed = 0.5",
        "settle_max_steps = 1\nmoving_speed = 0.0\ndrop_interval_steps = 1",
    ));
    let engine = Engine::new(Store::memory(), graspforge_stages::registry());
    let rep = engine.run(&r, &RunOptions::default()).unwrap();
    assert_eq!(
        rep.stages[1].rejects_by_reason.get("not_settled"),
        Some(&3),
        "{:?}",
        rep.stages[1]
    );
}

/// `centres` on real clouds: per instance min(K, points) centres, each a point of that
/// instance in the merged cloud with its normal; the first is the instance's first point.
#[test]
fn centres_are_fps_picks_of_each_instances_cloud_points() {
    let text = "seed = 3\n[stages.objects]\nbuiltin_count = 12\n[stages.scenes]\ncount = 2\n[stages.clouds]\nsv_views = 0\nresolution_scale = 0.15\n[stages.centres]\nper_object = 40\n";
    let r = recipe(text);
    let engine = Engine::new(Store::memory(), graspforge_stages::registry());
    let rep = engine.run(&r, &RunOptions::default()).unwrap();
    assert!(!rep.failed(), "{rep:?}");
    let centres = engine.read_table(&r, "centres", "centres").unwrap();
    let mut checked = 0;
    for kb in &centres {
        let scene = Rows::new("centres", kb).str("scene_id", 0).unwrap();
        let c = engine
            .with_inputs(&r, |inputs| {
                let clouds = SceneClouds::open(inputs, &scene, Which::All).unwrap();
                assert_eq!(clouds.clouds.len(), 1);
                assert_eq!(clouds.clouds[0].kind, "mv");
                clouds.points(0)
            })
            .unwrap()
            .unwrap();
        let (pts, nrm, ids) = (c.points, c.normals, c.instance_ids);
        let k = Rows::new("centres", kb);
        let mut per: BTreeMap<u32, Vec<usize>> = BTreeMap::new();
        for i in 0..k.len() {
            let inst = k.u32("instance_id", i).unwrap();
            let g = k.u32("point_index", i).unwrap() as usize;
            assert_eq!(ids[g], inst, "a centre of instance {inst} is not its point");
            let pos = k.f64s("position", i).unwrap().unwrap();
            let n = k.f64s("normal", i).unwrap().unwrap();
            for a in 0..3 {
                assert_eq!(pos[a], pts[3 * g + a] as f64);
                assert_eq!(n[a], nrm[3 * g + a] as f64);
            }
            assert!((n.iter().map(|v| v * v).sum::<f64>().sqrt() - 1.0).abs() < 1e-4);
            per.entry(inst).or_default().push(g);
        }
        for (inst, picks) in &per {
            let members: Vec<usize> = (0..ids.len()).filter(|&i| ids[i] == *inst).collect();
            assert_eq!(picks.len(), members.len().min(40));
            assert_eq!(
                picks[0], members[0],
                "FPS starts at the instance's first point"
            );
            checked += 1;
        }
    }
    assert!(checked >= 5, "only {checked} instances checked");
}

/// `candidates` on real scenes: every centre either fails the line of sight (a reject naming
/// it) or gets exactly 3 × 12 × 7 candidates whose pose follows the reference construction.
#[test]
fn candidates_cover_every_clear_centre_with_the_released_grid() {
    use graspforge_schemas::lattice;
    let text = "seed = 3\n[stages.objects]\nbuiltin_count = 12\n[stages.scenes]\ncount = 2\n[stages.clouds]\nsv_views = 0\nresolution_scale = 0.15\n[stages.centres]\nper_object = 8\n[stages.candidates]\n";
    let r = recipe(text);
    let engine = Engine::new(Store::memory(), graspforge_stages::registry());
    let rep = engine.run(&r, &RunOptions::default()).unwrap();
    assert!(!rep.failed(), "{rep:?}");
    type Centre = ([f64; 3], [f64; 3]);
    let mut centres: BTreeMap<(String, u32, u32), Centre> = BTreeMap::new();
    for b in engine.read_table(&r, "centres", "centres").unwrap() {
        let k = Rows::new("centres", &b);
        for i in 0..k.len() {
            let p = k.f64s("position", i).unwrap().unwrap();
            let n = k.f64s("normal", i).unwrap().unwrap();
            centres.insert(
                (
                    k.str("scene_id", i).unwrap(),
                    k.u32("instance_id", i).unwrap(),
                    k.u32("centre_id", i).unwrap(),
                ),
                ([p[0], p[1], p[2]], [n[0], n[1], n[2]]),
            );
        }
    }
    let mut dropped = std::collections::BTreeSet::new();
    for b in engine.read_table(&r, "candidates", "rejects").unwrap() {
        let k = Rows::new("rejects", &b);
        for i in 0..k.len() {
            assert_eq!(k.str("reason", i).unwrap(), "line_of_sight");
            let item = k.str("item", i).unwrap();
            let (inst, cid) = item.split_once('/').unwrap();
            dropped.insert((
                k.str("shard_id", i).unwrap(),
                inst.parse::<u32>().unwrap(),
                cid.parse::<u32>().unwrap(),
            ));
        }
    }
    let mut per: BTreeMap<(String, u32, u32), usize> = BTreeMap::new();
    for b in engine.read_table(&r, "candidates", "candidates").unwrap() {
        let c = Rows::new("candidates", &b);
        let col = |name: &str| b.column_by_name(name).unwrap().clone();
        let (dir, ang, dep) = (
            col("direction_index"),
            col("angle_index"),
            col("depth_index"),
        );
        use arrow_array::cast::AsArray;
        use arrow_array::types::{Float32Type, UInt8Type, UInt16Type};
        let (dir, ang, dep) = (
            dir.as_primitive::<UInt8Type>(),
            ang.as_primitive::<UInt8Type>(),
            dep.as_primitive::<UInt8Type>(),
        );
        let class = b
            .column_by_name("approach_class")
            .unwrap()
            .as_primitive::<UInt16Type>()
            .clone();
        let f3 = |name: &str, i: usize| {
            let a = b
                .column_by_name(name)
                .unwrap()
                .as_fixed_size_list()
                .value(i);
            a.as_primitive::<Float32Type>().values().to_vec()
        };
        for i in 0..c.len() {
            let key = (
                c.str("scene_id", i).unwrap(),
                c.u32("instance_id", i).unwrap(),
                c.u32("centre_id", i).unwrap(),
            );
            let (p, n) = centres[&key];
            *per.entry(key).or_default() += 1;
            assert!(dir.value(i) < 3 && ang.value(i) < 12 && dep.value(i) < 7);
            let v = f3("approach", i);
            let cosang = v[0] as f64 * n[0] + v[1] as f64 * n[1] + v[2] as f64 * n[2];
            assert!(
                cosang >= (8.0f64).to_radians().cos() - 1e-5,
                "approach outside the 8° cone"
            );
            assert_eq!(
                class.value(i) as usize,
                lattice::nearest([v[0] as f64, v[1] as f64, v[2] as f64], lattice::CLASSES)
            );
            let pos = f3("position", i);
            let d = 0.01 * (dep.value(i) as f64 + 1.0);
            for a in 0..3 {
                assert!(
                    (pos[a] as f64 - (p[a] - d * v[a] as f64)).abs() < 1e-5,
                    "origin must be centre − D·V"
                );
            }
        }
    }
    assert!(
        !per.is_empty() && !dropped.is_empty(),
        "need both kept and dropped centres: {} / {}",
        per.len(),
        dropped.len()
    );
    for key in centres.keys() {
        match (per.get(key), dropped.contains(key)) {
            (Some(&n), false) => assert_eq!(n, 3 * 12 * 7),
            (None, true) => {}
            other => panic!("centre {key:?}: {other:?}"),
        }
    }
}
