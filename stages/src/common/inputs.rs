//! What the per-scene stages share: planning a shard that reads a scene and its objects, and
//! loading the objects' render meshes once per shard.

use std::collections::BTreeMap;
use std::sync::Arc;

use arrow_array::RecordBatch;
use graspforge_pipeline::stage::PlannedShard;
use graspforge_pipeline::{PlanContext, ShardContext, ShardPlan, StageError};
use graspforge_schemas::scenes as sschema;
use parry3d::math::{Pose, Vector as Vec3};
use parry3d::shape::{TriMesh, TriMeshFlags};
use rapier3d::glamx::Quat;

use crate::common::columns::Rows;

/// One shard per shard of `stage` (named by scene id), reading it, the scene of the same id and
/// the objects that scene uses.
pub fn plan_per_scene(ctx: &PlanContext, stage: &str) -> Result<Vec<ShardPlan>, StageError> {
    let scenes: BTreeMap<&str, &PlannedShard> = ctx
        .upstream(crate::names::SCENES)?
        .iter()
        .map(|s| (s.id.as_str(), s))
        .collect();
    ctx.upstream(stage)?
        .iter()
        .map(|c| {
            let scene = scenes
                .get(c.id.as_str())
                .ok_or_else(|| StageError::new(format!("{stage}/{} has no scene", c.id)))?;
            let mut reads = vec![
                (stage.to_string(), c.id.clone()),
                (crate::names::SCENES.to_string(), c.id.clone()),
            ];
            reads.extend(
                scene
                    .reads
                    .iter()
                    .filter(|(st, _)| st == crate::names::OBJECTS)
                    .cloned(),
            );
            Ok(ShardPlan {
                id: c.id.clone(),
                fingerprint: None,
                reads,
                data: serde_json::Value::Null,
            })
        })
        .collect()
}

/// The gripper `collision` checked, as its plan data: `simulate` reads it from there.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct GripperPlan {
    /// `fetch`, `franka_panda`, or a TOML path.
    pub gripper: String,
}

/// The gripper of a recipe: its `collision` stage's, the one every trial executes.
pub fn recipe_gripper<'a>(
    mut stages: impl Iterator<Item = (&'a str, &'a serde_json::Value)>,
) -> Result<String, StageError> {
    stages
        .find(|(name, _)| *name == crate::names::COLLISION)
        .and_then(|(_, p)| p.get("gripper")?.as_str().map(str::to_string))
        .ok_or_else(|| StageError::new("the recipe has no collision stage with a gripper"))
}

/// What a scene stands on, as `scenes` decided it (its `scenes` row): every later stage
/// reads the table from here instead of a parameter of its own.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SceneSupport {
    /// Half size of the square table top, m.
    pub table_half: f64,
    pub table_friction: f64,
}

impl Default for SceneSupport {
    /// The released table: 1.2 m square, friction 0.5 (the `scenes` defaults).
    fn default() -> Self {
        SceneSupport {
            table_half: 0.6,
            table_friction: 0.5,
        }
    }
}

/// The support of `scene`, from its `scenes` row; None if `scenes` rejected the scene (it
/// then has no objects, clouds, centres or candidates either).
pub fn scene_support(ctx: &ShardContext, scene: &str) -> Result<Option<SceneSupport>, StageError> {
    for b in ctx
        .inputs
        .read(crate::names::SCENES, scene, sschema::SCENES)?
    {
        let r = Rows::new(sschema::SCENES, &b);
        if !r.is_empty() {
            return Ok(Some(SceneSupport {
                table_half: r.f64("table_half", 0)?,
                table_friction: r.f64("table_friction", 0)?,
            }));
        }
    }
    Ok(None)
}

/// An object's render mesh from row `i` of `object_meshes`; `oriented` adds the pseudo-normals
/// point containment needs.
pub fn mesh_from_rows(r: &Rows, i: usize, oriented: bool) -> Result<TriMesh, StageError> {
    let v = r.f32_list("vertices", i)?;
    let t = r.u32_list("triangles", i)?;
    let flags = if oriented {
        TriMeshFlags::ORIENTED
    } else {
        TriMeshFlags::empty()
    };
    TriMesh::with_flags(
        v.chunks_exact(3)
            .map(|c| Vec3::new(c[0], c[1], c[2]))
            .collect(),
        t.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect(),
        flags,
    )
    .map_err(|e| StageError::new(format!("object mesh: {e}")))
}

/// A parry3d mesh of a raw mesh (built-in shapes in tests and benchmarks), with the
/// pseudo-normals point containment needs.
pub fn trimesh(m: &graspforge_datasets::mesh::RawMesh) -> Result<TriMesh, StageError> {
    TriMesh::with_flags(
        m.vertices
            .iter()
            .map(|v| Vec3::new(v[0] as f32, v[1] as f32, v[2] as f32))
            .collect(),
        m.triangles.iter().map(|t| t.map(|i| i as u32)).collect(),
        TriMeshFlags::ORIENTED,
    )
    .map_err(|e| StageError::new(format!("mesh: {e}")))
}

/// One object instance of a settled scene, as `scene_objects` places it.
#[derive(Debug, Clone, PartialEq)]
pub struct Placed {
    pub instance: u32,
    pub object: String,
    pub pose: Pose,
    /// Uniform scale of the instance's mesh (1 but in similar-test scenes).
    pub scale: f32,
}

/// The instances of `scene_objects` that are part of the final clutter, in table order.
pub fn placed(batches: &[RecordBatch]) -> Result<Vec<Placed>, StageError> {
    let mut out = Vec::new();
    for b in batches {
        let r = Rows::new(sschema::SCENE_OBJECTS, b);
        // scene_objects before version 2 had no scale: every instance was unscaled.
        let scaled = b.column_by_name("scale").is_some();
        for i in 0..r.len() {
            if r.bool("removed", i)? {
                continue;
            }
            let (Some(t), Some(q)) = (r.f64s("position", i)?, r.f64s("orientation", i)?) else {
                continue;
            };
            out.push(Placed {
                instance: r.u32("instance_id", i)?,
                object: r.str("object_id", i)?,
                pose: Pose::from_parts(
                    Vec3::new(t[0] as f32, t[1] as f32, t[2] as f32),
                    Quat::from_xyzw(q[0] as f32, q[1] as f32, q[2] as f32, q[3] as f32),
                ),
                scale: if scaled {
                    r.f64("scale", i)? as f32
                } else {
                    1.0
                },
            });
        }
    }
    Ok(out)
}

/// Render meshes read from the `objects` stage, each loaded once per shard.
pub struct MeshCache<'a> {
    ctx: &'a ShardContext<'a>,
    oriented: bool,
    meshes: BTreeMap<String, Arc<TriMesh>>,
}

impl<'a> MeshCache<'a> {
    pub fn new(ctx: &'a ShardContext<'a>, oriented: bool) -> Self {
        MeshCache {
            ctx,
            oriented,
            meshes: BTreeMap::new(),
        }
    }
    /// The mesh of `object` scaled uniformly by `scale` (each scale built once).
    pub fn get_scaled(&mut self, object: &str, scale: f32) -> Result<Arc<TriMesh>, StageError> {
        let base = self.get(object)?;
        if scale == 1.0 {
            return Ok(base);
        }
        let key = format!("{object}@{:08x}", scale.to_bits());
        if let Some(m) = self.meshes.get(&key) {
            return Ok(m.clone());
        }
        let m = Arc::new((*base).clone().scaled(Vec3::splat(scale)));
        self.meshes.insert(key, m.clone());
        Ok(m)
    }
    pub fn get(&mut self, object: &str) -> Result<Arc<TriMesh>, StageError> {
        if let Some(m) = self.meshes.get(object) {
            return Ok(m.clone());
        }
        for b in self.ctx.inputs.read(
            crate::names::OBJECTS,
            object,
            graspforge_schemas::objects::OBJECT_MESHES,
        )? {
            if b.num_rows() > 0 {
                let m = Arc::new(mesh_from_rows(
                    &Rows::new(graspforge_schemas::objects::OBJECT_MESHES, &b),
                    0,
                    self.oriented,
                )?);
                self.meshes.insert(object.to_string(), m.clone());
                return Ok(m);
            }
        }
        Err(StageError::new(format!("objects/{object} has no mesh")))
    }
}

/// A candidate's key: (instance, centre, direction index, angle index, depth index).
pub type CandidateKey = (u32, u32, u8, u8, u8);

/// Row `i` of `candidates` (or of a table keyed like it): its key.
pub fn candidate_key(r: &Rows, i: usize) -> Result<CandidateKey, StageError> {
    Ok((
        r.u32("instance_id", i)?,
        r.u32("centre_id", i)?,
        r.u8("direction_index", i)?,
        r.u8("angle_index", i)?,
        r.u8("depth_index", i)?,
    ))
}

/// Row `i` of `candidates`: the gripper pose (gripper frame → world).
pub fn candidate_pose(r: &Rows, i: usize) -> Result<parry3d::math::Pose, StageError> {
    let t = r.f32s("position", i)?;
    let q = r.f32s("orientation", i)?;
    if t.len() != 3 || q.len() != 4 {
        return Err(StageError::new(format!(
            "table {}: row {i}: position/orientation have {} and {} values",
            r.table,
            t.len(),
            q.len()
        )));
    }
    Ok(parry3d::math::Pose::from_parts(
        Vec3::new(t[0], t[1], t[2]),
        rapier3d::glamx::Quat::from_xyzw(q[0], q[1], q[2], q[3]),
    ))
}
