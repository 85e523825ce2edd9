use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::{Context, Result};
use clap::Args;
use graspforge_pipeline::{PipelineError, Registry};

use graspforge_stages::trial::Procedure;

use super::*;

/// The arguments of `graspforge render-scene` (its help text is on `Command` in main.rs).
#[derive(Args)]
pub struct RenderSceneArgs {
    #[arg(long)]
    pub store: Option<String>,
    /// Recipe (default: the last run's).
    #[arg(long)]
    pub recipe: Option<PathBuf>,
    /// Scene id (scenes.scene_id, e.g. 0000).
    #[arg(long)]
    pub scene: String,
    /// View id (views.view_id; 0 is the first multi-view camera).
    #[arg(long, default_value_t = 0)]
    pub view: u32,
    /// Rescale the view's resolution.
    #[arg(long, default_value_t = 1.0)]
    pub scale: f32,
    #[arg(long)]
    pub out: PathBuf,
}

pub fn render_scene(a: RenderSceneArgs, registry: Registry) -> Result<ExitCode> {
    let RenderSceneArgs {
        store,
        recipe,
        scene,
        view,
        scale,
        out,
    } = a;
    let (engine, r) = engine_and_recipe(store, recipe.as_deref(), registry)?;
    let png = graspforge_stages::render_scene_png(&engine, &r, &scene, view, scale)?;
    std::fs::write(&out, png).with_context(|| format!("writing {}", out.display()))?;
    println!(
        "wrote {} (scene {scene}, view {view}: depth | instances)",
        out.display()
    );
    Ok(ExitCode::SUCCESS)
}

/// The arguments of `graspforge replay` (its help text is on `Command` in main.rs).
#[derive(Args)]
pub struct ReplayArgs {
    /// Scene id (e.g. 0000).
    pub scene: String,
    /// Candidate key `instance:centre:direction:angle:depth` (as in `simulations`).
    pub candidate: String,
    #[arg(long)]
    pub store: Option<String>,
    /// Recipe (default: the last run's).
    #[arg(long)]
    pub recipe: Option<PathBuf>,
    /// Which procedure to replay.
    #[arg(long, value_enum, default_value_t = Procedure::Tug)]
    pub procedure: Procedure,
    /// A frame every this many physics steps.
    #[arg(long, default_value_t = 6)]
    pub every: u32,
    #[arg(long, default_value_t = 320)]
    pub width: u32,
    #[arg(long, default_value_t = 240)]
    pub height: u32,
    /// Folder for frame-NNNN.png and filmstrip.png.
    #[arg(long)]
    pub out: PathBuf,
}

pub fn replay(a: ReplayArgs, registry: Registry) -> Result<ExitCode> {
    let ReplayArgs {
        scene,
        candidate,
        store,
        recipe,
        procedure,
        every,
        width,
        height,
        out,
    } = a;
    use graspforge_stages::replay;
    let key = replay::parse_key(&candidate).ok_or_else(|| {
        PipelineError::Usage(format!(
            "candidate {candidate:?}: expected instance:centre:direction:angle:depth, e.g. 3:17:0:5:2"
        ))
    })?;
    let proc_ = procedure;
    let (engine, r) = engine_and_recipe(store, recipe.as_deref(), registry)?;
    let (result, rec) =
        replay::replay_from_store(&engine, &r, &scene, key, proc_, (width, height, every))?;
    std::fs::create_dir_all(&out).with_context(|| format!("creating {}", out.display()))?;
    for (i, f) in rec.frames.iter().enumerate() {
        let path = out.join(format!("frame-{i:04}.png"));
        std::fs::write(&path, replay::frame_png(f, width, height)?)
            .with_context(|| format!("writing {}", path.display()))?;
    }
    // A dozen frames spread over the trial, always with the last.
    let n = rec.frames.len();
    let picks: Vec<&replay::Frame> = (0..12.min(n))
        .map(|i| &rec.frames[if n <= 12 { i } else { i * (n - 1) / 11 }])
        .collect();
    let strip = out.join("filmstrip.png");
    std::fs::write(&strip, replay::filmstrip(&picks, width, height, 4)?)
        .with_context(|| format!("writing {}", strip.display()))?;
    println!(
        "scene {scene}, candidate {candidate}, {}: {} after {} steps ({:.2} s); target height change {:+.3} m, closing displacement {:.3} m, others moved up to {:.3} m",
        proc_.name(),
        result.outcome.name(),
        result.steps,
        result.decide_time,
        result.height_change,
        result.closing_displacement,
        result.max_other_displacement
    );
    println!(
        "wrote {n} frames and {} to {}",
        strip.display(),
        out.display()
    );
    Ok(ExitCode::SUCCESS)
}

/// The arguments of `graspforge stages` (its help text is on `Command` in main.rs).
#[derive(Args)]
pub struct StagesArgs {
    #[arg(long)]
    pub json: bool,
}

pub fn stages(a: StagesArgs, registry: Registry) -> Result<ExitCode> {
    let StagesArgs { json } = a;
    let mut out = Vec::new();
    for s in registry.all() {
        let defaults = s.default_params();
        let params: Vec<serde_json::Value> = s
            .parameters()
            .iter()
            .map(|d| {
                serde_json::json!({
                    "name": d.name, "default": defaults.get(d.name), "unit": d.unit,
                    "range": d.range, "doc": d.doc,
                })
            })
            .collect();
        out.push(serde_json::json!({
            "name": s.name(), "version": s.version(), "description": s.description(),
            "inputs": s.inputs(), "tables": s.tables().iter().map(|t| t.name).collect::<Vec<_>>(),
            "params": params,
        }));
    }
    if json {
        print_json(&out);
    } else {
        for s in &out {
            println!(
                "{} (v{}): {}",
                s["name"].as_str().unwrap_or(""),
                s["version"],
                s["description"].as_str().unwrap_or("")
            );
            println!("  reads: {}   writes: {}", s["inputs"], s["tables"]);
            for p in s["params"].as_array().into_iter().flatten() {
                let unit = p["unit"].as_str().unwrap_or("");
                let range = p["range"]
                    .as_str()
                    .map(|r| format!(" (range {r})"))
                    .unwrap_or_default();
                println!(
                    "  {:<18} = {:<24} {:<8} {}{range}",
                    p["name"].as_str().unwrap_or(""),
                    p["default"].to_string(),
                    format!("[{unit}]"),
                    p["doc"].as_str().unwrap_or("")
                );
            }
        }
    }
    Ok(ExitCode::SUCCESS)
}

/// The arguments of `graspforge schemas` (its help text is on `Command` in main.rs).
#[derive(Args)]
pub struct SchemasArgs {
    #[arg(long)]
    pub json: bool,
}

pub fn schemas(a: SchemasArgs) -> Result<ExitCode> {
    let SchemasArgs { json } = a;
    if json {
        print_json(&graspforge_schemas::catalog_json());
    } else {
        print!("{}", graspforge_schemas::catalog_markdown());
    }
    Ok(ExitCode::SUCCESS)
}
