//! `graspforge`: a thin command line over the engine (`graspforge-pipeline`) and the stages.
//! One line per subcommand; each lives in `cmd/<family>.rs`.
//!
//! Exit codes: 0 done (rejects are summarised, not failures), 1 a run or check failed,
//! 2 bad usage or a bad recipe.

use std::process::ExitCode;

use clap::{Parser, Subcommand};
use graspforge_pipeline::PipelineError;

mod cmd;

use cmd::registry;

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
    Run(cmd::run::RunArgs),
    /// Per stage: shards committed / planned / stale, and why the stale ones are stale.
    Status(cmd::store::StatusArgs),
    /// Re-check every committed file's size and blake3 checksum; name any corrupt or missing one.
    Verify(cmd::store::VerifyArgs),
    /// Remove files no commit references (left by interrupted runs).
    Gc(cmd::store::GcArgs),
    /// Make a damaged store whole again by writing create-only tombstones: for missing or
    /// undecodable log entries, and for commits whose files are missing or corrupt. Deletes
    /// nothing; the next run rebuilds the affected shards.
    Repair(cmd::store::RepairArgs),
    /// Record a named dataset version (every stage's committed shard keys), or list tags.
    Tag(cmd::store::TagArgs),
    /// Write a PNG of one view of a committed scene: depth (near = bright) beside instances.
    RenderScene(cmd::look::RenderSceneArgs),
    /// Re-run one simulated trial and write PNG frames of it from a fixed camera (and a
    /// filmstrip of a dozen of them), to see why a grasp failed.
    Replay(cmd::look::ReplayArgs),
    /// Every stage with its parameters: defaults, units, ranges and docs (text, JSON or Markdown).
    Stages(cmd::look::StagesArgs),
    /// Every table's schema, as Markdown (docs/schemas.md) or JSON.
    Schemas(cmd::look::SchemasArgs),
    /// Label statistics: counts per stage and what each rule removed, success per object,
    /// level and scene, outcome mix, approach-class coverage, angle × depth, histograms,
    /// anomalies.
    Audit(cmd::analysis::AuditArgs),
    /// What changed between two dataset versions: parameters, shards per stage, trials whose
    /// labels changed, success rate per object. A and B are tags of --store, or store paths.
    Diff(cmd::analysis::DiffArgs),
    /// Write a trainer-ready Parquet view: one row per point cloud with points, normals,
    /// per-point GCS and the centre/approach/grasp targets, partitioned by split.
    Export(cmd::analysis::ExportArgs),
    /// The `train` stage's learning curves: loss terms on train and val per epoch, the
    /// centre Spearman and speed, as a table or JSON, and as a PNG with --out.
    TrainReport(cmd::ReportArgs),
    /// Grasps from a trained model on one cloud (a PLY, Parquet or npz file, or a cloud of a
    /// store): decoded, checked against the cloud, NMS, scores ≥ 0.2; optionally only on the
    /// points inside a box prompt.
    Infer(cmd::eval::InferArgs),
    /// The `evaluate` stage's results: AP Top-1 and Top-k% per method, split and cloud kind,
    /// and clutter removal, as a table or JSON, and as PNG charts with --out.
    EvalReport(cmd::ReportArgs),
    /// Where the run's time went: each stage's time and share, per scene, and the recipe's
    /// projected wall time from the measured per-scene costs, as a table or JSON, and as a
    /// stacked bar PNG (timing.png) with --out.
    TimingReport(cmd::analysis::TimingArgs),
}

fn main() -> ExitCode {
    // `graspforge status | head`: a closed pipe ends the process quietly, as it does any Unix
    // tool, instead of a panic in println! (Rust ignores SIGPIPE by default).
    #[cfg(unix)]
    // SAFETY: restoring the default disposition of one signal before any thread starts.
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
    let done = match Cli::parse().command {
        Command::Run(a) => cmd::run::run(a, registry()),
        Command::Status(a) => cmd::store::status(a, registry()),
        Command::Verify(a) => cmd::store::verify(a, registry()),
        Command::Gc(a) => cmd::store::gc(a, registry()),
        Command::Repair(a) => cmd::store::repair(a, registry()),
        Command::Tag(a) => cmd::store::tag(a, registry()),
        Command::RenderScene(a) => cmd::look::render_scene(a, registry()),
        Command::Replay(a) => cmd::look::replay(a, registry()),
        Command::Stages(a) => cmd::look::stages(a, registry()),
        Command::Schemas(a) => cmd::look::schemas(a),
        Command::Audit(a) => cmd::analysis::audit(a, registry()),
        Command::Diff(a) => cmd::analysis::diff(a, registry()),
        Command::Export(a) => cmd::analysis::export(a, registry()),
        Command::TrainReport(a) => cmd::analysis::train_report(a, registry()),
        Command::Infer(a) => cmd::eval::infer(a, registry()),
        Command::EvalReport(a) => cmd::eval::eval_report(a, registry()),
        Command::TimingReport(a) => cmd::analysis::timing_report(a, registry()),
    };
    match done {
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
