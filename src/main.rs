//! `graspforge`: a thin command line over the engine (`graspforge-pipeline`) and the stages.
//!
//! Exit codes: 0 done (rejects are summarised, not failures), 1 a run or check failed,
//! 2 bad usage or a bad recipe.

use std::collections::BTreeMap;
use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::{Context, Result};
use clap::{Parser, Subcommand};
use graspforge_pipeline::engine::{Engine, RunOptions, StatusReport};
use graspforge_pipeline::parquet_io::Layout;
use graspforge_pipeline::{PipelineError, Recipe, RecipeFile, Registry, Store};

const DEFAULT_STORE: &str = "graspforge-store";

#[derive(Parser)]
#[command(
    name = "graspforge",
    version,
    about = "Generate, version and audit synthetic 6-DOF grasp datasets"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Run a recipe: compute and commit every shard not yet in the store.
    Run {
        recipe: PathBuf,
        /// Store folder (or memory://); default: the recipe's `store`, else ./graspforge-store.
        #[arg(long)]
        store: Option<String>,
        /// Override a parameter: STAGE.PARAM=VALUE (VALUE is TOML; bare words are strings).
        #[arg(long = "set", value_name = "STAGE.PARAM=VALUE")]
        sets: Vec<String>,
        /// Run only this stage and the stages it reads.
        #[arg(long)]
        until: Option<String>,
        /// Worker threads (default: one per core). Never changes the output.
        #[arg(long, default_value_t = 0)]
        threads: usize,
        /// Rows per Parquet row group (layout only: not part of any key).
        #[arg(long, default_value_t = Layout::default().row_group_rows)]
        row_group_rows: usize,
        /// No progress bars.
        #[arg(long)]
        quiet: bool,
        /// Print the run report as JSON.
        #[arg(long)]
        json: bool,
    },
    /// Per stage: shards committed / planned / stale, and why the stale ones are stale.
    Status {
        /// Recipe to compare against (default: the one the last run recorded in the store).
        recipe: Option<PathBuf>,
        #[arg(long)]
        store: Option<String>,
        #[arg(long = "set", value_name = "STAGE.PARAM=VALUE")]
        sets: Vec<String>,
        #[arg(long)]
        json: bool,
    },
    /// Re-check every committed file's size and blake3 checksum; name any corrupt or missing one.
    Verify {
        #[arg(long)]
        store: Option<String>,
        #[arg(long)]
        json: bool,
    },
    /// Remove files no commit references (left by interrupted runs).
    Gc {
        #[arg(long)]
        store: Option<String>,
        /// Keep unreferenced files younger than this many seconds (a run in progress may still
        /// commit them). Use a grace period whenever another process may be running.
        #[arg(long, default_value_t = 0)]
        grace: u64,
        #[arg(long)]
        dry_run: bool,
        #[arg(long)]
        json: bool,
    },
    /// Record a named dataset version (every stage's committed shard keys), or list tags.
    Tag {
        /// Tag name (letters, digits, '.', '_', '-').
        name: Option<String>,
        #[arg(long)]
        store: Option<String>,
        /// Recipe whose shards to tag (default: the last run's).
        #[arg(long)]
        recipe: Option<PathBuf>,
        /// Move an existing tag.
        #[arg(long)]
        force: bool,
        #[arg(long)]
        list: bool,
        #[arg(long)]
        json: bool,
    },
    /// Write a PNG of one view of a committed scene: depth (near = bright) beside instances.
    RenderScene {
        #[arg(long)]
        store: Option<String>,
        /// Recipe (default: the last run's).
        #[arg(long)]
        recipe: Option<PathBuf>,
        /// Scene id (scenes.scene_id, e.g. 0000).
        #[arg(long)]
        scene: String,
        /// View id (views.view_id; 0 is the first multi-view camera).
        #[arg(long, default_value_t = 0)]
        view: u32,
        /// Rescale the view's resolution.
        #[arg(long, default_value_t = 1.0)]
        scale: f32,
        #[arg(long)]
        out: PathBuf,
    },
    /// Re-run one simulated trial and write PNG frames of it from a fixed camera (and a
    /// filmstrip of a dozen of them), to see why a grasp failed.
    Replay {
        /// Scene id (e.g. 0000).
        scene: String,
        /// Candidate key `instance:centre:direction:angle:depth` (as in `simulations`).
        candidate: String,
        #[arg(long)]
        store: Option<String>,
        /// Recipe (default: the last run's).
        #[arg(long)]
        recipe: Option<PathBuf>,
        /// `tug` or `released`.
        #[arg(long, default_value = "tug")]
        procedure: String,
        /// A frame every this many physics steps.
        #[arg(long, default_value_t = 6)]
        every: u32,
        #[arg(long, default_value_t = 320)]
        width: u32,
        #[arg(long, default_value_t = 240)]
        height: u32,
        /// Folder for frame-NNNN.png and filmstrip.png.
        #[arg(long)]
        out: PathBuf,
    },
    /// Label statistics: counts per stage and what each rule removed, success per object,
    /// level and scene, outcome mix, approach-class coverage, angle × depth, histograms,
    /// anomalies.
    Audit {
        #[arg(long)]
        store: Option<String>,
        /// Recipe (default: the last run's).
        #[arg(long)]
        recipe: Option<PathBuf>,
        /// Which simulated label to rate: `tug` or `released`.
        #[arg(long, default_value = "tug")]
        label: String,
        /// Label robustness: re-run this many sampled trials from a pose moved 1 mm and
        /// turned 1° (0 = skip).
        #[arg(long, default_value_t = 200)]
        robustness: usize,
        /// Flag an object whose labels flip more often than this under that perturbation.
        #[arg(long, default_value_t = 0.25)]
        flip_threshold: f64,
        /// Also write an HTML report with PNG plots to this folder (index.html).
        #[arg(long)]
        html: Option<PathBuf>,
        #[arg(long)]
        json: bool,
    },
    /// What changed between two dataset versions: parameters, shards per stage, trials whose
    /// labels changed, success rate per object. A and B are tags of --store, or store paths.
    Diff {
        a: String,
        b: String,
        #[arg(long)]
        store: Option<String>,
        /// Write the changed trials to this Parquet file (schema `trial_changes`).
        #[arg(long)]
        changes: Option<PathBuf>,
        #[arg(long)]
        json: bool,
    },
    /// Write a trainer-ready Parquet view: one row per point cloud with points, normals,
    /// per-point GCS and the centre/approach/grasp targets, partitioned by split.
    Export {
        /// Output folder (OUT/split=<split>/scene-<id>.parquet).
        #[arg(long)]
        training: PathBuf,
        /// Points per cloud (a seeded uniform subset; clouds with fewer keep all).
        #[arg(long, default_value_t = 40_000)]
        points: usize,
        #[arg(long)]
        store: Option<String>,
        /// Recipe (default: the last run's).
        #[arg(long)]
        recipe: Option<PathBuf>,
        #[arg(long)]
        json: bool,
    },
    /// Every stage with its parameters, defaults and units.
    Stages {
        #[arg(long)]
        json: bool,
    },
    /// Every table's schema, as Markdown (docs/schemas.md) or JSON.
    Schemas {
        #[arg(long)]
        json: bool,
    },
}

fn main() -> ExitCode {
    match run(Cli::parse()) {
        Ok(code) => code,
        Err(e) => {
            eprintln!("error: {e:#}");
            let usage = e.chain().any(|c| {
                c.downcast_ref::<PipelineError>()
                    .is_some_and(PipelineError::is_usage)
            });
            ExitCode::from(if usage { 2 } else { 1 })
        }
    }
}

fn registry() -> Registry {
    graspforge_analysis::registry()
}

fn load_recipe(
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

fn open_store(flag: Option<String>, recipe_store: Option<String>) -> Result<Store> {
    let loc = flag
        .or(recipe_store)
        .unwrap_or_else(|| DEFAULT_STORE.to_string());
    Store::open(&loc).with_context(|| format!("opening store {loc}"))
}

fn print_json<T: serde::Serialize>(v: &T) {
    println!(
        "{}",
        serde_json::to_string_pretty(v).expect("reports serialise")
    );
}

fn run(cli: Cli) -> Result<ExitCode> {
    let registry = registry();
    match cli.command {
        Command::Run {
            recipe,
            store,
            sets,
            until,
            threads,
            row_group_rows,
            quiet,
            json,
        } => {
            let (mut r, recipe_store) = load_recipe(&recipe, &sets, &registry)?;
            if let Some(u) = &until {
                r = r.until(u, &registry)?;
            }
            let store = open_store(store, recipe_store)?;
            let engine = Engine::new(store, registry);
            if !json {
                println!("store: {}", engine.store.description());
            }
            let opts = RunOptions {
                threads,
                quiet,
                layout: Layout {
                    row_group_rows,
                    ..Layout::default()
                },
            };
            let report = engine.run(&r, &opts)?;
            if json {
                print_json(&report);
            } else {
                for s in &report.stages {
                    println!(
                        "{:>10}: {} planned, {} cached, {} built{}, {} failed{} in {:.1}s",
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
            Ok(if report.failed() {
                ExitCode::from(1)
            } else {
                ExitCode::SUCCESS
            })
        }
        Command::Status {
            recipe,
            store,
            sets,
            json,
        } => {
            let (r, store) = match &recipe {
                Some(path) => {
                    let (r, rs) = load_recipe(path, &sets, &registry)?;
                    (Some(r), open_store(store, rs)?)
                }
                None => (None, open_store(store, None)?),
            };
            let engine = Engine::new(store, registry);
            let r = match r {
                Some(r) => r,
                None => {
                    let Some(mut rec) = engine.recorded_recipe()? else {
                        anyhow::bail!(PipelineError::Usage(format!(
                            "store {} has no recorded run: name a recipe (graspforge status RECIPE)",
                            engine.store.description()
                        )));
                    };
                    if !sets.is_empty() {
                        // Re-resolve the recorded recipe with the overrides.
                        let mut file = RecipeFile {
                            origin: rec.origin.clone(),
                            path: None,
                            seed: rec.seed,
                            store: None,
                            description: rec.description.clone(),
                            stages: rec
                                .stages
                                .iter()
                                .map(|s| {
                                    (
                                        s.name.clone(),
                                        toml::Table::try_from(&s.params_json)
                                            .expect("params are tables"),
                                    )
                                })
                                .collect(),
                            overrides: vec![],
                        };
                        for s in &sets {
                            file.apply_set(s)?;
                        }
                        rec = Recipe::resolve(&file, &engine.registry)?;
                    }
                    rec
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
        Command::Verify { store, json } => {
            let engine = Engine::new(open_store(store, None)?, registry);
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
        Command::Gc {
            store,
            grace,
            dry_run,
            json,
        } => {
            let engine = Engine::new(open_store(store, None)?, registry);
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
            }
            Ok(ExitCode::SUCCESS)
        }
        Command::Tag {
            name,
            store,
            recipe,
            force,
            list,
            json,
        } => {
            let (r, rs) = match &recipe {
                Some(p) => {
                    let (r, rs) = load_recipe(p, &[], &registry)?;
                    (Some(r), rs)
                }
                None => (None, None),
            };
            let engine = Engine::new(open_store(store, rs)?, registry);
            if list {
                let tags = engine.tags()?;
                if json {
                    print_json(&tags);
                } else {
                    for t in tags {
                        let shards: usize = t.stages.values().map(Vec::len).sum();
                        println!(
                            "{}\t{} shards\t{}",
                            t.name,
                            shards,
                            if t.complete { "complete" } else { "partial" }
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
            }
            Ok(ExitCode::SUCCESS)
        }
        Command::RenderScene {
            store,
            recipe,
            scene,
            view,
            scale,
            out,
        } => {
            let (engine, r) = engine_and_recipe(store, recipe.as_deref(), registry)?;
            let png = graspforge_stages::render_scene_png(&engine, &r, &scene, view, scale)?;
            std::fs::write(&out, png).with_context(|| format!("writing {}", out.display()))?;
            println!(
                "wrote {} (scene {scene}, view {view}: depth | instances)",
                out.display()
            );
            Ok(ExitCode::SUCCESS)
        }
        Command::Audit {
            store,
            recipe,
            label,
            robustness,
            flip_threshold,
            html,
            json,
        } => {
            if label != "tug" && label != "released" {
                anyhow::bail!(PipelineError::Usage(format!(
                    "--label {label:?}: expected tug or released"
                )));
            }
            let (engine, r) = engine_and_recipe(store, recipe.as_deref(), registry)?;
            let check = graspforge_analysis::audit::RobustnessCheck {
                samples: robustness,
                threshold: flip_threshold,
            };
            let a = graspforge_analysis::audit::audit(&engine, &r, &label, check)?;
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
        Command::Diff {
            a,
            b,
            store,
            changes,
            json,
        } => {
            use graspforge_analysis::diff;
            let home = Engine::new(open_store(store, None)?, registry.clone());
            let tags: Vec<String> = home.tags()?.into_iter().map(|t| t.name).collect();
            // A tag of the store, or another store's current state.
            let open = |x: &str| -> Result<(Engine, bool)> {
                if tags.iter().any(|t| t == x) {
                    return Ok((Engine::new(home.store.clone(), registry.clone()), true));
                }
                if std::path::Path::new(x).join("_log").is_dir() {
                    return Ok((
                        Engine::new(open_store(Some(x.into()), None)?, registry.clone()),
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
            let snap = |e: &Engine,
                        x: &str,
                        is_tag: bool|
             -> Result<graspforge_pipeline::engine::Snapshot> {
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
        Command::Export {
            training,
            points,
            store,
            recipe,
            json,
        } => {
            let (engine, r) = engine_and_recipe(store, recipe.as_deref(), registry)?;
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
            }
            Ok(ExitCode::SUCCESS)
        }
        Command::Replay {
            scene,
            candidate,
            store,
            recipe,
            procedure,
            every,
            width,
            height,
            out,
        } => {
            use graspforge_stages::replay;
            let key = replay::parse_key(&candidate).ok_or_else(|| {
                PipelineError::Usage(format!(
                    "candidate {candidate:?}: expected instance:centre:direction:angle:depth, e.g. 3:17:0:5:2"
                ))
            })?;
            let proc_ =
                graspforge_stages::trial::Procedure::parse(&procedure).ok_or_else(|| {
                    PipelineError::Usage(format!(
                        "procedure {procedure:?}: expected tug or released"
                    ))
                })?;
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
                "scene {scene}, candidate {candidate}, {procedure}: {} after {} steps ({:.2} s); target height change {:+.3} m, closing displacement {:.3} m, others moved up to {:.3} m",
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
        Command::Stages { json } => {
            let mut out = Vec::new();
            for s in registry.all() {
                let defaults = s.default_params();
                let params: Vec<serde_json::Value> = s
                    .param_docs()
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
        Command::Schemas { json } => {
            if json {
                print_json(&graspforge_schemas::catalog_json());
            } else {
                print!("{}", graspforge_schemas::catalog_markdown());
            }
            Ok(ExitCode::SUCCESS)
        }
    }
}

/// The store's engine and the recipe to read it with: the one given, or the last run's.
fn engine_and_recipe(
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
    let engine = Engine::new(open_store(store, rs)?, registry);
    let r = recipe_or_recorded(&engine, r)?;
    Ok((engine, r))
}

/// The recipe given, or else the one the store's last run recorded.
fn recipe_or_recorded(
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

/// A metric total: whole numbers without decimals.
fn count(v: f64) -> String {
    if v.fract() == 0.0 && v.abs() < 1e15 {
        format!("{}", v as i64)
    } else {
        format!("{v:.3}")
    }
}

fn print_status(st: &StatusReport) {
    println!(
        "store {} ({} commits), recipe {}",
        st.store, st.log_entries, st.recipe
    );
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
