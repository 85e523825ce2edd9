use std::collections::BTreeMap;
use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::{Context, Result};
use clap::Args;
use graspforge_pipeline::engine::Engine;
use graspforge_pipeline::{PipelineError, Registry};

use graspforge_stages::trial::Procedure;

use super::*;

/// The arguments of `graspforge audit` (its help text is on `Command` in main.rs).
#[derive(Args)]
pub struct AuditArgs {
    #[arg(long)]
    pub store: Option<String>,
    /// Recipe (default: the last run's).
    #[arg(long)]
    pub recipe: Option<PathBuf>,
    /// Which simulated label to rate.
    #[arg(long, value_enum, default_value_t = Procedure::Tug)]
    pub label: Procedure,
    /// Label robustness: re-run this many sampled trials from a pose moved 1 mm and
    /// turned 1° (0 = skip).
    #[arg(long, default_value_t = 200)]
    pub robustness: usize,
    /// Flag an object whose labels flip more often than this under that perturbation.
    #[arg(long, default_value_t = 0.25)]
    pub flip_threshold: f64,
    /// Also write an HTML report with PNG plots to this folder (index.html).
    #[arg(long)]
    pub html: Option<PathBuf>,
    #[arg(long)]
    pub json: bool,
}

pub fn audit(a: AuditArgs, registry: Registry) -> Result<ExitCode> {
    let AuditArgs {
        store,
        recipe,
        label,
        robustness,
        flip_threshold,
        html,
        json,
    } = a;
    let (engine, r) = engine_and_recipe(store, recipe.as_deref(), registry)?;
    let check = graspforge_analysis::audit::RobustnessCheck {
        samples: robustness,
        threshold: flip_threshold,
    };
    let a = graspforge_analysis::audit::audit(&engine, &r, label.name(), check)?;
    if json {
        print_json(&a);
    } else {
        print!("{}", graspforge_analysis::audit::render_text(&a));
    }
    if let Some(dir) = &html {
        let path = graspforge_analysis::report::write_html(&a, dir)
            .map_err(|m| anyhow::anyhow!("writing the HTML report: {m}"))?;
        if !json {
            println!("\nwrote {}", path.display());
        }
    }
    Ok(ExitCode::SUCCESS)
}

/// The arguments of `graspforge diff` (its help text is on `Command` in main.rs).
#[derive(Args)]
pub struct DiffArgs {
    pub a: String,
    pub b: String,
    #[arg(long)]
    pub store: Option<String>,
    /// Write the changed trials to this Parquet file (schema `trial_changes`).
    #[arg(long)]
    pub changes: Option<PathBuf>,
    #[arg(long)]
    pub json: bool,
}

pub fn diff(a: DiffArgs, registry: Registry) -> Result<ExitCode> {
    let DiffArgs {
        a,
        b,
        store,
        changes,
        json,
    } = a;
    use graspforge_analysis::diff;
    let home = Engine::new(open_existing_store(store, None)?, registry.clone());
    let tags: Vec<String> = home.tags()?.into_iter().map(|t| t.name).collect();
    // A tag of the store, or another store's current state.
    let open = |x: &str| -> Result<(Engine, bool)> {
        if tags.iter().any(|t| t == x) {
            return Ok((Engine::new(home.store.clone(), registry.clone()), true));
        }
        if x.contains("://") || std::path::Path::new(x).join("_log").is_dir() {
            return Ok((
                Engine::new(open_existing_store(Some(x.into()), None)?, registry.clone()),
                false,
            ));
        }
        anyhow::bail!(PipelineError::Usage(format!(
            "{x}: neither a tag of {} ({}) nor a store",
            home.store.description(),
            if tags.is_empty() {
                "it has none".into()
            } else {
                tags.join(", ")
            }
        )))
    };
    let (ea, ta) = open(&a)?;
    let (eb, tb) = open(&b)?;
    let snap =
        |e: &Engine, x: &str, is_tag: bool| -> Result<graspforge_pipeline::engine::Snapshot> {
            if is_tag {
                Ok(e.snapshot(Some(x), None)?)
            } else {
                let r = recipe_or_recorded(e, None)?;
                Ok(e.snapshot(None, Some(&r))?)
            }
        };
    let sa = diff::Side {
        snapshot: snap(&ea, &a, ta)?,
        engine: &ea,
    };
    let sb = diff::Side {
        snapshot: snap(&eb, &b, tb)?,
        engine: &eb,
    };
    let rep = diff::diff(&sa, &sb)?;
    if let Some(path) = &changes {
        std::fs::write(path, diff::changes_parquet(&rep)?)
            .with_context(|| format!("writing {}", path.display()))?;
    }
    if json {
        print_json(&rep);
    } else {
        print!("{}", diff::render_text(&rep));
        if let Some(path) = &changes {
            println!(
                "\nwrote {} changed trials to {}",
                rep.changes.len(),
                path.display()
            );
        }
    }
    Ok(ExitCode::SUCCESS)
}

/// The arguments of `graspforge export` (its help text is on `Command` in main.rs).
#[derive(Args)]
pub struct ExportArgs {
    /// Output folder (OUT/split=<split>/scene-<id>.parquet).
    #[arg(long)]
    pub training: PathBuf,
    /// Points per cloud (a seeded uniform subset; clouds with fewer keep all).
    #[arg(long, default_value_t = 40_000)]
    pub points: usize,
    #[arg(long)]
    pub store: Option<String>,
    /// Recipe (default: the last run's).
    #[arg(long)]
    pub recipe: Option<PathBuf>,
    /// Replace a previous export in the folder (its `split=*` folders); without it, a folder
    /// that is not empty is refused, so stale files never mix with new ones.
    #[arg(long)]
    pub force: bool,
    #[arg(long)]
    pub json: bool,
}

/// Make `out` ready for an export: refuse a non-empty folder unless `force`, which removes
/// only a previous export's `split=*` folders (anything else there is left alone and refused).
fn prepare_export_folder(out: &std::path::Path, force: bool) -> Result<()> {
    let Ok(entries) = std::fs::read_dir(out) else {
        return Ok(()); // not there yet: export creates it
    };
    let names: Vec<std::path::PathBuf> = entries.flatten().map(|e| e.path()).collect();
    if names.is_empty() {
        return Ok(());
    }
    let is_split = |p: &std::path::Path| {
        p.is_dir()
            && p.file_name()
                .and_then(|n| n.to_str())
                .is_some_and(|n| n.starts_with("split="))
    };
    if !force {
        anyhow::bail!(PipelineError::Usage(format!(
            "{}: not empty; pass --force to replace a previous export there",
            out.display()
        )));
    }
    if let Some(other) = names.iter().find(|p| !is_split(p)) {
        anyhow::bail!(PipelineError::Usage(format!(
            "{}: holds {}, which is not an export's; not touching it",
            out.display(),
            other.display()
        )));
    }
    for p in names {
        std::fs::remove_dir_all(&p).with_context(|| format!("removing {}", p.display()))?;
    }
    Ok(())
}

pub fn export(a: ExportArgs, registry: Registry) -> Result<ExitCode> {
    let ExportArgs {
        training,
        points,
        store,
        recipe,
        force,
        json,
    } = a;
    let (engine, r) = engine_and_recipe(store, recipe.as_deref(), registry)?;
    prepare_export_folder(&training, force)?;
    let rep = graspforge_analysis::export::export_training(&engine, &r, &training, points)?;
    if json {
        print_json(&rep);
    } else {
        let mut by: BTreeMap<&str, (usize, usize, u64)> = BTreeMap::new();
        for f in &rep.files {
            let e = by.entry(f.split.as_str()).or_default();
            e.0 += 1;
            e.1 += f.rows;
            e.2 += f.bytes;
        }
        for (split, (files, rows, bytes)) in by {
            println!(
                "{split}: {rows} clouds in {files} files, {:.1} MB",
                bytes as f64 / 1e6
            );
        }
        println!(
            "wrote {} (at most {} points per cloud)",
            rep.out, rep.points
        );
        if !rep.rejected_scenes.is_empty() {
            println!(
                "skipped {} scenes that `scenes` rejected (see its rejects table): {}",
                rep.rejected_scenes.len(),
                rep.rejected_scenes.join(", ")
            );
        }
    }
    Ok(ExitCode::SUCCESS)
}

pub fn train_report(a: ReportArgs, registry: Registry) -> Result<ExitCode> {
    use graspforge_analysis::training;
    report_command(
        a,
        registry,
        training::report,
        training::write_plots,
        training::render_text,
        "learning curves",
    )
}

#[derive(clap::Args)]
pub struct TimingArgs {
    #[command(flatten)]
    pub report: ReportArgs,
    /// Project the recipe to this many scenes.
    #[arg(long, default_value_t = 500)]
    pub scenes: usize,
    /// ... on this many cores (workers).
    #[arg(long, default_value_t = 2)]
    pub cores: usize,
    /// Project at this speed too: the speed probe's ms a trial (the run's own figure is in
    /// the report; `scripts/bench.sh --only trials` times the same workload as "ours").
    #[arg(long, value_name = "MS")]
    pub probe_ms: Option<f64>,
    /// Say how slow the probe may be for the projection to meet this many hours.
    #[arg(long, value_name = "HOURS")]
    pub goal_hours: Option<f64>,
}

pub fn timing_report(a: TimingArgs, registry: Registry) -> Result<ExitCode> {
    use graspforge_analysis::timing;
    let (scenes, cores) = (a.scenes, a.cores.max(1));
    for (flag, v) in [("--probe-ms", a.probe_ms), ("--goal-hours", a.goal_hours)] {
        if let Some(v) = v
            && !(v.is_finite() && v > 0.0)
        {
            anyhow::bail!(PipelineError::Usage(format!(
                "{flag} must be a positive number, not {v}"
            )));
        }
    }
    let query = timing::SpeedQuery {
        probe_ms: a.probe_ms,
        goal_hours: a.goal_hours,
    };
    report_command(
        a.report,
        registry,
        |e, r| timing::timing(e, r, scenes, cores, query),
        |rep, dir| timing::draw(rep, dir).map(|_| ()),
        timing::render_text,
        "timing chart",
    )
}
