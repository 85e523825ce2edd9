//! `graspforge export --training OUT/`: a trainer-ready Parquet view, one row per point cloud
//! with its (subsampled) points, normals, per-point GCS and the scene's centre, approach and
//! grasp targets (schema `training` in docs/schemas.md), partitioned by split:
//! `OUT/split=<split>/scene-<id>.parquet`. Scene by scene, so memory holds one scene.
//!
//! Subsampling: a seeded uniform subset of `points` indices per cloud (from
//! `derive_seed(recipe seed, "export", scene/cloud)`), kept in cloud order. Dense GCS: for each
//! object point, the mean normalised GCS of its 2 nearest grasp centres (the released loader's
//! rule); table points get 0.

use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use arrow_array::types::{Float32Type, UInt8Type, UInt16Type, UInt32Type};
use arrow_array::{ArrayRef, StringArray, UInt32Array};
use graspforge_pipeline::parquet_io::{FileMeta, Layout, encode};
use graspforge_pipeline::{Engine, InputReader, PipelineError, Recipe, StageError, derive_seed};
use graspforge_schemas::BatchBuilder;
use graspforge_schemas::{
    centres as ce, clouds as cl, export as schema, scenes as ss, scores as sc,
};
use graspforge_stages::arrays::lists;
use graspforge_stages::columns::Rows;
use rand::SeedableRng;
use rand::seq::index::sample;
use rand_chacha::ChaCha8Rng;
use serde::Serialize;

#[derive(Debug, Clone, Serialize)]
pub struct ExportedFile {
    pub path: String,
    pub split: String,
    pub rows: usize,
    pub bytes: u64,
}

#[derive(Debug, Clone, Serialize)]
pub struct ExportReport {
    pub out: String,
    pub points: usize,
    pub files: Vec<ExportedFile>,
}

fn stage_err(scene: &str) -> impl Fn(StageError) -> PipelineError + '_ {
    move |e| PipelineError::Stage {
        stage: "export".into(),
        shard: scene.into(),
        message: e.to_string(),
    }
}

/// Sparse grasp targets: centre index, class, angle, depth, IGS (0 where unknown), known.
type GraspLists = (Vec<u32>, Vec<u16>, Vec<u8>, Vec<u8>, Vec<u8>, Vec<u8>);
/// One exported cloud: id, kind, points, normals, instance ids, dense GCS.
type CloudRow = (
    u32,
    String,
    Vec<f32>,
    Vec<f32>,
    Vec<u32>,
    (Vec<f32>, Vec<u8>),
);

/// Per (centre, class): centre index, class, released ADS, binary, known.
type ApproachLists = (Vec<u32>, Vec<u16>, Vec<f32>, Vec<u8>, Vec<u8>);

/// One scene's targets.
struct Targets {
    centres: Vec<[f32; 3]>,
    instances: Vec<u32>,
    /// Normalised GCS per centre (0 where unknown) and whether it is known.
    gcs: Vec<f32>,
    gcs_known: Vec<u8>,
    index: HashMap<(u32, u32), u32>,
    approach: ApproachLists,
    grasp: GraspLists,
}

fn targets(inputs: &dyn InputReader, scene: &str) -> Result<Targets, StageError> {
    let mut t = Targets {
        centres: vec![],
        instances: vec![],
        gcs: vec![],
        gcs_known: vec![],
        index: HashMap::new(),
        approach: Default::default(),
        grasp: Default::default(),
    };
    let mut gcs_of: HashMap<(u32, u32), Option<f32>> = HashMap::new();
    for b in inputs.read(graspforge_stages::names::SCORES, scene, sc::CENTRE_SCORES)? {
        let r = Rows::new(sc::CENTRE_SCORES, &b);
        use arrow_array::Array;
        use arrow_array::cast::AsArray;
        let g = b
            .column_by_name("gcs_normalised")
            .ok_or_else(|| StageError::new("centre_scores: no gcs_normalised"))?
            .as_primitive::<arrow_array::types::Float64Type>()
            .clone();
        for i in 0..r.len() {
            let v = (!g.is_null(i)).then(|| g.value(i) as f32);
            gcs_of.insert((r.u32("instance_id", i)?, r.u32("centre_id", i)?), v);
        }
    }
    for b in inputs.read(graspforge_stages::names::CENTRES, scene, ce::CENTRES)? {
        let r = Rows::new(ce::CENTRES, &b);
        for i in 0..r.len() {
            let k = (r.u32("instance_id", i)?, r.u32("centre_id", i)?);
            let p = r.f64s("position", i)?.unwrap_or_default();
            t.index.insert(k, t.centres.len() as u32);
            t.centres.push([p[0] as f32, p[1] as f32, p[2] as f32]);
            t.instances.push(k.0);
            let g = gcs_of.get(&k).copied().flatten();
            t.gcs.push(g.unwrap_or(0.0));
            t.gcs_known.push(g.is_some() as u8);
        }
    }
    // The released loader's ADS per (centre, direction), to (centre, class): where two
    // directions of a centre share a class, the larger score (and binary: either) is the
    // class's target; a pair with an unknown score is listed with known = 0.
    let mut per_class: std::collections::BTreeMap<(u32, u16), (Option<f32>, bool)> =
        Default::default();
    for b in inputs.read(
        graspforge_stages::names::SCORES,
        scene,
        sc::DIRECTION_SCORES,
    )? {
        let r = Rows::new(sc::DIRECTION_SCORES, &b);
        for i in 0..r.len() {
            let k = (r.u32("instance_id", i)?, r.u32("centre_id", i)?);
            let Some(&c) = t.index.get(&k) else { continue };
            let n = r.opt_f64("ads_released_normalised", i)?.map(|x| x as f32);
            let bin = r.opt_bool("ads_binary", i)? == Some(true);
            // Known only if every direction of the class is: an unknown one might be larger.
            let e = per_class
                .entry((c, r.u16("approach_class", i)?))
                .or_insert((n, bin));
            e.0 = match (e.0, n) {
                (Some(a), Some(b)) => Some(a.max(b)),
                _ => None,
            };
            e.1 |= bin;
        }
    }
    for ((c, class), (n, bin)) in per_class {
        t.approach.0.push(c);
        t.approach.1.push(class);
        t.approach.2.push(n.unwrap_or(0.0));
        t.approach.3.push(bin as u8);
        t.approach.4.push(n.is_some() as u8);
    }
    for b in inputs.read(graspforge_stages::names::SCORES, scene, sc::GRASP_SCORES)? {
        let r = Rows::new(sc::GRASP_SCORES, &b);
        use arrow_array::Array;
        use arrow_array::cast::AsArray;
        let igs = b
            .column_by_name("igs")
            .ok_or_else(|| StageError::new("grasp_scores: no igs"))?
            .as_primitive::<UInt8Type>()
            .clone();
        let q = b
            .column_by_name("collision_quality")
            .ok_or_else(|| StageError::new("grasp_scores: no collision_quality"))?
            .as_primitive::<Float32Type>()
            .clone();
        let cls = b
            .column_by_name("approach_class")
            .ok_or_else(|| StageError::new("grasp_scores: no approach_class"))?
            .as_primitive::<UInt16Type>()
            .clone();
        for i in 0..r.len() {
            // Every grasp but the collision failures (a known 0, so unlisted): the simulated
            // with their label, the unknown (passed but not simulated, or never checked)
            // with known = 0.
            if !q.is_null(i) && q.value(i) < 1.0 {
                continue;
            }
            let k = (r.u32("instance_id", i)?, r.u32("centre_id", i)?);
            let Some(&c) = t.index.get(&k) else { continue };
            t.grasp.0.push(c);
            t.grasp.1.push(cls.value(i));
            t.grasp.2.push(r.u8("angle_index", i)?);
            t.grasp.3.push(r.u8("depth_index", i)?);
            t.grasp
                .4
                .push(if igs.is_null(i) { 0 } else { igs.value(i) });
            t.grasp.5.push((!igs.is_null(i)) as u8);
        }
    }
    Ok(t)
}

/// Mean normalised GCS of the 2 nearest centres, for each object point (0 on the table), and
/// whether it is known: a centre whose GCS is unknown is left out of the mean, and a point
/// whose 2 nearest centres are both unknown gets 0 with known = 0.
fn dense_gcs(points: &[f32], ids: &[u32], t: &Targets) -> (Vec<f32>, Vec<u8>) {
    ids.iter()
        .enumerate()
        .map(|(i, &id)| {
            if id == 0 {
                return (0.0, 1);
            }
            let p = &points[3 * i..3 * i + 3];
            let (mut best, mut second) = ((f32::MAX, None), (f32::MAX, None));
            for ((c, g), k) in t.centres.iter().zip(&t.gcs).zip(&t.gcs_known) {
                let g = (*k == 1).then_some(*g);
                let d = (c[0] - p[0]).powi(2) + (c[1] - p[1]).powi(2) + (c[2] - p[2]).powi(2);
                if d < best.0 {
                    second = best;
                    best = (d, g);
                } else if d < second.0 {
                    second = (d, g);
                }
            }
            match (best.1, second.1) {
                (Some(a), Some(b)) => (0.5 * (a + b), 1),
                (Some(a), None) | (None, Some(a)) => (a, 1),
                (None, None) => (0.0, 0),
            }
        })
        .unzip()
}

/// Write the training view of every scene `recipe` has scored.
pub fn export_training(
    engine: &Engine,
    recipe: &Recipe,
    out: &Path,
    points: usize,
) -> Result<ExportReport, PipelineError> {
    let plans = engine.planned(recipe)?;
    let scenes: Vec<String> = plans
        .iter()
        .find(|p| p.name() == graspforge_stages::scores::NAME)
        .ok_or_else(|| {
            PipelineError::Usage("the recipe has no scores stage: nothing to export".into())
        })?
        .shards
        .iter()
        .map(|s| s.plan.id.clone())
        .collect();
    let table = schema::training();
    let io = |p: &Path, e: std::io::Error| PipelineError::Usage(format!("{}: {e}", p.display()));
    let mut files = Vec::new();
    engine.with_inputs(recipe, |inputs| -> Result<(), PipelineError> {
        for scene in &scenes {
            let err = stage_err(scene);
            // The scene's split and tag are columns of its `scenes` row (null without a
            // `splits` stage: every scene is then `all`).
            let b = inputs
                .read(graspforge_stages::names::SCENES, scene, ss::SCENES)
                .map_err(&err)?;
            let b = b
                .iter()
                .find(|b| b.num_rows() > 0)
                .ok_or_else(|| err(StageError::new("no scenes row (was it rejected?)")))?;
            let r = Rows::new(ss::SCENES, b);
            let split = r.opt_str("split", 0).map_err(&err)?;
            let tag = r.opt_str("tag", 0).map_err(&err)?;
            let (split, tag) = (
                split.unwrap_or_else(|| "all".to_string()),
                tag.unwrap_or_else(|| "similar".to_string()),
            );
            let t = targets(inputs, scene).map_err(&err)?;
            let mut rows: Vec<CloudRow> = Vec::new();
            for b in inputs
                .read(graspforge_stages::names::CLOUDS, scene, cl::CLOUDS)
                .map_err(&err)?
            {
                let r = Rows::new(cl::CLOUDS, &b);
                for i in 0..r.len() {
                    let id = r.u32("cloud_id", i).map_err(&err)?;
                    let pts = r.f32_list("points", i).map_err(&err)?;
                    let nrm = r.f32_list("normals", i).map_err(&err)?;
                    let ins = r.u32_list("instance_ids", i).map_err(&err)?;
                    let n = ins.len();
                    let mut keep: Vec<usize> = if n > points {
                        let seed = derive_seed(recipe.seed, "export", &format!("{scene}/{id}"));
                        sample(&mut ChaCha8Rng::seed_from_u64(seed), n, points).into_vec()
                    } else {
                        (0..n).collect()
                    };
                    keep.sort_unstable();
                    let pick = |v: &[f32]| -> Vec<f32> {
                        keep.iter()
                            .flat_map(|&k| v[3 * k..3 * k + 3].to_vec())
                            .collect()
                    };
                    let (p, nn) = (pick(&pts), pick(&nrm));
                    let ids: Vec<u32> = keep.iter().map(|&k| ins[k]).collect();
                    let g = dense_gcs(&p, &ids, &t);
                    rows.push((id, r.str("kind", i).map_err(&err)?, p, nn, ids, g));
                }
            }
            let n = rows.len();
            let flat_c: Vec<f32> = t.centres.iter().flatten().copied().collect();
            let rep = |f: &dyn Fn() -> ArrayRef| f();
            let batch = BatchBuilder::new(&table)
                .array(
                    "scene_id",
                    Arc::new(StringArray::from(vec![scene.as_str(); n])),
                )?
                .array(
                    "cloud_id",
                    Arc::new(UInt32Array::from_iter_values(rows.iter().map(|r| r.0))),
                )?
                .array(
                    "kind",
                    Arc::new(StringArray::from_iter_values(
                        rows.iter().map(|r| r.1.as_str()),
                    )),
                )?
                .array(
                    "split",
                    Arc::new(StringArray::from(vec![split.as_str(); n])),
                )?
                .array("tag", Arc::new(StringArray::from(vec![tag.as_str(); n])))?
                .array(
                    "num_points",
                    Arc::new(UInt32Array::from_iter_values(
                        rows.iter().map(|r| r.4.len() as u32),
                    )),
                )?
                .array(
                    "points",
                    lists::<Float32Type>(rows.iter().map(|r| r.2.as_slice())),
                )?
                .array(
                    "normals",
                    lists::<Float32Type>(rows.iter().map(|r| r.3.as_slice())),
                )?
                .array(
                    "instance_ids",
                    lists::<UInt32Type>(rows.iter().map(|r| r.4.as_slice())),
                )?
                .array(
                    "gcs",
                    lists::<Float32Type>(rows.iter().map(|r| r.5.0.as_slice())),
                )?
                .array(
                    "gcs_known",
                    lists::<UInt8Type>(rows.iter().map(|r| r.5.1.as_slice())),
                )?
                .array(
                    "centre_positions",
                    rep(&|| lists::<Float32Type>((0..n).map(|_| flat_c.as_slice()))),
                )?
                .array(
                    "centre_instances",
                    rep(&|| lists::<UInt32Type>((0..n).map(|_| t.instances.as_slice()))),
                )?
                .array(
                    "centre_gcs",
                    rep(&|| lists::<Float32Type>((0..n).map(|_| t.gcs.as_slice()))),
                )?
                .array(
                    "centre_gcs_known",
                    rep(&|| lists::<UInt8Type>((0..n).map(|_| t.gcs_known.as_slice()))),
                )?
                .array(
                    "approach_centre",
                    rep(&|| lists::<UInt32Type>((0..n).map(|_| t.approach.0.as_slice()))),
                )?
                .array(
                    "approach_class",
                    rep(&|| lists::<UInt16Type>((0..n).map(|_| t.approach.1.as_slice()))),
                )?
                .array(
                    "approach_score",
                    rep(&|| lists::<Float32Type>((0..n).map(|_| t.approach.2.as_slice()))),
                )?
                .array(
                    "approach_binary",
                    rep(&|| lists::<UInt8Type>((0..n).map(|_| t.approach.3.as_slice()))),
                )?
                .array(
                    "approach_known",
                    rep(&|| lists::<UInt8Type>((0..n).map(|_| t.approach.4.as_slice()))),
                )?
                .array(
                    "grasp_centre",
                    rep(&|| lists::<UInt32Type>((0..n).map(|_| t.grasp.0.as_slice()))),
                )?
                .array(
                    "grasp_class",
                    rep(&|| lists::<UInt16Type>((0..n).map(|_| t.grasp.1.as_slice()))),
                )?
                .array(
                    "grasp_angle",
                    rep(&|| lists::<UInt8Type>((0..n).map(|_| t.grasp.2.as_slice()))),
                )?
                .array(
                    "grasp_depth",
                    rep(&|| lists::<UInt8Type>((0..n).map(|_| t.grasp.3.as_slice()))),
                )?
                .array(
                    "grasp_igs",
                    rep(&|| lists::<UInt8Type>((0..n).map(|_| t.grasp.4.as_slice()))),
                )?
                .array(
                    "grasp_known",
                    rep(&|| lists::<UInt8Type>((0..n).map(|_| t.grasp.5.as_slice()))),
                )?
                .finish()
                .map_err(|e| err(StageError::caused_by(e)))?;
            let bytes = encode(
                &table,
                &[batch],
                &FileMeta {
                    stage: "export",
                    shard_id: scene,
                    shard_key: "",
                },
                Layout {
                    row_group_rows: 8,
                    ..Layout::default()
                },
            )?;
            let dir: PathBuf = out.join(format!("split={split}"));
            std::fs::create_dir_all(&dir).map_err(|e| io(&dir, e))?;
            let path = dir.join(format!("scene-{scene}.parquet"));
            std::fs::write(&path, &bytes).map_err(|e| io(&path, e))?;
            files.push(ExportedFile {
                path: path.display().to_string(),
                split: split.clone(),
                rows: n,
                bytes: bytes.len() as u64,
            });
        }
        Ok(())
    })??;
    Ok(ExportReport {
        out: out.display().to_string(),
        points,
        files,
    })
}
