use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Result;
use clap::Args;
use graspforge_pipeline::engine::Engine;
use graspforge_pipeline::{PipelineError, Registry};

use super::*;

/// The arguments of `graspforge status` (its help text is on `Command` in main.rs).
#[derive(Args)]
pub struct StatusArgs {
    /// Recipe to compare against (default: the one the last run recorded in the store).
    pub recipe: Option<PathBuf>,
    #[arg(long)]
    pub store: Option<String>,
    #[arg(long = "set", value_name = "STAGE.PARAM=VALUE")]
    pub sets: Vec<String>,
    #[arg(long)]
    pub json: bool,
}

pub fn status(a: StatusArgs, registry: Registry) -> Result<ExitCode> {
    let StatusArgs {
        recipe,
        store,
        sets,
        json,
    } = a;
    let (r, store) = match &recipe {
        Some(path) => {
            let (r, rs) = load_recipe(path, &sets, &registry)?;
            // With a recipe, status of a store not made yet says what a run would build.
            (Some(r), open_store(store, rs)?)
        }
        None => (None, open_existing_store(store, None)?),
    };
    let engine = Engine::new(store, registry);
    let r = match r {
        Some(r) => r,
        None => {
            let Some(rec) = engine.recorded_recipe()? else {
                anyhow::bail!(PipelineError::Usage(format!(
                    "store {} has no recorded run: name a recipe (graspforge status RECIPE)",
                    engine.store.description()
                )));
            };
            rec.with_sets(&sets, &engine.registry)?
        }
    };
    let st = engine.status(&r)?;
    if json {
        print_json(&st);
    } else {
        print_status(&st);
    }
    Ok(ExitCode::SUCCESS)
}

/// The arguments of `graspforge verify` (its help text is on `Command` in main.rs).
#[derive(Args)]
pub struct VerifyArgs {
    #[arg(long)]
    pub store: Option<String>,
    #[arg(long)]
    pub json: bool,
}

pub fn verify(a: VerifyArgs, registry: Registry) -> Result<ExitCode> {
    let VerifyArgs { store, json } = a;
    let engine = Engine::new(open_existing_store(store, None)?, registry);
    let v = engine.verify()?;
    if json {
        print_json(&v);
    } else {
        println!(
            "store {}: {} commits, {} files, {} bytes checked",
            v.store, v.log_entries, v.files_checked, v.bytes_checked
        );
        for p in &v.problems {
            println!("PROBLEM {}: {}", p.path, p.problem);
        }
        if v.problems.is_empty() {
            println!("ok");
        }
    }
    Ok(if v.problems.is_empty() {
        ExitCode::SUCCESS
    } else {
        ExitCode::from(1)
    })
}

/// The arguments of `graspforge repair` (its help text is on `Command` in main.rs).
#[derive(Args)]
pub struct RepairArgs {
    #[arg(long)]
    pub store: Option<String>,
    /// Only repair the log (missing and undecodable entries); do not re-check the committed
    /// files' checksums.
    #[arg(long)]
    pub log_only: bool,
    /// Say what would be written; write nothing.
    #[arg(long)]
    pub dry_run: bool,
    #[arg(long)]
    pub json: bool,
}

pub fn repair(a: RepairArgs, registry: Registry) -> Result<ExitCode> {
    let RepairArgs {
        store,
        log_only,
        dry_run,
        json,
    } = a;
    let engine = Engine::new(open_existing_store(store, None)?, registry);
    let r = engine.repair(!log_only, dry_run)?;
    if json {
        print_json(&r);
    } else {
        for t in &r.repaired {
            let at = match t.written {
                Some(n) => format!("tombstone {n:020}"),
                None => "would write a tombstone".into(),
            };
            println!(
                "{at}: voids entry {} ({}): {}; {} file{} covered, kept",
                t.voids,
                t.kind,
                t.reason,
                t.files.len(),
                if t.files.len() == 1 { "" } else { "s" }
            );
        }
        let would = if dry_run { "would " } else { "" };
        for n in &r.restored {
            println!("{would}restore entry {n:020} from its checkpoint");
        }
        for p in &r.checkpoints_removed {
            println!("{would}remove checkpoint {p} (it fails a check; readers skip it)");
        }
        for p in &r.checkpoints_rewritten {
            println!("rewrote checkpoint {p} from the entries");
        }
        println!(
            "{} {} tombstone{}{}; the next `graspforge run` rebuilds the affected shards",
            if dry_run { "would write" } else { "wrote" },
            r.repaired.len(),
            if r.repaired.len() == 1 { "" } else { "s" },
            if log_only {
                String::new()
            } else {
                format!(" ({} committed files checked)", r.files_checked)
            }
        );
    }
    Ok(ExitCode::SUCCESS)
}

/// The arguments of `graspforge gc` (its help text is on `Command` in main.rs).
#[derive(Args)]
pub struct GcArgs {
    #[arg(long)]
    pub store: Option<String>,
    /// Keep unreferenced files younger than this many seconds: a run in progress writes its
    /// files before it commits them. The default (6 hours) is longer than any shard takes;
    /// `--grace 0` is only safe when no other process is writing to the store.
    #[arg(long, default_value_t = 6 * 3600)]
    pub grace: u64,
    #[arg(long)]
    pub dry_run: bool,
    #[arg(long)]
    pub json: bool,
}

pub fn gc(a: GcArgs, registry: Registry) -> Result<ExitCode> {
    let GcArgs {
        store,
        grace,
        dry_run,
        json,
    } = a;
    let engine = Engine::new(open_existing_store(store, None)?, registry);
    let g = engine.gc(grace, dry_run)?;
    if json {
        print_json(&g);
    } else {
        for p in &g.removed {
            println!("{} {p}", if dry_run { "would remove" } else { "removed" });
        }
        println!(
            "{} {} unreferenced files ({} bytes); kept {} younger than the grace period",
            if dry_run { "would remove" } else { "removed" },
            g.removed.len(),
            g.bytes,
            g.kept_recent
        );
        if !g.checkpoints_written.is_empty() {
            println!(
                "wrote {} missing log checkpoint{}",
                g.checkpoints_written.len(),
                if g.checkpoints_written.len() == 1 {
                    ""
                } else {
                    "s"
                }
            );
        }
    }
    Ok(ExitCode::SUCCESS)
}

/// The arguments of `graspforge tag` (its help text is on `Command` in main.rs).
#[derive(Args)]
pub struct TagArgs {
    /// Tag name (letters, digits, '.', '_', '-').
    pub name: Option<String>,
    #[arg(long)]
    pub store: Option<String>,
    /// Recipe whose shards to tag (default: the last run's).
    #[arg(long)]
    pub recipe: Option<PathBuf>,
    /// Move an existing tag.
    #[arg(long)]
    pub force: bool,
    #[arg(long)]
    pub list: bool,
    #[arg(long)]
    pub json: bool,
}

pub fn tag(a: TagArgs, registry: Registry) -> Result<ExitCode> {
    let TagArgs {
        name,
        store,
        recipe,
        force,
        list,
        json,
    } = a;
    let (r, rs) = match &recipe {
        Some(p) => {
            let (r, rs) = load_recipe(p, &[], &registry)?;
            (Some(r), rs)
        }
        None => (None, None),
    };
    let engine = Engine::new(open_existing_store(store, rs)?, registry);
    if list {
        let tags = engine.tags()?;
        if json {
            print_json(&tags);
        } else {
            for t in tags {
                let shards: usize = t.stages.values().map(Vec::len).sum();
                println!(
                    "{}\t{} shards\t{}{}",
                    t.name,
                    shards,
                    if t.complete { "complete" } else { "partial" },
                    match &t.recipe.cut {
                        Some(c) => format!(" (of a recipe cut by --until {})", c.until),
                        None => String::new(),
                    }
                );
            }
        }
        return Ok(ExitCode::SUCCESS);
    }
    let Some(name) = name else {
        anyhow::bail!(PipelineError::Usage(
            "tag: name a tag, or pass --list".into()
        ));
    };
    let r = recipe_or_recorded(&engine, r)?;
    let t = engine.tag(&name, &r, force)?;
    if json {
        print_json(&t);
    } else {
        let shards: usize = t.stages.values().map(Vec::len).sum();
        println!(
            "tagged {} : {} shards in {} stages{}",
            t.name,
            shards,
            t.stages.len(),
            if t.complete {
                ""
            } else {
                " (partial: some planned shards are not committed)"
            }
        );
        if let Some(c) = &r.cut {
            println!("{}", c.describe_last_run());
        }
    }
    Ok(ExitCode::SUCCESS)
}
