//! `infer` (grasps from a trained model on one cloud) and `eval-report` (the evaluation's
//! tables as text, JSON and charts).

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::{Context, Result, bail};
use arrow_array::{Float32Array, RecordBatch, UInt32Array};
use clap::Args;
use graspforge_evaluate::cloud::{PointCloud, read_cloud};
use graspforge_evaluate::infer::{BoxesFile, Crop, Detector, InferOptions, Policy, select_in_box};
use graspforge_evaluate::{EvalError, Grasp, GripperBoxes};
use graspforge_pipeline::engine::Engine;
use graspforge_pipeline::{InputReader, PipelineError, Registry};
use graspforge_schemas::{
    BatchBuilder, clouds as cschema, evaluations as eschema, train as tschema,
};
use graspforge_stages::arrays::fixed_f32;
use graspforge_stages::clouds::{SceneClouds, Which, camera_from_view};
use graspforge_stages::columns::Rows;
use graspforge_stages::names;

use super::*;

/// The arguments of `graspforge infer` (its help text is on `Command` in main.rs).
#[derive(Args)]
pub struct InferArgs {
    /// The store holding the trained model (a folder or `s3://bucket/prefix`), and optionally
    /// a tag of it (`STORE:TAG`); without a tag, the model of the store's last run.
    #[arg(long)]
    pub model: String,
    /// A cloud file: PLY with normals (nx, ny, nz), Parquet in the `clouds` schema, or npz
    /// with `points` and `normals` (N×3). Leave out to use --scene.
    pub cloud: Option<PathBuf>,
    /// Use a cloud of the model's store instead: its scene id ...
    #[arg(long)]
    pub scene: Option<String>,
    /// ... and cloud id (0 is the merged multi-view cloud); for a Parquet file, which row.
    #[arg(long)]
    pub cloud_id: Option<u32>,
    /// Where to write the grasps: `.parquet` (the `grasps` table) or `.json`.
    #[arg(long)]
    pub out: PathBuf,
    /// Box prompt `x0,y0,x1,y1` (pixels) in the image of --view: only grasps on the points
    /// inside it are returned.
    #[arg(long = "box", value_name = "X0,Y0,X1,Y1")]
    pub bbox: Option<String>,
    /// The view of the box prompt: `SCENE:VIEW` of the model's store (views.view_id).
    #[arg(long)]
    pub view: Option<String>,
    /// Text prompt: its boxes come from --boxes-from, a detector's JSON output
    /// (`{"prompt": [[x0, y0, x1, y1], ...]}`); graspforge runs no detector itself.
    #[arg(long)]
    pub prompt: Option<String>,
    #[arg(long)]
    pub boxes_from: Option<String>,
    /// Keep at most this many grasps (best first).
    #[arg(long)]
    pub top: Option<usize>,
    /// Gripper for the collision check (default: the one the model's recipe checked with).
    #[arg(long)]
    pub gripper: Option<String>,
    /// Drop grasps scoring below this.
    #[arg(long, default_value_t = 0.2)]
    pub min_score: f32,
    /// NMS thresholds: translation (m) and rotation (degrees).
    #[arg(long, default_value_t = 0.02)]
    pub nms_translation: f32,
    #[arg(long, default_value_t = 30.0)]
    pub nms_rotation_deg: f32,
    /// Seeds come from this top fraction of points by predicted affordance.
    #[arg(long, default_value_t = 0.5)]
    pub seed_fraction: f32,
    /// Approach classes decoded per seed.
    #[arg(long, default_value_t = 1)]
    pub approaches_per_seed: usize,
    /// Angle × depth cells decoded per seed and class (the best ones).
    #[arg(long, default_value_t = 1)]
    pub cells_per_seed: usize,
    /// Drop a grasp with more than this many cloud points inside its fingers or base.
    #[arg(long, default_value_t = 0)]
    pub collision_tolerance: usize,
    /// Height of the table plane in the cloud's frame (the crop keeps the clutter above it).
    #[arg(long, default_value_t = 0.0)]
    pub table_z: f32,
    /// Feed the whole cloud to the network, uncropped.
    #[arg(long)]
    pub no_crop: bool,
    /// Seed of the point sampling.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    #[arg(long)]
    pub json: bool,
}

fn usage(m: impl std::fmt::Display) -> anyhow::Error {
    anyhow::Error::new(PipelineError::Usage(m.to_string()))
}

/// A bad cloud file or prompt is bad usage (exit 2), named by the error.
fn eval_err(e: EvalError) -> anyhow::Error {
    match e {
        EvalError::Input { .. } => usage(e),
        other => anyhow::Error::new(other),
    }
}

/// `STORE[:TAG]`: the store's engine and the snapshot the model is read from.
fn model_source(
    spec: &str,
    registry: Registry,
) -> Result<(Engine, graspforge_pipeline::engine::Snapshot)> {
    // The tag follows the last ':' after any `scheme://` (`s3://bucket/prefix:v1`).
    let after_scheme = spec.find("://").map_or(0, |i| i + 3);
    let (path, tag) = match spec[after_scheme..].rfind(':') {
        Some(i) if !std::path::Path::new(spec).exists() => {
            let i = after_scheme + i;
            (&spec[..i], Some(&spec[i + 1..]))
        }
        _ => (spec, None),
    };
    let engine = Engine::new(open_existing_store(Some(path.to_string()), None)?, registry);
    let snap = match tag {
        Some(t) => engine.snapshot(Some(t), None)?,
        None => {
            let r = recipe_or_recorded(&engine, None)?;
            engine.snapshot(None, Some(&r))?
        }
    };
    if !snap
        .shards
        .get(names::TRAIN)
        .is_some_and(|m| m.contains_key("model"))
    {
        bail!(usage(format!(
            "{spec}: no committed `train` model in {}",
            snap.label
        )));
    }
    Ok((engine, snap))
}

fn store_cloud(r: &dyn InputReader, scene: &str, id: u32) -> Result<PointCloud> {
    let clouds = SceneClouds::open(r, scene, Which::All)?;
    if clouds.meta(id).is_none() {
        bail!(usage(format!("clouds/{scene}: no cloud_id {id}")))
    }
    let c = clouds.points(id)?;
    Ok(PointCloud {
        points: c.points,
        normals: c.normals,
        instances: Some(c.instance_ids),
    })
}

fn store_view(
    r: &dyn InputReader,
    spec: &str,
) -> Result<graspforge_stages::common::camera::Camera> {
    let (scene, view) = spec
        .split_once(':')
        .and_then(|(s, v)| Some((s, v.parse::<u32>().ok()?)))
        .ok_or_else(|| usage(format!("--view {spec}: expected SCENE:VIEW, e.g. 0003:6")))?;
    for b in r.read(names::CLOUDS, scene, cschema::VIEWS)? {
        let rows = Rows::new(cschema::VIEWS, &b);
        for i in 0..rows.len() {
            if rows.u32("view_id", i)? == view {
                return Ok(camera_from_view(&rows, i)?);
            }
        }
    }
    bail!(usage(format!(
        "--view {spec}: scene {scene} has no view {view}"
    )))
}

fn parse_box(s: &str) -> Result<[f32; 4]> {
    let v: Vec<f32> = s
        .split(',')
        .map(|x| x.trim().parse::<f32>())
        .collect::<std::result::Result<_, _>>()
        .map_err(|_| usage(format!("--box {s}: expected four numbers x0,y0,x1,y1")))?;
    match v[..] {
        [x0, y0, x1, y1] if x0 < x1 && y0 < y1 => Ok([x0, y0, x1, y1]),
        _ => bail!(usage(format!(
            "--box {s}: expected x0,y0,x1,y1 with x0 < x1 and y0 < y1"
        ))),
    }
}

fn grasps_batch(grasps: &[Grasp]) -> Result<RecordBatch> {
    let f = |g: fn(&Grasp) -> f32| Float32Array::from_iter_values(grasps.iter().map(g));
    Ok(BatchBuilder::new(&eschema::grasps())
        .col(
            "rank",
            UInt32Array::from_iter_values(0..grasps.len() as u32),
        )?
        .col("score", f(|g| g.score))?
        .array(
            "position",
            fixed_f32(grasps.iter().map(|g| g.position.as_slice()), 3),
        )?
        .array(
            "orientation",
            fixed_f32(grasps.iter().map(|g| g.orientation.as_slice()), 4),
        )?
        .array(
            "approach",
            fixed_f32(grasps.iter().map(|g| g.approach.as_slice()), 3),
        )?
        .col("angle", f(|g| g.angle))?
        .col("depth", f(|g| g.depth))?
        .array(
            "centre",
            fixed_f32(grasps.iter().map(|g| g.centre.as_slice()), 3),
        )?
        .col(
            "point_index",
            UInt32Array::from_iter_values(grasps.iter().map(|g| g.point)),
        )?
        .finish()?)
}

pub fn infer(a: InferArgs, registry: Registry) -> Result<ExitCode> {
    let (engine, snap) = model_source(&a.model, registry)?;
    let gripper = match &a.gripper {
        Some(g) => g.clone(),
        None => graspforge_stages::inputs::recipe_gripper(
            snap.recipe.stages.iter().map(|(n, v)| (n.as_str(), v)),
        )
        .unwrap_or_else(|_| "fetch".into()),
    };
    // The depth grid the model's labels were made on (`candidates`'), for decoding.
    let grid: graspforge_stages::candidates::CandidatesParams = snap
        .recipe
        .stages
        .get(names::CANDIDATES)
        .map(|v| serde_json::from_value(v.clone()))
        .transpose()
        .map_err(|e| usage(format!("the model's recipe: candidates: {e}")))?
        .unwrap_or_default();
    let out_kind = match a.out.extension().and_then(|e| e.to_str()) {
        Some("parquet") => "parquet",
        Some("json") => "json",
        _ => bail!(usage(format!(
            "--out {}: must end in .parquet or .json",
            a.out.display()
        ))),
    };
    let (model, cloud, cam) = engine.with_snapshot_inputs(&snap, |r| -> Result<_> {
        let model = graspforge_train::load_trained(
            &r.read(names::TRAIN, "model", tschema::MODEL_CONFIG)?,
            &r.read(names::TRAIN, "model", tschema::MODEL_WEIGHTS)?,
            &burn_device(),
        )?;
        let cloud = match (&a.cloud, &a.scene) {
            (Some(path), None) => read_cloud(path, a.cloud_id).map_err(eval_err)?,
            (None, Some(scene)) => {
                let c = store_cloud(r, scene, a.cloud_id.unwrap_or(0))?;
                c.check(&format!("clouds/{scene}")).map_err(eval_err)?;
                c
            }
            _ => bail!(usage(
                "give a cloud file or --scene (with --cloud-id), not both"
            )),
        };
        let cam = a.view.as_deref().map(|v| store_view(r, v)).transpose()?;
        Ok((model, cloud, cam))
    })??;
    let g = graspforge_datasets::gripper::Gripper::load(&gripper).map_err(usage)?;
    let boxes = GripperBoxes::from_gripper(&g)?;
    let opts = InferOptions {
        crop: match (a.no_crop, model.examples.crop_margin) {
            (false, Some(margin)) => Crop::AboveTable {
                table_z: a.table_z,
                margin,
            },
            _ => Crop::None,
        },
        seed_fraction: a.seed_fraction.clamp(0.0, 1.0),
        approaches_per_seed: a.approaches_per_seed.max(1),
        cells_per_seed: a.cells_per_seed.max(1),
        collision_tolerance: a.collision_tolerance,
        nms_translation: a.nms_translation,
        nms_rotation_deg: a.nms_rotation_deg,
        min_score: a.min_score,
        depth_min: grid.depth_min as f32,
        depth_step: grid.depth_step as f32,
    };
    let boxes_px: Vec<[f32; 4]> = match (&a.bbox, &a.prompt) {
        (Some(b), None) => vec![parse_box(b)?],
        (None, Some(p)) => {
            let file = a.boxes_from.as_deref().ok_or_else(|| {
                usage("--prompt needs --boxes-from: graspforge ships no text detector")
            })?;
            let cam = cam
                .as_ref()
                .ok_or_else(|| usage("--prompt needs --view SCENE:VIEW"))?;
            BoxesFile::load(file)
                .and_then(|d| d.detect(cam, p))
                .map_err(eval_err)?
        }
        (None, None) => Vec::new(),
        (Some(_), Some(_)) => bail!(usage("give --box or --prompt, not both")),
    };
    let allowed: Option<Vec<bool>> = if boxes_px.is_empty() {
        None
    } else {
        let cam = cam
            .as_ref()
            .ok_or_else(|| usage("--box needs --view SCENE:VIEW"))?;
        let mut sel = vec![false; cloud.len()];
        for b in &boxes_px {
            for (s, x) in sel
                .iter_mut()
                .zip(select_in_box(cam, &cloud, *b, 4.0, 0.01))
            {
                *s |= x;
            }
        }
        if !sel.iter().any(|x| *x) {
            bail!(usage("the prompt's box holds no point of the cloud"));
        }
        Some(sel)
    };
    let policy = Policy { model, boxes, opts };
    let mut grasps = policy.grasps(&cloud, allowed.as_deref(), a.seed);
    if let Some(k) = a.top {
        grasps.truncate(k);
    }
    match out_kind {
        "json" => std::fs::write(&a.out, serde_json::to_string_pretty(&grasps)?)
            .with_context(|| format!("writing {}", a.out.display()))?,
        _ => {
            let b = grasps_batch(&grasps)?;
            let bytes = graspforge_pipeline::parquet_io::encode(
                &eschema::grasps(),
                &[b],
                &graspforge_pipeline::parquet_io::FileMeta {
                    stage: "infer",
                    shard_id: "",
                    shard_key: "",
                },
                Default::default(),
            )?;
            std::fs::write(&a.out, bytes)
                .with_context(|| format!("writing {}", a.out.display()))?;
        }
    }
    if a.json {
        print_json(&serde_json::json!({
            "grasps": grasps.len(),
            "points": cloud.len(),
            "out": a.out.display().to_string(),
            "best_score": grasps.first().map(|g| g.score),
        }));
    } else {
        println!(
            "{} grasps from {} points{} → {}",
            grasps.len(),
            cloud.len(),
            if allowed.is_some() {
                " (box prompt)"
            } else {
                ""
            },
            a.out.display()
        );
        for (i, g) in grasps.iter().take(5).enumerate() {
            println!(
                "  #{i}: score {:.3} at ({:.3}, {:.3}, {:.3}), approach ({:.2}, {:.2}, {:.2})",
                g.score,
                g.position[0],
                g.position[1],
                g.position[2],
                g.approach[0],
                g.approach[1],
                g.approach[2]
            );
        }
    }
    Ok(ExitCode::SUCCESS)
}

fn burn_device() -> burn::prelude::Device {
    burn::prelude::Device::flex()
}

pub fn eval_report(a: ReportArgs, registry: Registry) -> Result<ExitCode> {
    use graspforge_analysis::evaluation;
    report_command(
        a,
        registry,
        evaluation::report,
        evaluation::write_plots,
        evaluation::render_text,
        "evaluation charts",
    )
}
