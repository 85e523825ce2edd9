//! Stage `objects`: ingest an object set (a folder of meshes, or the built-in procedural set)
//! into physics-ready objects. One shard per object, keyed by the mesh bytes (or the
//! generator's spec) and the parameters, so adding objects to a set processes only the new ones.

use crate::names;
use std::sync::Arc;

use arrow_array::types::{Float32Type, UInt32Type};

use crate::common::arrays::{fixed_f64, triple_lists};
use arrow_array::{
    ArrayRef, BooleanArray, Float64Array, RecordBatch, StringArray, UInt8Array, UInt32Array,
};
use graspforge_datasets::builtin::{self, Spec};
use graspforge_datasets::folder::{self, MetaEntry};
use graspforge_datasets::mesh::read_mesh;
use graspforge_datasets::process::{
    Material, ProcessOptions, Processed, level_from_geometry, process,
};
use graspforge_datasets::{MeshError, unit_scale};
use graspforge_pipeline::key::{KeyEncoder, canonical_json};
use graspforge_pipeline::{
    ParamProblem, PlanContext, Reject, ShardContext, ShardOutput, ShardPlan, Stage, StageError,
    StageInfo,
};
use graspforge_schemas::BatchBuilder;
use graspforge_schemas::objects as schema;
use serde::{Deserialize, Serialize};

pub const NAME: &str = names::OBJECTS;

graspforge_pipeline::params! {
    pub struct ObjectsParams {
        /// `builtin`, or a folder of meshes (relative to the working directory).
        pub source: String = "builtin".into(), unit "path";
        /// Number of built-in objects (kinds cycle through builtin_kinds).
        pub builtin_count: u32 = 24, unit "count";
        /// Built-in kinds to draw: box, cylinder, sphere, capsule, cone, torus, ellipsoid, adversarial.
        pub builtin_kinds: Vec<String> = builtin::KINDS.iter().map(|s| s.to_string()).collect(), unit "list";
        /// Metadata file name, in the folder or any subfolder (name, level, units, scale, density,
        /// friction, set, licence; a deeper file overrides a shallower one).
        pub metadata_file: String = "objects.toml".into(), unit "choice";
        /// Follow symbolic links in the folder (each real folder is walked once, each real file
        /// ingested once: a link cycle cannot repeat or hang the walk).
        pub follow_links: bool = true, unit "flag";
        /// Length unit of folder meshes without metadata: m, cm, mm, in.
        pub units: String = "m".into(), unit "choice";
        /// Difficulty level (1-4) of folder meshes without metadata; 0: from their geometry
        /// (`level_from_geometry`: solidity and thin parts, the Dex-Net 4.0 rubric).
        pub level: i64 = 0, unit "count";
        /// Density of objects without metadata (released Sim-Grasp code: 50).
        pub density: f64 = 50.0, unit "kg/m^3";
        /// Friction coefficient of objects without metadata.
        pub friction: f64 = 0.5, unit "1";
        /// Vertices closer than this per axis are merged.
        pub weld_tolerance: f64 = ProcessOptions::default().weld_tolerance, unit "m";
        /// Objects whose largest extent is below this are rejected (absurd_size).
        pub min_extent: f64 = ProcessOptions::default().min_extent, unit "m";
        /// Objects whose largest extent is above this are rejected (absurd_size).
        pub max_extent: f64 = ProcessOptions::default().max_extent, unit "m";
        /// Objects with less volume are rejected (zero_volume).
        pub min_volume: f64 = ProcessOptions::default().min_volume, unit "m^3";
        /// Relative gap between mesh and hull volume under which an object is convex (one hull).
        pub convex_tolerance: f64 = ProcessOptions::default().convex_tolerance, unit "1";
        /// VHACD voxel resolution for convex decomposition.
        pub hull_resolution: u32 = ProcessOptions::default().hull_resolution, unit "voxels";
        /// Maximum convex parts per object.
        pub hull_max_parts: u32 = ProcessOptions::default().hull_max_parts, unit "count";
        /// VHACD concavity threshold.
        pub hull_concavity: f64 = ProcessOptions::default().hull_concavity, unit "1";
        /// Voxel-fill cells along the largest extent of a mesh that is not closed: its volume,
        /// mass and inertia come from the fill, sealed with 2, 4 or 8 cells in turn, and a mesh
        /// that leaks at all three is rejected (`open_unfillable`).
        pub fill_resolution: u32 = ProcessOptions::default().fill_resolution, unit "voxels";
    }
}

impl ObjectsParams {
    fn process_options(&self) -> ProcessOptions {
        ProcessOptions {
            weld_tolerance: self.weld_tolerance,
            min_extent: self.min_extent,
            max_extent: self.max_extent,
            min_volume: self.min_volume,
            convex_tolerance: self.convex_tolerance,
            hull_resolution: self.hull_resolution,
            hull_max_parts: self.hull_max_parts,
            hull_concavity: self.hull_concavity,
            fill_resolution: self.fill_resolution,
        }
    }
    fn is_builtin(&self) -> bool {
        self.source == "builtin"
    }
}

pub struct Objects;

/// Parameters whose effect is carried by each shard's fingerprint (which file, which spec) or by
/// the plan (how many objects), not by every shard's content.
const NOT_IN_KEY: &[&str] = &[
    "source",
    "builtin_count",
    "builtin_kinds",
    "metadata_file",
    "follow_links",
];

impl Stage for Objects {
    type Params = ObjectsParams;

    /// The stage's static facts, in one place.
    const INFO: StageInfo = StageInfo {
        name: NAME,
        version: 1,
        description: "Ingest an object set (folder of OBJ/STL/PLY meshes, or the built-in procedural set): clean, measure, recentre at the centre of mass, decompose into convex parts.",
        inputs: &[],
        optional_inputs: &[],
        tables: &[schema::objects, schema::object_meshes, schema::object_hulls],
        item_unit: None,
    };

    fn check(&self, p: &ObjectsParams) -> Result<(), ParamProblem> {
        if !p.is_builtin() && !std::path::Path::new(&p.source).is_dir() {
            return ParamProblem::err(
                "source",
                format!("{:?} is neither `builtin` nor an existing folder", p.source),
            );
        }
        for k in &p.builtin_kinds {
            if !builtin::KINDS.contains(&k.as_str()) {
                return ParamProblem::err(
                    "builtin_kinds",
                    format!("unknown kind {k:?} (known: {})", builtin::KINDS.join(", ")),
                );
            }
        }
        if p.is_builtin() && p.builtin_kinds.is_empty() {
            return ParamProblem::err("builtin_kinds", "empty");
        }
        if unit_scale(&p.units).is_none() {
            return ParamProblem::err(
                "units",
                format!("unknown unit {:?} (m, cm, mm, in)", p.units),
            );
        }
        if !(0..=4).contains(&p.level) {
            return ParamProblem::err(
                "level",
                format!("{} is not a level 1-4 (or 0: from geometry)", p.level),
            );
        }
        for (name, v, strict) in [
            ("density", p.density, true),
            ("friction", p.friction, false),
            ("weld_tolerance", p.weld_tolerance, true),
            ("min_extent", p.min_extent, false),
            ("max_extent", p.max_extent, true),
            ("min_volume", p.min_volume, false),
            ("convex_tolerance", p.convex_tolerance, false),
            ("hull_concavity", p.hull_concavity, false),
        ] {
            if !v.is_finite() || v < 0.0 || (strict && v == 0.0) {
                return ParamProblem::err(
                    name,
                    format!(
                        "{v} must be a finite {} number",
                        if strict { "positive" } else { "non-negative" }
                    ),
                );
            }
        }
        if p.min_extent >= p.max_extent {
            return ParamProblem::err(
                "min_extent",
                format!("{} must be below max_extent {}", p.min_extent, p.max_extent),
            );
        }
        if !(16..=512).contains(&p.fill_resolution) {
            return ParamProblem::err(
                "fill_resolution",
                format!("{} must be in 16..=512", p.fill_resolution),
            );
        }
        if p.hull_resolution < 8 || p.hull_max_parts == 0 {
            return ParamProblem::err(
                "hull_resolution",
                "hull_resolution must be ≥ 8 and hull_max_parts ≥ 1",
            );
        }
        Ok(())
    }
    const NOT_IN_KEY: &'static [&'static str] = NOT_IN_KEY;
    fn plan(&self, p: &ObjectsParams, ctx: &PlanContext) -> Result<Vec<ShardPlan>, StageError> {
        if p.is_builtin() {
            return Ok((0..p.builtin_count as usize)
                .map(|i| {
                    let kind = &p.builtin_kinds[i % p.builtin_kinds.len()];
                    let id = format!("builtin/{kind}-{i:03}");
                    let seed = graspforge_pipeline::derive_seed(ctx.recipe_seed, NAME, &id);
                    let spec = builtin::draw(kind, seed).expect("kinds checked");
                    let spec_json = serde_json::to_value(&spec).expect("specs serialise");
                    let fp = KeyEncoder::new("graspforge/objects/builtin/v1")
                        .str(&canonical_json(&spec_json))
                        .finish();
                    ShardPlan {
                        id,
                        fingerprint: Some(blake3::Hash::from_bytes(fp).to_hex().to_string()),
                        reads: vec![],
                        data: serde_json::Value::Null,
                    }
                    .with_data(&ObjectPlan::Builtin { spec })
                })
                .collect());
        }
        let root = std::path::Path::new(&p.source);
        let objs =
            folder::scan(root, &p.metadata_file, p.follow_links).map_err(StageError::caused_by)?;
        Ok(objs
            .into_iter()
            .map(|o| {
                let meta = serde_json::to_value(&o.meta).expect("metadata serialises");
                let (bytes_hash, fp) = match (&o.duplicate_of, std::fs::read(&o.path)) {
                    // Ingested once, as the first path: this one becomes a reject.
                    (Some(first), _) => (None, format!("duplicate of {first}")),
                    (None, Ok(b)) => {
                        let h = blake3::hash(&b).to_hex().to_string();
                        let fp = KeyEncoder::new("graspforge/objects/file/v1")
                            .str(&h)
                            .str(&canonical_json(&meta))
                            .finish();
                        (Some(h), blake3::Hash::from_bytes(fp).to_hex().to_string())
                    }
                    // Keep the object in the plan; run_shard turns this into a reject.
                    (None, Err(e)) => (None, format!("unreadable: {e}")),
                };
                ShardPlan {
                    id: o.id,
                    fingerprint: Some(fp),
                    reads: vec![],
                    data: serde_json::Value::Null,
                }
                .with_data(&ObjectPlan::File {
                    path: o.path.clone(),
                    file: o.rel_path.clone(),
                    meta: o.meta.clone(),
                    bytes_blake3: bytes_hash,
                    duplicate_of: o.duplicate_of.clone(),
                })
            })
            .collect())
    }
    fn run_shard(
        &self,
        p: &ObjectsParams,
        shard: &ShardPlan,
        _ctx: &ShardContext,
    ) -> Result<ShardOutput, StageError> {
        let t0 = std::time::Instant::now();
        let plan: ObjectPlan = shard.data()?;
        let result = if let ObjectPlan::Builtin { spec } = &plan {
            let raw = builtin::mesh(spec);
            let file = shard.id.clone();
            process(
                &file,
                &raw,
                Material {
                    scale: 1.0,
                    density: p.density,
                },
                &p.process_options(),
            )
            .map(|proc_| {
                let info = Info {
                    name: shard.id.clone(),
                    source: "builtin",
                    file: None,
                    kind: spec.kind.clone(),
                    level: spec.level,
                    level_source: "generator",
                    level_rule: None,
                    units: "m".into(),
                    scale: 1.0,
                    mesh_blake3: shard.fingerprint.clone().unwrap_or_default(),
                    density: p.density,
                    friction: p.friction,
                    set: Some("builtin".into()),
                    licence: Some(BUILTIN_LICENCE.into()),
                };
                (info, proc_)
            })
        } else {
            ingest_file(p, shard)?
        };
        let mut out = ShardOutput::default();
        match result {
            Ok((info, proc_)) => {
                out.metrics
                    .insert("triangles".into(), proc_.triangles.len() as f64);
                out.metrics.insert("hulls".into(), proc_.hulls.len() as f64);
                out.metrics
                    .insert("watertight".into(), proc_.watertight as u8 as f64);
                out.metrics
                    .insert(format!("topology.{}", proc_.topology()), 1.0);
                let (o, m, h) = tables(&shard.id, &info, &proc_).map_err(StageError::caused_by)?;
                out.tables.insert(schema::OBJECTS.into(), vec![o]);
                out.tables.insert(schema::OBJECT_MESHES.into(), vec![m]);
                out.tables.insert(schema::OBJECT_HULLS.into(), vec![h]);
            }
            Err(e) => out.rejects.push(Reject {
                item: shard.id.clone(),
                file: match &plan {
                    ObjectPlan::File { file, .. } => Some(file.clone()),
                    ObjectPlan::Builtin { .. } => None,
                },
                field: e.field(),
                reason: e.reason().into(),
                detail: e.to_string(),
            }),
        }
        // Wall time is not content: provenance, not a metric that `diff` would compare.
        out.timings
            .insert("seconds".into(), t0.elapsed().as_secs_f64());
        Ok(out)
    }
}

/// What `plan` hands `run_shard`: a built-in object's drawn shape, or a mesh file with its
/// metadata and the digest its fingerprint was computed from.
#[derive(Debug, Clone, Serialize, Deserialize)]
enum ObjectPlan {
    Builtin {
        spec: Spec,
    },
    File {
        path: std::path::PathBuf,
        /// The path relative to the source folder, as rejects name it.
        file: String,
        meta: MetaEntry,
        bytes_blake3: Option<String>,
        /// The id of the object that is the same real file (reached through a link).
        duplicate_of: Option<String>,
    },
}

struct Info {
    name: String,
    source: &'static str,
    file: Option<String>,
    kind: String,
    level: u8,
    /// `metadata`, `recipe`, `generator` or `geometry` (with the rule that decided).
    level_source: &'static str,
    level_rule: Option<&'static str>,
    units: String,
    scale: f64,
    mesh_blake3: String,
    density: f64,
    friction: f64,
    set: Option<String>,
    licence: Option<String>,
}

/// The built-in objects are generated by graspforge, under its own licence.
const BUILTIN_LICENCE: &str = "MIT OR Apache-2.0";

type Ingested = Result<(Info, Processed), MeshError>;

fn ingest_file(p: &ObjectsParams, shard: &ShardPlan) -> Result<Ingested, StageError> {
    let ObjectPlan::File {
        path,
        file,
        meta,
        bytes_blake3,
        duplicate_of,
    } = shard.data()?
    else {
        return Err(StageError::new(format!(
            "objects/{}: not a file object",
            shard.id
        )));
    };
    if let Some(first) = duplicate_of {
        return Ok(Err(MeshError::Duplicate {
            file,
            original: first,
        }));
    }
    let path = path.as_path();
    let bad_meta = |field: &str, message: String| MeshError::BadMetadata {
        file: format!("{}/{}", p.source, p.metadata_file),
        field: format!("objects.{}.{field}", shard.id),
        message,
    };
    let bytes = match std::fs::read(path) {
        Ok(b) => b,
        Err(e) => {
            return Ok(Err(MeshError::Unreadable {
                file,
                message: e.to_string(),
            }));
        }
    };
    let h = blake3::hash(&bytes).to_hex().to_string();
    if bytes_blake3.as_deref() != Some(h.as_str()) {
        return Err(StageError::new(format!(
            "{} changed since the run was planned; run again",
            path.display()
        )));
    }
    let units = meta.units.clone().unwrap_or_else(|| p.units.clone());
    let Some(unit) = unit_scale(&units) else {
        return Ok(Err(bad_meta(
            "units",
            format!("unknown unit {units:?} (m, cm, mm, in)"),
        )));
    };
    let scale = meta.scale.unwrap_or(1.0);
    if !(scale.is_finite() && scale > 0.0) {
        return Ok(Err(bad_meta(
            "scale",
            format!("{scale} must be a positive number"),
        )));
    }
    // The metadata's level, else the recipe's, else (level 0) the geometry's, after processing.
    let given = match (meta.level, p.level) {
        (Some(l), _) => Some((l, "metadata")),
        (None, l) if l > 0 => Some((l, "recipe")),
        _ => None,
    };
    if let Some((level, _)) = given
        && !(1..=4).contains(&level)
    {
        return Ok(Err(bad_meta(
            "level",
            format!("{level} is not a level 1-4"),
        )));
    }
    let density = meta.density.unwrap_or(p.density);
    if !(density.is_finite() && density > 0.0) {
        return Ok(Err(bad_meta(
            "density",
            format!("{density} must be a positive number"),
        )));
    }
    let friction = meta.friction.unwrap_or(p.friction);
    if !(friction.is_finite() && friction >= 0.0) {
        return Ok(Err(bad_meta(
            "friction",
            format!("{friction} must be a non-negative number"),
        )));
    }
    let raw = match read_mesh(&file, &bytes) {
        Ok(r) => r,
        Err(e) => return Ok(Err(e)),
    };
    Ok(process(
        &file,
        &raw,
        Material {
            scale: unit * scale,
            density,
        },
        &p.process_options(),
    )
    .map(|proc_| {
        let (level, level_source, level_rule) = match given {
            Some((l, src)) => (l as u8, src, None),
            None => {
                let (l, rule) = level_from_geometry(&proc_);
                (l, "geometry", Some(rule))
            }
        };
        let info = Info {
            name: meta.name.clone().unwrap_or_else(|| shard.id.clone()),
            source: "folder",
            file: Some(file.clone()),
            kind: "mesh".into(),
            level,
            level_source,
            level_rule,
            units,
            scale: unit * scale,
            mesh_blake3: h,
            density,
            friction,
            set: meta.set.clone(),
            licence: meta.licence.clone(),
        };
        (info, proc_)
    }))
}

fn tables(
    id: &str,
    i: &Info,
    p: &Processed,
) -> Result<(RecordBatch, RecordBatch, RecordBatch), graspforge_schemas::BatchError> {
    let u = |v: usize| Arc::new(UInt32Array::from(vec![v as u32])) as ArrayRef;
    let f = |v: f64| Arc::new(Float64Array::from(vec![v])) as ArrayRef;
    let s = |v: &str| Arc::new(StringArray::from(vec![v])) as ArrayRef;
    let b = |v: bool| Arc::new(BooleanArray::from(vec![v])) as ArrayRef;
    let hull_volume: f64 = p.hulls.iter().map(|h| h.volume).sum();
    let objects = BatchBuilder::new(&schema::objects())
        .array("object_id", s(id))?
        .array("name", s(&i.name))?
        .array("source", s(i.source))?
        .array("set", Arc::new(StringArray::from(vec![i.set.as_deref()])))?
        .array(
            "licence",
            Arc::new(StringArray::from(vec![i.licence.as_deref()])),
        )?
        .array("file", Arc::new(StringArray::from(vec![i.file.as_deref()])))?
        .array("kind", s(&i.kind))?
        .array("level", Arc::new(UInt8Array::from(vec![i.level])))?
        .array("level_source", s(i.level_source))?
        .array(
            "level_rule",
            Arc::new(StringArray::from(vec![i.level_rule])),
        )?
        .array("units", s(&i.units))?
        .array("scale", f(i.scale))?
        .array("mesh_blake3", s(&i.mesh_blake3))?
        .array("input_vertices", u(p.input_vertices))?
        .array("input_triangles", u(p.input_triangles))?
        .array("vertices", u(p.vertices.len()))?
        .array("triangles", u(p.triangles.len()))?
        .array("merged_vertices", u(p.merged_vertices))?
        .array("dropped_triangles", u(p.dropped_triangles))?
        .array("watertight", b(p.watertight))?
        .array("boundary_edges", u(p.boundary_edges))?
        .array("non_manifold_edges", u(p.non_manifold_edges))?
        .array("manifold", b(p.manifold))?
        .array("topology", s(p.topology()))?
        .array("flipped", b(p.flipped))?
        .array("convex", b(p.convex))?
        .array("volume", f(p.volume))?
        .array("mass_source", s(p.mass_source))?
        .array(
            "fill_seal",
            Arc::new(UInt8Array::from(vec![p.fill_seal.map(|v| v as u8)])),
        )?
        .array("density", f(i.density))?
        .array("mass", f(p.mass))?
        .array("friction", f(i.friction))?
        .array(
            "com_in_source",
            fixed_f64(std::iter::once(Some(&p.com_in_source[..])), 3),
        )?
        .array(
            "extents",
            fixed_f64(std::iter::once(Some(&p.extents[..])), 3),
        )?
        .array(
            "aabb_min",
            fixed_f64(std::iter::once(Some(&p.aabb_min[..])), 3),
        )?
        .array(
            "inertia",
            fixed_f64(std::iter::once(Some(&p.inertia[..])), 9),
        )?
        .array("hull_count", u(p.hulls.len()))?
        .array("hull_volume", f(hull_volume))?
        .finish()?;
    let meshes = BatchBuilder::new(&schema::object_meshes())
        .array("object_id", s(id))?
        .array(
            "vertices",
            triple_lists::<Float32Type>(std::iter::once(p.vertices.as_slice())),
        )?
        .array(
            "triangles",
            triple_lists::<UInt32Type>(std::iter::once(p.triangles.as_slice())),
        )?
        .finish()?;
    let n = p.hulls.len();
    let hulls = BatchBuilder::new(&schema::object_hulls())
        .array("object_id", Arc::new(StringArray::from(vec![id; n])))?
        .array("part", Arc::new(UInt32Array::from_iter_values(0..n as u32)))?
        .array(
            "vertices",
            triple_lists::<Float32Type>(p.hulls.iter().map(|h| h.vertices.as_slice())),
        )?
        .array(
            "triangles",
            triple_lists::<UInt32Type>(p.hulls.iter().map(|h| h.triangles.as_slice())),
        )?
        .array(
            "volume",
            Arc::new(Float64Array::from_iter_values(
                p.hulls.iter().map(|h| h.volume),
            )),
        )?
        .finish()?;
    Ok((objects, meshes, hulls))
}
