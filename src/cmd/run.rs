use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Result;
use clap::Args;
use graspforge_pipeline::Registry;
use graspforge_pipeline::engine::{Engine, RunOptions, Worker};
use graspforge_pipeline::parquet_io::Layout;

use super::*;

/// The arguments of `graspforge run` (its help text is on `Command` in main.rs).
#[derive(Args)]
pub struct RunArgs {
    pub recipe: PathBuf,
    /// Store folder (or memory://); default: the recipe's `store`, else ./graspforge-store.
    #[arg(long)]
    pub store: Option<String>,
    /// Override a parameter: STAGE.PARAM=VALUE (VALUE is TOML; bare words are strings).
    #[arg(long = "set", value_name = "STAGE.PARAM=VALUE")]
    pub sets: Vec<String>,
    /// Run only this stage and the stages it reads.
    #[arg(long)]
    pub until: Option<String>,
    /// Worker threads (default: one per core). Never changes the output.
    #[arg(long, default_value_t = 0)]
    pub threads: usize,
    /// Rows per Parquet row group (layout only: not part of any key).
    #[arg(long, default_value_t = Layout::default().row_group_rows)]
    pub row_group_rows: usize,
    /// Re-check the checksums of every committed shard the run would reuse; a shard with a
    /// missing or corrupt file gets a tombstone and is rebuilt (byte-identical, new files).
    #[arg(long)]
    pub verify_inputs: bool,
    /// Be worker I of N (0 ≤ I < N): build the shards at positions I, I+N, I+2N, … of each
    /// stage's plan, and wait for the upstream shards other workers build. N workers started
    /// together on one store finish the recipe with no coordinator (docs/cluster.md).
    #[arg(long, value_name = "I/N")]
    pub worker: Option<String>,
    /// Seconds to wait for upstream shards other workers have not committed yet (default:
    /// 86400 with --worker, 0 without).
    #[arg(long, value_name = "SECS")]
    pub wait: Option<u64>,
    /// No progress bars.
    #[arg(long)]
    pub quiet: bool,
    /// Print the run report as JSON.
    #[arg(long)]
    pub json: bool,
}

pub fn run(a: RunArgs, registry: Registry) -> Result<ExitCode> {
    let RunArgs {
        recipe,
        store,
        sets,
        until,
        threads,
        row_group_rows,
        verify_inputs,
        worker,
        wait,
        quiet,
        json,
    } = a;
    let worker = match &worker {
        Some(w) => Worker::parse(w)?,
        None => Worker::ALONE,
    };
    let wait =
        std::time::Duration::from_secs(wait.unwrap_or(if worker.count > 1 { 86_400 } else { 0 }));
    let (mut r, recipe_store) = load_recipe(&recipe, &sets, &registry)?;
    if let Some(u) = &until {
        r = r.until(u, &registry)?;
    }
    let store = open_store(store, recipe_store)?;
    let engine = Engine::new(store, registry);
    if !json {
        println!("store: {}", engine.store.description());
        if worker.count > 1 {
            println!("worker {worker}");
        }
    }
    let opts = RunOptions {
        threads,
        quiet,
        layout: Layout {
            row_group_rows,
            ..Layout::default()
        },
        verify_inputs,
        worker,
        wait,
    };
    let report = engine.run(&r, &opts)?;
    if json {
        print_json(&report);
    } else {
        if verify_inputs {
            println!(
                "verified {} committed files before reuse; {} damaged shard{} rebuilt",
                report.verified_files,
                report.rebuilt_damaged.len(),
                if report.rebuilt_damaged.len() == 1 {
                    ""
                } else {
                    "s"
                }
            );
            for p in &report.rebuilt_damaged {
                println!("  rebuilt {}: {}", p.path, p.problem);
            }
        }
        for s in &report.stages {
            println!(
                "{:>10}: {} planned, {} cached, {} built{}, {} failed{}{} in {:.1}s",
                s.stage,
                s.planned,
                s.cached,
                s.built,
                if s.raced > 0 {
                    format!(" ({} committed by another run first)", s.raced)
                } else {
                    String::new()
                },
                s.failed.len(),
                if s.other_workers > 0 || s.waited_seconds > 0.0 {
                    format!(
                        ", {} left to other workers, {:.1}s waiting for theirs",
                        s.other_workers, s.waited_seconds
                    )
                } else {
                    String::new()
                },
                if s.blocked > 0 {
                    format!(", {} blocked by missing upstream shards", s.blocked)
                } else {
                    String::new()
                },
                s.wall_seconds
            );
            if s.rejects > 0 {
                let by: Vec<String> = s
                    .rejects_by_reason
                    .iter()
                    .map(|(k, v)| format!("{k}: {v}"))
                    .collect();
                println!(
                    "{:>10}  {} rejects ({}); see table `rejects`",
                    "",
                    s.rejects,
                    by.join(", ")
                );
            }
            for f in &s.failed {
                println!("{:>10}  FAILED {}: {}", "", f.shard_id, f.error);
            }
        }
    }
    if report.failed() {
        return Ok(ExitCode::from(1));
    }
    // An object set of which nothing was accepted is not a dataset: fail with the reasons.
    let objects = graspforge_stages::names::OBJECTS;
    if let Some(st) = engine
        .status(&r)?
        .stages
        .iter()
        .find(|s| s.stage == objects)
        && st.planned > 0
        && st.committed == st.planned
        && st.rows.get(objects).copied().unwrap_or(0) == 0
    {
        let why = report
            .stages
            .iter()
            .find(|s| s.stage == objects)
            .map(|s| {
                s.rejects_by_reason
                    .iter()
                    .map(|(k, v)| format!("{k}: {v}"))
                    .collect::<Vec<_>>()
                    .join(", ")
            })
            .unwrap_or_default();
        eprintln!(
            "error: none of the {} objects was accepted ({}); see table `rejects` of stage objects",
            st.planned,
            if why.is_empty() {
                "rejected earlier".to_string()
            } else {
                why
            }
        );
        return Ok(ExitCode::from(1));
    }
    Ok(ExitCode::SUCCESS)
}
