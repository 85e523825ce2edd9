//! `graspforge export --training OUT/`: a trainer-ready Parquet view, one row per point cloud
//! with its (subsampled) points, normals, per-point GCS and the scene's centre, approach and
//! grasp targets (schema `training` in docs/schemas.md), partitioned by split:
//! `OUT/split=<split>/scene-<id>.parquet`. Scene by scene, so memory holds one scene.
//!
//! Subsampling: a seeded uniform subset of `points` indices per cloud (from
//! `derive_seed(recipe seed, "export", scene/cloud)`), kept in cloud order. Dense GCS: for each
//! object point, the mean normalised GCS of its 2 nearest grasp centres (the released loader's
//! rule); table points get 0.

use std::path::{Path, PathBuf};
use std::sync::Arc;

use arrow_array::types::{Float32Type, UInt8Type, UInt16Type, UInt32Type};
use arrow_array::{ArrayRef, StringArray, UInt32Array};
use graspforge_pipeline::parquet_io::{FileMeta, Layout, encode};
use graspforge_pipeline::{Engine, PipelineError, Recipe, StageError, derive_seed};
use graspforge_schemas::BatchBuilder;
use graspforge_schemas::{export as schema, scenes as ss};
use graspforge_stages::arrays::lists;
use graspforge_stages::clouds::{SceneClouds, Which};
use graspforge_stages::columns::Rows;
use graspforge_stages::targets::{dense_gcs, scene_targets, subsample};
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
    /// Scenes `scenes` rejected (in its rejects table with the reason): nothing to export.
    pub rejected_scenes: Vec<String>,
}

fn stage_err(scene: &str) -> impl Fn(StageError) -> PipelineError + '_ {
    move |e| PipelineError::Stage {
        stage: "export".into(),
        shard: scene.into(),
        message: e.to_string(),
    }
}

/// One exported cloud: id, kind, points, normals, instance ids, dense GCS.
type CloudRow = (
    u32,
    String,
    Vec<f32>,
    Vec<f32>,
    Vec<u32>,
    (Vec<f32>, Vec<u8>),
);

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
    let mut rejected_scenes = Vec::new();
    engine.with_inputs(recipe, |inputs| -> Result<(), PipelineError> {
        for scene in &scenes {
            let err = stage_err(scene);
            // The scene's split and tag are columns of its `scenes` row (null without a
            // `splits` stage: every scene is then `all`).
            let b = inputs
                .read(graspforge_stages::names::SCENES, scene, ss::SCENES)
                .map_err(&err)?;
            // A scene `scenes` rejected (it never settled) has no row: no clouds, no labels.
            let Some(b) = b.iter().find(|b| b.num_rows() > 0) else {
                rejected_scenes.push(scene.clone());
                continue;
            };
            let r = Rows::new(ss::SCENES, b);
            let split = r.opt_str("split", 0).map_err(&err)?;
            let tag = r.opt_str("tag", 0).map_err(&err)?;
            let (split, tag) = (
                split.unwrap_or_else(|| "all".to_string()),
                tag.unwrap_or_else(|| "similar".to_string()),
            );
            let t = scene_targets(inputs, scene).map_err(&err)?;
            let mut rows: Vec<CloudRow> = Vec::new();
            // One cloud rebuilt at a time; only its sampled points are kept.
            let clouds = SceneClouds::open(inputs, scene, Which::All).map_err(&err)?;
            for m in &clouds.clouds {
                let id = m.cloud_id;
                let c = clouds.points(id).map_err(&err)?;
                let keep = subsample(
                    c.len(),
                    points,
                    derive_seed(recipe.seed, "export", &format!("{scene}/{id}")),
                );
                let pick = |v: &[f32]| -> Vec<f32> {
                    keep.iter()
                        .flat_map(|&k| v[3 * k..3 * k + 3].to_vec())
                        .collect()
                };
                let (p, nn) = (pick(&c.points), pick(&c.normals));
                let ids: Vec<u32> = keep.iter().map(|&k| c.instance_ids[k]).collect();
                let g = dense_gcs(&p, &ids, &t);
                rows.push((id, m.kind.clone(), p, nn, ids, g));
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
                    rep(&|| lists::<UInt32Type>((0..n).map(|_| t.approach.centre.as_slice()))),
                )?
                .array(
                    "approach_class",
                    rep(&|| lists::<UInt16Type>((0..n).map(|_| t.approach.class.as_slice()))),
                )?
                .array(
                    "approach_score",
                    rep(&|| lists::<Float32Type>((0..n).map(|_| t.approach.score.as_slice()))),
                )?
                .array(
                    "approach_binary",
                    rep(&|| lists::<UInt8Type>((0..n).map(|_| t.approach.binary.as_slice()))),
                )?
                .array(
                    "approach_known",
                    rep(&|| lists::<UInt8Type>((0..n).map(|_| t.approach.known.as_slice()))),
                )?
                .array(
                    "grasp_centre",
                    rep(&|| lists::<UInt32Type>((0..n).map(|_| t.grasp.centre.as_slice()))),
                )?
                .array(
                    "grasp_class",
                    rep(&|| lists::<UInt16Type>((0..n).map(|_| t.grasp.class.as_slice()))),
                )?
                .array(
                    "grasp_angle",
                    rep(&|| lists::<UInt8Type>((0..n).map(|_| t.grasp.angle.as_slice()))),
                )?
                .array(
                    "grasp_depth",
                    rep(&|| lists::<UInt8Type>((0..n).map(|_| t.grasp.depth.as_slice()))),
                )?
                .array(
                    "grasp_igs",
                    rep(&|| lists::<UInt8Type>((0..n).map(|_| t.grasp.igs.as_slice()))),
                )?
                .array(
                    "grasp_known",
                    rep(&|| lists::<UInt8Type>((0..n).map(|_| t.grasp.known.as_slice()))),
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
        rejected_scenes,
    })
}
