//! The subcommands, by family: `run`; the store (`status`, `verify`, `gc`, `tag`); looking
//! at data (`render-scene`, `replay`, `stages`, `schemas`); the label analysis (`audit`,
//! `diff`, `export`). This module holds what several of them share.

use std::collections::BTreeMap;

use anyhow::{Context, Result};
use graspforge_pipeline::engine::{Engine, StatusReport};
use graspforge_pipeline::log::Log;
use graspforge_pipeline::{PipelineError, Recipe, RecipeFile, Registry, Store};

pub mod analysis;
pub mod eval;
pub mod look;
pub mod run;
pub mod store;

const DEFAULT_STORE: &str = "graspforge-store";

/// Every stage: the dataset's (`graspforge_stages`), `train`, `evaluate` and `eval_summary`.
pub fn registry() -> Registry {
    let mut r = graspforge_analysis::registry();
    r.register(graspforge_pipeline::boxed(graspforge_train::Train));
    r.register(graspforge_pipeline::boxed(graspforge_evaluate::Evaluate));
    r.register(graspforge_pipeline::boxed(graspforge_evaluate::EvalSummary));
    r
}

pub fn load_recipe(
    path: &std::path::Path,
    sets: &[String],
    registry: &Registry,
) -> Result<(Recipe, Option<String>)> {
    let mut file = RecipeFile::load(path)?;
    for s in sets {
        file.apply_set(s)?;
    }
    let store = file.store.clone();
    Ok((Recipe::resolve(&file, registry)?, store))
}

pub fn open_store(flag: Option<String>, recipe_store: Option<String>) -> Result<Store> {
    let loc = flag
        .or(recipe_store)
        .unwrap_or_else(|| DEFAULT_STORE.to_string());
    let store = Store::open(&loc).with_context(|| format!("opening store {loc}"))?;
    warn_damage(&store, &loc);
    Ok(store)
}

/// The store a reading or maintenance command works on: it must exist already.
pub fn open_existing_store(flag: Option<String>, recipe_store: Option<String>) -> Result<Store> {
    let loc = flag
        .or(recipe_store)
        .unwrap_or_else(|| DEFAULT_STORE.to_string());
    let store = Store::open_existing(&loc)?;
    warn_damage(&store, &loc);
    Ok(store)
}

/// Every command names each damaged log entry it read past and each checkpoint it skipped
/// (on stderr, so `--json` output stays clean), and says how to repair them.
fn warn_damage(store: &Store, loc: &str) {
    let Ok(log) = Log::load(store) else { return };
    for c in &log.checkpoint_problems {
        eprintln!(
            "warning: {loc}/{}: checkpoint {}; its entries are read one by one, `graspforge repair --store {loc}` rewrites it",
            c.path, c.problem
        );
    }
    let damage = log.damage();
    for d in &damage {
        eprintln!("warning: {loc}/{}: {}", d.path, d.problem);
    }
    if !damage.is_empty() {
        eprintln!(
            "warning: the log has {} damaged entr{}; readers go on past {}, gc refuses; `graspforge repair --store {loc}` writes tombstones so the affected shards are rebuilt",
            damage.len(),
            if damage.len() == 1 { "y" } else { "ies" },
            if damage.len() == 1 { "it" } else { "them" },
        );
    }
}

pub fn print_json<T: serde::Serialize>(v: &T) {
    println!(
        "{}",
        serde_json::to_string_pretty(v).expect("reports serialise")
    );
}

/// The store's engine and the recipe to read it with: the one given, or the last run's.
pub fn engine_and_recipe(
    store: Option<String>,
    recipe: Option<&std::path::Path>,
    registry: Registry,
) -> Result<(Engine, graspforge_pipeline::Recipe)> {
    let (r, rs) = match recipe {
        Some(p) => {
            let (r, rs) = load_recipe(p, &[], &registry)?;
            (Some(r), rs)
        }
        None => (None, None),
    };
    let engine = Engine::new(open_existing_store(store, rs)?, registry);
    let r = recipe_or_recorded(&engine, r)?;
    Ok((engine, r))
}

/// The recipe given, or else the one the store's last run recorded.
pub fn recipe_or_recorded(
    engine: &Engine,
    r: Option<graspforge_pipeline::Recipe>,
) -> Result<graspforge_pipeline::Recipe> {
    Ok(match r {
        Some(r) => r,
        None => engine.recorded_recipe()?.ok_or_else(|| {
            PipelineError::Usage("the store has no recorded run: pass --recipe".into())
        })?,
    })
}

/// The arguments of a report command (`train-report`, `eval-report`, `timing-report`).
#[derive(clap::Args)]
pub struct ReportArgs {
    #[arg(long)]
    pub store: Option<String>,
    /// Recipe (default: the last run's).
    #[arg(long)]
    pub recipe: Option<std::path::PathBuf>,
    /// Write the report's chart (train-report: training-loss.png, eval-report: evaluation.png, timing-report: timing.png) into this folder.
    #[arg(long)]
    pub out: Option<std::path::PathBuf>,
    #[arg(long)]
    pub json: bool,
}

/// The body of a report command: read the report from the store, draw its charts into
/// `--out` if given, print it as text or JSON.
pub fn report_command<R: serde::Serialize>(
    a: ReportArgs,
    registry: Registry,
    read: impl FnOnce(&Engine, &graspforge_pipeline::Recipe) -> std::result::Result<R, PipelineError>,
    draw: impl FnOnce(&mut R, &std::path::Path) -> std::result::Result<(), String>,
    text: impl FnOnce(&R) -> String,
    charts: &str,
) -> Result<std::process::ExitCode> {
    let (engine, r) = engine_and_recipe(a.store, a.recipe.as_deref(), registry)?;
    let mut rep = read(&engine, &r)?;
    if let Some(dir) = &a.out {
        draw(&mut rep, dir).map_err(|m| anyhow::anyhow!("writing the {charts}: {m}"))?;
    }
    if a.json {
        print_json(&rep);
    } else {
        print!("{}", text(&rep));
    }
    Ok(std::process::ExitCode::SUCCESS)
}

/// A metric total: whole numbers without decimals.
pub fn count(v: f64) -> String {
    if v.fract() == 0.0 && v.abs() < 1e15 {
        format!("{}", v as i64)
    } else {
        format!("{v:.3}")
    }
}

pub fn print_status(st: &StatusReport) {
    println!(
        "store {} ({} commits), recipe {}",
        st.store, st.log_entries, st.recipe
    );
    if let Some(c) = &st.cut {
        println!("{}", c.describe_last_run());
    }
    for d in &st.log_damage {
        println!(
            "log damaged: entry {} is {}; the entries past it are read, gc refuses to delete anything until `graspforge repair`",
            d.entry, d.problem
        );
    }
    if st.tombstones > 0 {
        println!(
            "{} tombstone{} written by repair",
            st.tombstones,
            if st.tombstones == 1 { "" } else { "s" }
        );
    }
    println!(
        "{:>12} {:>9} {:>9} {:>7} {:>8} {:>9}",
        "stage", "committed", "planned", "stale", "missing", "orphaned"
    );
    for s in &st.stages {
        println!(
            "{:>12} {:>9} {:>9} {:>7} {:>8} {:>9}",
            s.stage, s.committed, s.planned, s.stale, s.missing, s.orphaned
        );
    }
    // What each stage produced and what each rule removed, over its current commits.
    for s in st.stages.iter().filter(|s| s.committed > 0) {
        let rows: Vec<String> = s.rows.iter().map(|(t, n)| format!("{t} {n}")).collect();
        println!(
            "{}: rows: {}; {:.1} s of shard time",
            s.stage,
            rows.join(", "),
            s.shard_seconds
        );
        let mut groups: BTreeMap<&str, Vec<String>> = BTreeMap::new();
        for (k, v) in &s.metrics {
            let (group, name) = k.split_once('.').unwrap_or(("", k));
            groups
                .entry(group)
                .or_default()
                .push(format!("{name} {}", count(*v)));
        }
        for (group, items) in groups {
            let label = if group.is_empty() { "counts" } else { group };
            println!("  {label}: {}", items.join(", "));
        }
    }
    for s in &st.stages {
        for sh in &s.stale_shards {
            println!(
                "stale {}/{}: {}",
                s.stage,
                sh.shard_id,
                sh.reasons.join("; ")
            );
        }
    }
}
