//! Every on-disk table's Arrow schema, with its version.
//!
//! A table's `version` is part of every shard key that writes it: change a column, bump the
//! version, and every shard of that table is rebuilt. Field metadata carries the unit (`unit`)
//! and a one-line description (`doc`); `docs/schemas.md` is rendered from this catalogue by
//! `graspforge schemas` and a test keeps the two equal.

use std::collections::HashMap;
use std::sync::Arc;

use arrow_schema::{DataType, Field, Schema, SchemaRef};

/// One table: its name, schema version, Arrow schema, and what a row is.
#[derive(Debug, Clone)]
pub struct TableSchema {
    pub name: &'static str,
    pub version: u32,
    pub schema: SchemaRef,
    /// What one row is, and the table's key.
    pub doc: &'static str,
}

/// A field with a unit and a description in its metadata.
fn field(name: &str, dt: DataType, nullable: bool, unit: &str, doc: &str) -> Field {
    let mut md = HashMap::new();
    if !unit.is_empty() {
        md.insert("unit".to_string(), unit.to_string());
    }
    md.insert("doc".to_string(), doc.to_string());
    Field::new(name, dt, nullable).with_metadata(md)
}

/// `List<item: T>` with a non-null item, the layout every list column here uses.
pub fn list_of(dt: DataType) -> DataType {
    DataType::List(Arc::new(Field::new("item", dt, false)))
}

/// `FixedSizeList<item: T, n>` with a non-null item (vectors, matrices).
pub fn fixed_list_of(dt: DataType, n: i32) -> DataType {
    DataType::FixedSizeList(Arc::new(Field::new("item", dt, false)), n)
}

/// Tables the engine itself writes for every stage.
pub mod engine {
    use super::*;

    pub const REJECTS: &str = "rejects";

    /// Per-item failures of a shard: the run goes on, the reason is kept.
    pub fn rejects() -> TableSchema {
        TableSchema {
            name: REJECTS,
            version: 1,
            doc: "One row per item a stage refused (a bad mesh, a failed drop...). Key: (stage, shard_id, item).",
            schema: Arc::new(Schema::new(vec![
                field(
                    "stage",
                    DataType::Utf8,
                    false,
                    "",
                    "stage that refused the item",
                ),
                field(
                    "shard_id",
                    DataType::Utf8,
                    false,
                    "",
                    "logical shard the item belongs to",
                ),
                field("item", DataType::Utf8, false, "", "id of the refused item"),
                field(
                    "file",
                    DataType::Utf8,
                    true,
                    "",
                    "input file the item came from, if any",
                ),
                field(
                    "field",
                    DataType::Utf8,
                    true,
                    "",
                    "field or element at fault (e.g. `vertex 12`), if known",
                ),
                field(
                    "reason",
                    DataType::Utf8,
                    false,
                    "",
                    "stable reason code (snake_case), one per failure kind",
                ),
                field(
                    "detail",
                    DataType::Utf8,
                    false,
                    "",
                    "human-readable explanation",
                ),
            ])),
        }
    }
}

/// Tables of the `objects` stage.
pub mod objects {
    use super::*;

    pub const OBJECTS: &str = "objects";
    pub const OBJECT_MESHES: &str = "object_meshes";
    pub const OBJECT_HULLS: &str = "object_hulls";

    pub fn objects() -> TableSchema {
        let f64v = |n| fixed_list_of(DataType::Float64, n);
        TableSchema {
            name: OBJECTS,
            version: 1,
            doc: "One row per accepted object. Key: object_id. The object frame has its origin at the centre of mass, axes as in the source file, metres.",
            schema: Arc::new(Schema::new(vec![
                field(
                    "object_id",
                    DataType::Utf8,
                    false,
                    "",
                    "stable id: the file's path in its folder without extension, or `builtin/<kind>-<n>`",
                ),
                field(
                    "name",
                    DataType::Utf8,
                    false,
                    "",
                    "display name (metadata `name`, else the id)",
                ),
                field("source", DataType::Utf8, false, "", "`folder` or `builtin`"),
                field(
                    "file",
                    DataType::Utf8,
                    true,
                    "",
                    "path of the mesh file relative to the folder (null for builtin)",
                ),
                field(
                    "kind",
                    DataType::Utf8,
                    false,
                    "",
                    "`mesh` for files; the primitive kind for builtin objects",
                ),
                field(
                    "level",
                    DataType::UInt8,
                    false,
                    "",
                    "grasp difficulty level 1 (easy) to 4 (adversarial)",
                ),
                field(
                    "units",
                    DataType::Utf8,
                    false,
                    "",
                    "length unit of the source file (m, cm, mm, in)",
                ),
                field(
                    "scale",
                    DataType::Float64,
                    false,
                    "m/unit",
                    "factor applied to source coordinates to get metres (unit × metadata scale)",
                ),
                field(
                    "mesh_blake3",
                    DataType::Utf8,
                    false,
                    "",
                    "blake3 of the source bytes (or of the generator's spec for builtin)",
                ),
                field(
                    "input_vertices",
                    DataType::UInt32,
                    false,
                    "",
                    "vertices as read",
                ),
                field(
                    "input_triangles",
                    DataType::UInt32,
                    false,
                    "",
                    "triangles as read (polygons fan-triangulated)",
                ),
                field(
                    "vertices",
                    DataType::UInt32,
                    false,
                    "",
                    "vertices after merging duplicates",
                ),
                field(
                    "triangles",
                    DataType::UInt32,
                    false,
                    "",
                    "triangles after dropping degenerate ones",
                ),
                field(
                    "merged_vertices",
                    DataType::UInt32,
                    false,
                    "",
                    "vertices removed by merging",
                ),
                field(
                    "dropped_triangles",
                    DataType::UInt32,
                    false,
                    "",
                    "degenerate or duplicate triangles removed",
                ),
                field(
                    "watertight",
                    DataType::Boolean,
                    false,
                    "",
                    "every edge shared by exactly two consistently oriented triangles",
                ),
                field(
                    "boundary_edges",
                    DataType::UInt32,
                    false,
                    "",
                    "edges used by one triangle",
                ),
                field(
                    "non_manifold_edges",
                    DataType::UInt32,
                    false,
                    "",
                    "edges used by three or more triangles, or twice in the same direction",
                ),
                field(
                    "flipped",
                    DataType::Boolean,
                    false,
                    "",
                    "triangle winding was inverted (negative signed volume) and was flipped",
                ),
                field(
                    "convex",
                    DataType::Boolean,
                    false,
                    "",
                    "mesh volume within 1% of its convex hull's",
                ),
                field(
                    "volume",
                    DataType::Float64,
                    false,
                    "m^3",
                    "enclosed volume used for mass",
                ),
                field(
                    "mass_source",
                    DataType::Utf8,
                    false,
                    "",
                    "`mesh` (watertight: exact mesh integrals) or `convex_hull` (not watertight: the hull's)",
                ),
                field(
                    "density",
                    DataType::Float64,
                    false,
                    "kg/m^3",
                    "density used for mass",
                ),
                field("mass", DataType::Float64, false, "kg", "volume × density"),
                field(
                    "friction",
                    DataType::Float64,
                    false,
                    "",
                    "Coulomb friction coefficient for physics",
                ),
                field(
                    "com_in_source",
                    f64v(3),
                    false,
                    "m",
                    "centre of mass in the (scaled) source frame: source point = object point + this",
                ),
                field(
                    "extents",
                    f64v(3),
                    false,
                    "m",
                    "axis-aligned bounding box size in the object frame",
                ),
                field(
                    "aabb_min",
                    f64v(3),
                    false,
                    "m",
                    "bounding box minimum corner in the object frame",
                ),
                field(
                    "inertia",
                    f64v(9),
                    false,
                    "kg*m^2",
                    "inertia tensor about the centre of mass, object axes, row-major 3×3",
                ),
                field(
                    "hull_count",
                    DataType::UInt32,
                    false,
                    "",
                    "convex parts in object_hulls",
                ),
                field(
                    "hull_volume",
                    DataType::Float64,
                    false,
                    "m^3",
                    "summed volume of the convex parts (≥ volume; overlap and voxel error included)",
                ),
            ])),
        }
    }

    pub fn object_meshes() -> TableSchema {
        TableSchema {
            name: OBJECT_MESHES,
            version: 1,
            doc: "One row per accepted object: the cleaned render mesh in the object frame. Key: object_id; joins objects.object_id.",
            schema: Arc::new(Schema::new(vec![
                field(
                    "object_id",
                    DataType::Utf8,
                    false,
                    "",
                    "joins objects.object_id",
                ),
                field(
                    "vertices",
                    list_of(DataType::Float32),
                    false,
                    "m",
                    "flat x,y,z triples in the object frame",
                ),
                field(
                    "triangles",
                    list_of(DataType::UInt32),
                    false,
                    "",
                    "flat vertex-index triples, counter-clockwise seen from outside",
                ),
            ])),
        }
    }

    pub fn object_hulls() -> TableSchema {
        TableSchema {
            name: OBJECT_HULLS,
            version: 1,
            doc: "One row per convex part of an object's decomposition, for physics. Key: (object_id, part).",
            schema: Arc::new(Schema::new(vec![
                field(
                    "object_id",
                    DataType::Utf8,
                    false,
                    "",
                    "joins objects.object_id",
                ),
                field("part", DataType::UInt32, false, "", "part index, 0-based"),
                field(
                    "vertices",
                    list_of(DataType::Float32),
                    false,
                    "m",
                    "flat x,y,z triples of the hull's vertices, object frame",
                ),
                field(
                    "triangles",
                    list_of(DataType::UInt32),
                    false,
                    "",
                    "flat vertex-index triples of the hull's faces",
                ),
                field(
                    "volume",
                    DataType::Float64,
                    false,
                    "m^3",
                    "volume of this part",
                ),
            ])),
        }
    }
}

/// Tables of the `scenes` stage.
pub mod scenes {
    use super::*;

    pub const SCENES: &str = "scenes";
    pub const SCENE_OBJECTS: &str = "scene_objects";

    pub fn scenes() -> TableSchema {
        TableSchema {
            name: SCENES,
            version: 1,
            doc: "One row per assembled scene. Key: scene_id. World frame: z up, the table's top at z = 0.",
            schema: Arc::new(Schema::new(vec![
                field(
                    "scene_id",
                    DataType::Utf8,
                    false,
                    "",
                    "stable id (zero-padded scene number)",
                ),
                field(
                    "seed",
                    DataType::UInt64,
                    false,
                    "",
                    "the scene's own seed, derive_seed(recipe seed, scenes, scene_id)",
                ),
                field("support", DataType::Utf8, false, "", "`table` or `bin`"),
                field(
                    "objects_drawn",
                    DataType::UInt32,
                    false,
                    "",
                    "instances drawn for the scene",
                ),
                field(
                    "objects_kept",
                    DataType::UInt32,
                    false,
                    "",
                    "instances at rest in the workspace after settling",
                ),
                field(
                    "steps",
                    DataType::UInt32,
                    false,
                    "",
                    "physics steps simulated (drops and settling)",
                ),
                field(
                    "settled",
                    DataType::Boolean,
                    false,
                    "",
                    "every body slept or the kinetic energy stayed under the threshold before the step cap",
                ),
                field(
                    "max_linvel",
                    DataType::Float64,
                    false,
                    "m/s",
                    "largest residual linear speed of a kept body",
                ),
                field(
                    "max_angvel",
                    DataType::Float64,
                    false,
                    "rad/s",
                    "largest residual angular speed of a kept body",
                ),
                field(
                    "kinetic_energy",
                    DataType::Float64,
                    false,
                    "J",
                    "total kinetic energy at the end",
                ),
            ])),
        }
    }

    pub fn scene_objects() -> TableSchema {
        TableSchema {
            name: SCENE_OBJECTS,
            version: 2,
            doc: "One row per instance drawn into a scene. Key: (scene_id, instance_id); object_id joins objects.object_id.",
            schema: Arc::new(Schema::new(vec![
                field(
                    "scene_id",
                    DataType::Utf8,
                    false,
                    "",
                    "joins scenes.scene_id",
                ),
                field(
                    "instance_id",
                    DataType::UInt32,
                    false,
                    "",
                    "1-based, in drop order (0 is the table in clouds)",
                ),
                field(
                    "object_id",
                    DataType::Utf8,
                    false,
                    "",
                    "joins objects.object_id",
                ),
                field(
                    "position",
                    fixed_list_of(DataType::Float64, 3),
                    true,
                    "m",
                    "world position of the object frame's origin (its centre of mass); null if never simulated",
                ),
                field(
                    "orientation",
                    fixed_list_of(DataType::Float64, 4),
                    true,
                    "",
                    "world orientation of the object frame, unit quaternion x, y, z, w; null if never simulated",
                ),
                field(
                    "scale",
                    DataType::Float64,
                    false,
                    "",
                    "uniform scale of this instance's mesh (mass × scale³): 1, except the seeded draw of scenes.similar_scale for each instance of a similar-test scene",
                ),
                field(
                    "removed",
                    DataType::Boolean,
                    false,
                    "",
                    "not part of the scene's final clutter",
                ),
                field(
                    "removed_reason",
                    DataType::Utf8,
                    true,
                    "",
                    "why: `above_keep_height`, `outside_workspace`, `fell_off_table`, `object_rejected`",
                ),
            ])),
        }
    }
}

/// Tables of the `clouds` stage.
pub mod clouds {
    use super::*;

    pub const VIEWS: &str = "views";
    pub const CLOUDS: &str = "clouds";

    pub fn views() -> TableSchema {
        let f = |n, doc| field(n, DataType::Float64, false, "px", doc);
        TableSchema {
            name: VIEWS,
            version: 1,
            doc: "One row per virtual camera of a scene. Key: (scene_id, view_id). Camera axes: x right, y down, z forward (OpenCV).",
            schema: Arc::new(Schema::new(vec![
                field(
                    "scene_id",
                    DataType::Utf8,
                    false,
                    "",
                    "joins scenes.scene_id",
                ),
                field(
                    "view_id",
                    DataType::UInt32,
                    false,
                    "",
                    "0-based; multi-view cameras first",
                ),
                field(
                    "kind",
                    DataType::Utf8,
                    false,
                    "",
                    "`mv` (fixed multi-view rig) or `sv` (random single view)",
                ),
                field(
                    "position",
                    fixed_list_of(DataType::Float64, 3),
                    false,
                    "m",
                    "camera centre, world frame",
                ),
                field(
                    "orientation",
                    fixed_list_of(DataType::Float64, 4),
                    false,
                    "",
                    "camera-to-world rotation, unit quaternion x, y, z, w",
                ),
                field("width", DataType::UInt32, false, "px", "image width"),
                field("height", DataType::UInt32, false, "px", "image height"),
                f("fx", "focal length along x"),
                f("fy", "focal length along y"),
                f("cx", "principal point x"),
                f("cy", "principal point y"),
            ])),
        }
    }

    pub fn clouds() -> TableSchema {
        TableSchema {
            name: CLOUDS,
            version: 1,
            doc: "One row per point cloud: the merged multi-view cloud (kind `mv`) and each single view (kind `sv`). Key: (scene_id, cloud_id).",
            schema: Arc::new(Schema::new(vec![
                field(
                    "scene_id",
                    DataType::Utf8,
                    false,
                    "",
                    "joins scenes.scene_id",
                ),
                field(
                    "cloud_id",
                    DataType::UInt32,
                    false,
                    "",
                    "0 is the merged multi-view cloud; then one per single view",
                ),
                field("kind", DataType::Utf8, false, "", "`mv` or `sv`"),
                field(
                    "view_ids",
                    list_of(DataType::UInt32),
                    false,
                    "",
                    "views (views.view_id) merged into this cloud",
                ),
                field(
                    "num_points",
                    DataType::UInt32,
                    false,
                    "",
                    "points in the cloud",
                ),
                field(
                    "points",
                    list_of(DataType::Float32),
                    false,
                    "m",
                    "flat x,y,z triples, world frame",
                ),
                field(
                    "normals",
                    list_of(DataType::Float32),
                    false,
                    "",
                    "flat unit normals of the hit triangles, oriented towards the camera",
                ),
                field(
                    "instance_ids",
                    list_of(DataType::UInt32),
                    false,
                    "",
                    "per point: scene_objects.instance_id hit, 0 for the table",
                ),
            ])),
        }
    }
}

/// Tables of the `centres` stage.
pub mod centres {
    use super::*;

    pub const CENTRES: &str = "centres";

    pub fn centres() -> TableSchema {
        TableSchema {
            name: CENTRES,
            version: 1,
            doc: "One row per grasp centre: points of an instance's multi-view cloud picked by farthest point sampling. Key: (scene_id, instance_id, centre_id).",
            schema: Arc::new(Schema::new(vec![
                field(
                    "scene_id",
                    DataType::Utf8,
                    false,
                    "",
                    "joins scenes.scene_id",
                ),
                field(
                    "instance_id",
                    DataType::UInt32,
                    false,
                    "",
                    "joins scene_objects.instance_id",
                ),
                field(
                    "centre_id",
                    DataType::UInt32,
                    false,
                    "",
                    "0-based pick order (0 is the deterministic start)",
                ),
                field(
                    "point_index",
                    DataType::UInt32,
                    false,
                    "",
                    "index of the point in the scene's merged multi-view cloud (clouds.cloud_id 0)",
                ),
                field(
                    "position",
                    fixed_list_of(DataType::Float64, 3),
                    false,
                    "m",
                    "world position",
                ),
                field(
                    "normal",
                    fixed_list_of(DataType::Float64, 3),
                    false,
                    "",
                    "unit surface normal at the point (facing the camera that saw it)",
                ),
            ])),
        }
    }
}

/// The approach-direction classes: a Fibonacci lattice of `CLASSES` unit vectors, exactly as
/// the released Sim-Grasp loader builds it. Candidates, scores and training all use it.
pub mod lattice {
    pub const CLASSES: usize = 800;

    /// Direction `i` of an `n`-point lattice: z = (2i+1)/n − 1, x = √(1−z²)·cos(2πiφ),
    /// y = √(1−z²)·sin(2πiφ), φ = (√5−1)/2.
    pub fn direction(i: usize, n: usize) -> [f64; 3] {
        let phi = (5f64.sqrt() - 1.0) / 2.0;
        let z = (2.0 * i as f64 + 1.0) / n as f64 - 1.0;
        let r = (1.0 - z * z).max(0.0).sqrt();
        let a = 2.0 * std::f64::consts::PI * i as f64 * phi;
        [r * a.cos(), r * a.sin(), z]
    }

    /// The class of `v` (any length > 0): the lattice direction with the largest dot product;
    /// ties go to the lower index.
    pub fn nearest(v: [f64; 3], n: usize) -> usize {
        let mut best = (f64::NEG_INFINITY, 0);
        for i in 0..n {
            let d = direction(i, n);
            let dot = d[0] * v[0] + d[1] * v[1] + d[2] * v[2];
            if dot > best.0 {
                best = (dot, i);
            }
        }
        best.1
    }

    #[cfg(test)]
    mod tests {
        use super::*;

        #[test]
        fn lattice_points_are_unit_and_their_own_class() {
            for i in 0..CLASSES {
                let d = direction(i, CLASSES);
                assert!(((d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt() - 1.0).abs() < 1e-12);
                assert_eq!(nearest(d, CLASSES), i);
            }
            // Pinned values of the released definition.
            let d = direction(0, CLASSES);
            assert!(
                (d[2] - (1.0 / 800.0 - 1.0)).abs() < 1e-15
                    && (d[0] - (1.0 - d[2] * d[2]).sqrt()).abs() < 1e-15
            );
            assert_eq!(nearest([0.0, 0.0, 1.0], CLASSES), 799);
            assert_eq!(nearest([0.0, 0.0, -5.0], CLASSES), 0);
        }
    }
}

/// Tables of the `candidates` stage.
pub mod candidates {
    use super::*;

    pub const CANDIDATES: &str = "candidates";

    pub fn candidates() -> TableSchema {
        TableSchema {
            name: CANDIDATES,
            version: 1,
            doc: "One row per grasp candidate: a centre's approach direction × in-plane angle × standoff. Key: (scene_id, instance_id, centre_id, direction_index, angle_index, depth_index); within a centre, candidate j = direction·(angles·depths) + angle·depths + depth (the released loader's order).",
            schema: Arc::new(Schema::new(vec![
                field(
                    "scene_id",
                    DataType::Utf8,
                    false,
                    "",
                    "joins scenes.scene_id",
                ),
                field(
                    "instance_id",
                    DataType::UInt32,
                    false,
                    "",
                    "joins scene_objects.instance_id",
                ),
                field(
                    "centre_id",
                    DataType::UInt32,
                    false,
                    "",
                    "joins centres.centre_id",
                ),
                field(
                    "direction_index",
                    DataType::UInt8,
                    false,
                    "",
                    "index of the approach direction V at this centre",
                ),
                field(
                    "angle_index",
                    DataType::UInt8,
                    false,
                    "",
                    "in-plane rotation A = π·angle_index/angles",
                ),
                field(
                    "depth_index",
                    DataType::UInt8,
                    false,
                    "",
                    "standoff D = depth_min + depth_index·depth_step",
                ),
                field(
                    "approach",
                    fixed_list_of(DataType::Float32, 3),
                    false,
                    "",
                    "unit approach vector V (gripper z), world frame",
                ),
                field(
                    "approach_class",
                    DataType::UInt16,
                    false,
                    "",
                    "nearest of the 800 Fibonacci-lattice directions (schemas::lattice)",
                ),
                field(
                    "position",
                    fixed_list_of(DataType::Float32, 3),
                    false,
                    "m",
                    "gripper origin = centre − D·V, world frame",
                ),
                field(
                    "orientation",
                    fixed_list_of(DataType::Float32, 4),
                    false,
                    "",
                    "gripper frame [x y z]·Rz(A) as a unit quaternion x, y, z, w",
                ),
            ])),
        }
    }
}

/// Tables of the `collision` stage.
pub mod collisions {
    use super::*;

    pub const COLLISIONS: &str = "collisions";

    pub fn collisions() -> TableSchema {
        TableSchema {
            name: COLLISIONS,
            version: 2,
            doc: "One row per candidate: the four-box gripper check. Key: (scene_id, instance_id, centre_id, direction_index, angle_index, depth_index), as candidates.",
            schema: Arc::new(Schema::new(vec![
                field("scene_id", DataType::Utf8, false, "", "joins candidates"),
                field(
                    "instance_id",
                    DataType::UInt32,
                    false,
                    "",
                    "joins candidates",
                ),
                field("centre_id", DataType::UInt32, false, "", "joins candidates"),
                field(
                    "direction_index",
                    DataType::UInt8,
                    false,
                    "",
                    "joins candidates",
                ),
                field(
                    "angle_index",
                    DataType::UInt8,
                    false,
                    "",
                    "joins candidates",
                ),
                field(
                    "depth_index",
                    DataType::UInt8,
                    false,
                    "",
                    "joins candidates",
                ),
                field(
                    "pass",
                    DataType::Boolean,
                    true,
                    "",
                    "fingers and base free, closing region on the target: goes on to simulation; null if not checked (object_cap)",
                ),
                field(
                    "quality",
                    DataType::Float32,
                    true,
                    "",
                    "checks passed / boxes (the released collision quality); null if not checked (object_cap)",
                ),
                field(
                    "reason",
                    DataType::Utf8,
                    false,
                    "",
                    "`pass`, the first failing check (`<box>_collision`, `<box>_empty`), or `object_cap` (not checked: the object had reached collision.object_cap passes in its seeded check order)",
                ),
                field(
                    "overlap",
                    list_of(DataType::Float32),
                    false,
                    "",
                    "per gripper box, in the gripper file's order: fraction of its volume inside the target (empty if not checked)",
                ),
            ])),
        }
    }
}

pub mod simulations {
    use super::*;

    pub const SIMULATIONS: &str = "simulations";

    /// Outcome values, in the order `outcome` columns use.
    pub const OUTCOMES: [&str; 7] = [
        "success",
        "empty",
        "slipped",
        "dropped",
        "collided",
        "other_object",
        "unstable",
    ];

    pub fn simulations() -> TableSchema {
        let key = |n: &'static str, t: DataType| {
            field(n, t, false, "", "joins candidates and collisions")
        };
        let f32n = |n: &'static str, unit: &'static str, doc: &'static str| {
            field(n, DataType::Float32, true, unit, doc)
        };
        TableSchema {
            name: SIMULATIONS,
            version: 1,
            doc: "One row per simulated candidate (those that passed `collision`, up to simulate.max_trials_per_object per object): the trial outcome and metrics for each procedure computed. Key: (scene_id, instance_id, centre_id, direction_index, angle_index, depth_index), as candidates. Columns of a procedure not computed are null.",
            schema: Arc::new(Schema::new(vec![
                key("scene_id", DataType::Utf8),
                key("instance_id", DataType::UInt32),
                key("centre_id", DataType::UInt32),
                key("direction_index", DataType::UInt8),
                key("angle_index", DataType::UInt8),
                key("depth_index", DataType::UInt8),
                field(
                    "tug_score",
                    DataType::UInt8,
                    true,
                    "",
                    "`tug` procedure: 1 success, 0 otherwise",
                ),
                field(
                    "tug_outcome",
                    DataType::Utf8,
                    true,
                    "",
                    "`tug`: success, empty, slipped, dropped, collided, other_object or unstable",
                ),
                field(
                    "tug_steps",
                    DataType::UInt32,
                    true,
                    "",
                    "`tug`: physics steps until the outcome was decided",
                ),
                f32n(
                    "tug_decide_time",
                    "s",
                    "`tug`: simulated time until the outcome was decided",
                ),
                f32n(
                    "tug_closing_displacement",
                    "m",
                    "`tug`: how far the target moved while the fingers closed",
                ),
                f32n(
                    "tug_slip_distance",
                    "m",
                    "`tug`: how far the target lagged behind the palm at the end of the lift (null if no lift)",
                ),
                f32n(
                    "tug_height_change",
                    "m",
                    "`tug`: target height at the end minus at the start",
                ),
                f32n(
                    "tug_max_other_displacement",
                    "m",
                    "`tug`: largest displacement of any other object",
                ),
                field(
                    "released_score",
                    DataType::UInt8,
                    true,
                    "",
                    "`released` procedure (table lowered under a static closed gripper): 1 if the target's height changed by ≥ released_threshold",
                ),
                field(
                    "released_outcome",
                    DataType::Utf8,
                    true,
                    "",
                    "`released`: success, empty, dropped, other_object or unstable",
                ),
                field(
                    "released_steps",
                    DataType::UInt32,
                    true,
                    "",
                    "`released`: physics steps",
                ),
                f32n(
                    "released_height_change",
                    "m",
                    "`released`: target height change while the table went down",
                ),
                f32n(
                    "released_max_other_displacement",
                    "m",
                    "`released`: largest displacement of any other object",
                ),
            ])),
        }
    }
}

/// The trainer-ready view `graspforge export --training` writes (outside the store).
pub mod export {
    use super::*;

    pub const TRAINING: &str = "training";

    pub fn training() -> TableSchema {
        let l = |n: &'static str, t: DataType, unit: &'static str, doc: &'static str| {
            field(n, list_of(t), false, unit, doc)
        };
        TableSchema {
            name: TRAINING,
            version: 2,
            doc: "One row per point cloud (MV or SV), everything a grasp network trains on, in the world frame. Files: OUT/split=<split>/scene-<id>.parquet. Centre, approach and grasp targets are the scene's (the same for all its clouds); approach and grasp targets are sparse: a (centre, class[, angle, depth]) pair not listed scores 0 (a grasp not listed failed collision); listed pairs whose score is unknown have known = 0.",
            schema: Arc::new(Schema::new(vec![
                field("scene_id", DataType::Utf8, false, "", "joins scenes"),
                field("cloud_id", DataType::UInt32, false, "", "joins clouds"),
                field("kind", DataType::Utf8, false, "", "`mv` or `sv`"),
                field(
                    "split",
                    DataType::Utf8,
                    false,
                    "",
                    "`train`, `val`, `test`, or `all` without a splits stage",
                ),
                field("tag", DataType::Utf8, false, "", "`similar` or `novel`"),
                field(
                    "num_points",
                    DataType::UInt32,
                    false,
                    "",
                    "points kept (at most --points; a cloud with fewer keeps all)",
                ),
                l(
                    "points",
                    DataType::Float32,
                    "m",
                    "x, y, z per point, flattened; a seeded uniform subset of the cloud",
                ),
                l(
                    "normals",
                    DataType::Float32,
                    "",
                    "unit normal per point, flattened",
                ),
                l(
                    "instance_ids",
                    DataType::UInt32,
                    "",
                    "object instance per point (0 = table)",
                ),
                l(
                    "gcs",
                    DataType::Float32,
                    "",
                    "dense GCS target per point: mean normalised GCS of the 2 nearest grasp centres, those with an unknown GCS left out (0 on the table, and where gcs_known is 0)",
                ),
                l(
                    "gcs_known",
                    DataType::UInt8,
                    "",
                    "1 where the point's gcs rests on a known centre GCS (always on the table); 0: mask it",
                ),
                l(
                    "centre_positions",
                    DataType::Float32,
                    "m",
                    "grasp centres, x, y, z flattened",
                ),
                l(
                    "centre_instances",
                    DataType::UInt32,
                    "",
                    "object instance per centre",
                ),
                l(
                    "centre_gcs",
                    DataType::Float32,
                    "",
                    "normalised GCS per centre (0 where centre_gcs_known is 0)",
                ),
                l(
                    "centre_gcs_known",
                    DataType::UInt8,
                    "",
                    "1 where the centre's normalised GCS is known (a centre without candidates scores a known 0); 0 where it is null (a centre with passing candidates and no trial, or a zero range)",
                ),
                l(
                    "approach_centre",
                    DataType::UInt32,
                    "",
                    "index into the centre lists",
                ),
                l(
                    "approach_class",
                    DataType::UInt16,
                    "",
                    "approach class (schemas::lattice)",
                ),
                l(
                    "approach_score",
                    DataType::Float32,
                    "",
                    "released-loader ADS, normalised over the centre's directions (two directions in one class: the larger); 0 where approach_known is 0",
                ),
                l(
                    "approach_binary",
                    DataType::UInt8,
                    "",
                    "1 where approach_score > scores.binary_threshold",
                ),
                l(
                    "approach_known",
                    DataType::UInt8,
                    "",
                    "1 where the pair's score is known; 0 where it is null: mask it (unlisted pairs are 0)",
                ),
                l(
                    "grasp_centre",
                    DataType::UInt32,
                    "",
                    "grasps but the collision failures: index into the centre lists",
                ),
                l("grasp_class", DataType::UInt16, "", "approach class"),
                l(
                    "grasp_angle",
                    DataType::UInt8,
                    "",
                    "angle index (A = π·a/12)",
                ),
                l(
                    "grasp_depth",
                    DataType::UInt8,
                    "",
                    "depth index (D = 0.01·(d+1))",
                ),
                l(
                    "grasp_igs",
                    DataType::UInt8,
                    "",
                    "IGS (1 success, 0 failure; 0 where grasp_known is 0)",
                ),
                l(
                    "grasp_known",
                    DataType::UInt8,
                    "",
                    "1 for a simulated grasp; 0 for one that passed collision but was not simulated or that collision never checked: mask it",
                ),
            ])),
        }
    }
}

/// What `graspforge diff A B --changes FILE` writes: one row per trial that differs.
pub mod diff {
    use super::*;

    pub const TRIAL_CHANGES: &str = "trial_changes";

    pub fn trial_changes() -> TableSchema {
        let k = |n: &'static str, t: DataType| field(n, t, false, "", "joins candidates");
        let o = |n: &'static str, doc: &'static str| field(n, DataType::Utf8, true, "", doc);
        TableSchema {
            name: TRIAL_CHANGES,
            version: 1,
            doc: "One row per trial whose labels differ between two dataset versions A and B. Key: the candidate key.",
            schema: Arc::new(Schema::new(vec![
                k("scene_id", DataType::Utf8),
                k("instance_id", DataType::UInt32),
                k("centre_id", DataType::UInt32),
                k("direction_index", DataType::UInt8),
                k("angle_index", DataType::UInt8),
                k("depth_index", DataType::UInt8),
                field(
                    "change",
                    DataType::Utf8,
                    false,
                    "",
                    "`added` (only in B), `removed` (only in A) or `changed` (an outcome differs)",
                ),
                o("tug_before", "tug outcome in A"),
                o("tug_after", "tug outcome in B"),
                o("released_before", "released outcome in A"),
                o("released_after", "released outcome in B"),
            ])),
        }
    }
}

/// Tables of the held-out split: `object_splits` (stage `splits`) and `splits` (stage `scenes`,
/// which applies the rule as it draws each scene's objects).
pub mod splits {
    use super::*;

    pub const OBJECT_SPLITS: &str = "object_splits";
    pub const SPLITS: &str = "splits";

    pub fn object_splits() -> TableSchema {
        TableSchema {
            name: OBJECT_SPLITS,
            version: 1,
            doc: "One row per object: whether it is held out as novel (never in a train or val scene). Key: object_id, joins objects.",
            schema: Arc::new(Schema::new(vec![
                field(
                    "object_id",
                    DataType::Utf8,
                    false,
                    "",
                    "joins objects.object_id",
                ),
                field(
                    "novel",
                    DataType::Boolean,
                    false,
                    "",
                    "held out: appears only in test scenes tagged `novel`",
                ),
            ])),
        }
    }

    pub fn splits() -> TableSchema {
        TableSchema {
            name: SPLITS,
            version: 1,
            doc: "One row per scene: its split and tag, written by `scenes` from the `splits` rule (the split must exist before a scene's objects are drawn). Key: scene_id, joins scenes.",
            schema: Arc::new(Schema::new(vec![
                field(
                    "scene_id",
                    DataType::Utf8,
                    false,
                    "",
                    "joins scenes.scene_id",
                ),
                field(
                    "split",
                    DataType::Utf8,
                    false,
                    "",
                    "`train`, `val` or `test`",
                ),
                field(
                    "tag",
                    DataType::Utf8,
                    false,
                    "",
                    "`similar` (only seen objects: every train and val scene, and the similar test scenes) or `novel` (a test scene of held-out objects only)",
                ),
            ])),
        }
    }
}

/// Tables of the `scores` stage: the Sim-Grasp training targets.
pub mod scores {
    use super::*;

    pub const CENTRE_SCORES: &str = "centre_scores";
    pub const APPROACH_SCORES: &str = "approach_scores";
    pub const DIRECTION_SCORES: &str = "direction_scores";
    pub const GRASP_SCORES: &str = "grasp_scores";

    fn key(n: &'static str, t: DataType, doc: &'static str) -> Field {
        field(n, t, false, "", doc)
    }

    /// The counts a score rests on (scores' module doc: how unknown candidates are estimated).
    fn tally() -> Vec<Field> {
        let c = |n: &str, doc: &str| field(n, DataType::UInt32, false, "", doc);
        vec![
            c("candidates", "candidates in the group"),
            c(
                "checked",
                "of those, checked by collision (the rest stopped at collision.object_cap)",
            ),
            c("passed", "of those checked, passed collision"),
            c(
                "simulated",
                "of those passed, simulated (the rest beyond simulate.max_trials_per_object)",
            ),
            c("successes", "of those simulated, successes"),
        ]
    }

    /// (scene_id, instance_id, centre_id), joining centres, then `more` key fields.
    fn centre_key(more: Vec<Field>) -> Vec<Field> {
        let mut k = vec![
            key("scene_id", DataType::Utf8, "joins centres"),
            key("instance_id", DataType::UInt32, "joins centres"),
            key("centre_id", DataType::UInt32, "joins centres"),
        ];
        k.extend(more);
        k
    }

    fn with_tally(keys: Vec<Field>, rest: Vec<Field>) -> SchemaRef {
        Arc::new(Schema::new(
            keys.into_iter()
                .chain(tally())
                .chain(rest)
                .collect::<Vec<_>>(),
        ))
    }

    pub fn centre_scores() -> TableSchema {
        TableSchema {
            name: CENTRE_SCORES,
            version: 2,
            doc: "One row per grasp centre with candidates: the Grasp Center Score. Key: (scene_id, instance_id, centre_id), joins centres.",
            schema: with_tally(
                centre_key(vec![]),
                vec![
                    field(
                        "gcs",
                        DataType::Float64,
                        true,
                        "",
                        "GCS_k: successes over the centre's grid, unknown candidates estimated from the centre's rates (exact when passed = simulated and checked = candidates); null when a needed rate is unknown",
                    ),
                    field(
                        "gcs_normalised",
                        DataType::Float64,
                        true,
                        "",
                        "min-max normalised across the scene's centres with a known gcs; null when gcs is, or when the scene's range is zero (see gcs_range_zero)",
                    ),
                    field(
                        "gcs_range_zero",
                        DataType::Boolean,
                        false,
                        "",
                        "max − min of the known gcs over the scene is 0: no normalisation is defined (the released data dropped such scenes)",
                    ),
                ],
            ),
        }
    }

    pub fn approach_scores() -> TableSchema {
        TableSchema {
            name: APPROACH_SCORES,
            version: 2,
            doc: "One row per (grasp centre, approach class of the 800-direction Fibonacci lattice) with candidates: the paper's Approach Direction Score, a dense K × V tensor of which the unlisted pairs are 0. Key: (scene_id, instance_id, centre_id, approach_class).",
            schema: with_tally(
                centre_key(vec![key(
                    "approach_class",
                    DataType::UInt16,
                    "index into schemas::lattice (joins candidates.approach_class)",
                )]),
                vec![
                    field(
                        "ads",
                        DataType::Float64,
                        true,
                        "",
                        "ADS_{k,v}: successes of the centre's candidates in this class, estimated as gcs is; null when a needed rate is unknown",
                    ),
                    field(
                        "ads_normalised",
                        DataType::Float64,
                        true,
                        "",
                        "min-max normalised over the scene's centres k for this class v, a centre without the class counting 0; 0 where the class scores 0 at every centre; null when ads is, or when every centre has the same positive value",
                    ),
                ],
            ),
        }
    }

    pub fn direction_scores() -> TableSchema {
        TableSchema {
            name: DIRECTION_SCORES,
            version: 1,
            doc: "One row per (grasp centre, sampled approach direction): the released loader's Approach Direction Score. Key: (scene_id, instance_id, centre_id, direction_index).",
            schema: with_tally(
                centre_key(vec![
                    key(
                        "direction_index",
                        DataType::UInt8,
                        "joins candidates.direction_index",
                    ),
                    field(
                        "approach_class",
                        DataType::UInt16,
                        false,
                        "",
                        "the direction's lattice class (two directions of a centre may share one)",
                    ),
                ]),
                vec![
                    field(
                        "ads_released",
                        DataType::Float64,
                        true,
                        "",
                        "sum over the direction's angle × depth grid of (scores.success_weight if success else collision quality), unknown candidates at their expected term; null when a needed rate is unknown",
                    ),
                    field(
                        "ads_released_normalised",
                        DataType::Float64,
                        true,
                        "",
                        "min-max normalised over the centre's directions; null when ads_released is, or the range is zero",
                    ),
                    field(
                        "ads_binary",
                        DataType::Boolean,
                        true,
                        "",
                        "the released loader's training target: ads_released_normalised > scores.binary_threshold (null when that is null)",
                    ),
                ],
            ),
        }
    }

    pub fn grasp_scores() -> TableSchema {
        TableSchema {
            name: GRASP_SCORES,
            version: 2,
            doc: "One row per candidate: the Individual Grasp Score. Key: (scene_id, instance_id, centre_id, direction_index, angle_index, depth_index), as candidates.",
            schema: Arc::new(Schema::new(vec![
                key("scene_id", DataType::Utf8, "joins candidates"),
                key("instance_id", DataType::UInt32, "joins candidates"),
                key("centre_id", DataType::UInt32, "joins candidates"),
                key("direction_index", DataType::UInt8, "joins candidates"),
                key("angle_index", DataType::UInt8, "joins candidates"),
                key("depth_index", DataType::UInt8, "joins candidates"),
                field(
                    "approach_class",
                    DataType::UInt16,
                    false,
                    "",
                    "as candidates.approach_class",
                ),
                field(
                    "igs",
                    DataType::UInt8,
                    true,
                    "",
                    "IGS_{k,v,a,d}: the simulation score (1/0); 0 for candidates that failed collision; null (unknown) for candidates that passed but were not simulated (simulate.max_trials_per_object) or were never checked (collision.object_cap)",
                ),
                field(
                    "collision_quality",
                    DataType::Float32,
                    true,
                    "",
                    "as collisions.quality (null where collision did not check the candidate)",
                ),
            ])),
        }
    }
}

/// Every table graspforge writes, in documentation order.
pub fn catalog() -> Vec<TableSchema> {
    vec![
        objects::objects(),
        objects::object_meshes(),
        objects::object_hulls(),
        splits::object_splits(),
        splits::splits(),
        scenes::scenes(),
        scenes::scene_objects(),
        clouds::views(),
        clouds::clouds(),
        centres::centres(),
        candidates::candidates(),
        collisions::collisions(),
        simulations::simulations(),
        scores::centre_scores(),
        scores::approach_scores(),
        scores::direction_scores(),
        scores::grasp_scores(),
        export::training(),
        diff::trial_changes(),
        engine::rejects(),
    ]
}

/// Render the catalogue as Markdown (the body of `docs/schemas.md`).
pub fn catalog_markdown() -> String {
    let mut out = String::from(
        "# Tables\n\nGenerated by `graspforge schemas`; a test keeps this file equal to the code \
         (`schemas/src/lib.rs`). Every shard of a stage writes one Parquet file per table under \
         `stages/<stage>/<shard-key>/`; the union of a table's files over a stage's committed shards \
         is the table. Lengths are metres, masses kilograms.\n",
    );
    for t in catalog() {
        out.push_str(&format!(
            "\n## `{}` (schema version {})\n\n{}\n\n",
            t.name, t.version, t.doc
        ));
        out.push_str("| column | type | null | unit | meaning |\n|---|---|---|---|---|\n");
        for f in t.schema.fields() {
            let md = f.metadata();
            out.push_str(&format!(
                "| `{}` | {} | {} | {} | {} |\n",
                f.name(),
                type_name(f.data_type()),
                if f.is_nullable() { "yes" } else { "no" },
                md.get("unit").map(String::as_str).unwrap_or(""),
                md.get("doc")
                    .map(String::as_str)
                    .unwrap_or("")
                    .replace('|', "\\|"),
            ));
        }
    }
    out
}

/// The catalogue as JSON values: `[{name, version, doc, fields: [{name, type, nullable, unit}]}]`,
/// with types written as in docs/schemas.md.
pub fn catalog_json() -> Vec<serde_json::Value> {
    catalog()
        .iter()
        .map(|t| {
            let fields: Vec<serde_json::Value> = t
                .schema
                .fields()
                .iter()
                .map(|f| {
                    serde_json::json!({
                        "name": f.name(),
                        "type": type_name(f.data_type()),
                        "nullable": f.is_nullable(),
                        "unit": f.metadata().get("unit"),
                    })
                })
                .collect();
            serde_json::json!({"name": t.name, "version": t.version, "doc": t.doc, "fields": fields})
        })
        .collect()
}

fn type_name(dt: &DataType) -> String {
    match dt {
        DataType::List(f) => format!("list<{}>", type_name(f.data_type())),
        DataType::FixedSizeList(f, n) => format!("{}[{}]", type_name(f.data_type()), n),
        DataType::Utf8 => "string".into(),
        DataType::Boolean => "bool".into(),
        DataType::UInt64 => "uint64".into(),
        DataType::UInt16 => "uint16".into(),
        other => format!("{other}").to_lowercase(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_field_is_documented_and_names_are_unique() {
        let mut names = std::collections::HashSet::new();
        for t in catalog() {
            assert!(names.insert(t.name), "duplicate table {}", t.name);
            assert!(t.version >= 1);
            for f in t.schema.fields() {
                assert!(
                    f.metadata().get("doc").is_some_and(|d| !d.is_empty()),
                    "{}.{} has no doc",
                    t.name,
                    f.name()
                );
            }
        }
    }
}
