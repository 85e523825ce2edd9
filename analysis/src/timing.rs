//! Where a run's time went: each stage's share, per scene, and the projection of the whole
//! recipe from the measured per-scene costs (`graspforge timing-report`).

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

use graspforge_pipeline::engine::ShardCost;
use graspforge_pipeline::{Engine, PipelineError, Recipe};
use plotters::prelude::*;
use serde::Serialize;

use graspforge_schemas::simulations as sims;
use graspforge_stages::trial::Outcome;

use crate::report::font;

/// One stage's time over its committed shards.
#[derive(Debug, Clone, Serialize)]
pub struct StageTime {
    pub stage: String,
    pub shards: usize,
    /// Summed over shards (over workers), s.
    pub seconds: f64,
    /// Its share of the run's summed shard time.
    pub share: f64,
    /// One shard per scene (its cost grows with scenes), or a fixed cost (objects, splits).
    pub per_scene: bool,
    /// Shards the recipe plans for the stage.
    pub planned: usize,
    /// How many of `shards` are stale. A stage with no shard committed under its current key
    /// (after a code version bump, or a changed parameter) is timed from its shards' latest
    /// commits under earlier keys: another build's or other inputs' figures, for `stale_why`.
    pub stale: usize,
    /// Why those shards are stale: each distinct reason once, in the order first met, as
    /// `status` gives them by stage (`ShardCost::stale_reasons`).
    pub stale_why: Vec<String>,
    /// Stale shards left out because the stage has current ones.
    pub stale_unused: usize,
}

/// The whole recipe's time, projected from the measured scenes.
#[derive(Debug, Clone, Serialize)]
pub struct Projection {
    pub scenes: usize,
    pub cores: usize,
    /// Mean and standard deviation of one scene's summed per-scene stage time, s.
    pub scene_mean_s: f64,
    pub scene_sd_s: f64,
    /// Stages that do not grow with scenes, s (objects, splits...).
    pub fixed_s: f64,
    pub hours: f64,
    /// 95% range of `hours` from the scene-to-scene variation (the mean's standard error).
    pub hours_lo: f64,
    pub hours_hi: f64,
}

/// How fast the machine ran: the speed probe each `simulate` shard timed in its own worker
/// (`graspforge_stages::simulate::probe`, the trial benchmark's fixed workload).
#[derive(Debug, Clone, Serialize)]
pub struct Speed {
    /// Measured scenes whose `simulate` shard has a probe figure (a shard committed before
    /// the probe, or with `simulate.speed_probe = false`, has none)...
    pub shards: usize,
    /// ... of this many measured scenes. Where some have none, the run's speed is read from
    /// the others.
    pub of_shards: usize,
    /// The run's probe: the mean of the shards' figures weighted by their time, so that it
    /// converts the run's time into probe trials (ms a trial).
    pub ms_per_trial: f64,
    /// Spread of the shards' figures (ms a trial).
    pub sd_ms: f64,
    pub min_ms: f64,
    pub max_ms: f64,
    /// The run's time in probe trials: the measured scenes' time over the probe's, a figure
    /// that does not move with the machine's speed.
    pub scene_mean_probe_trials: f64,
}

/// The projection at another machine speed (`--probe-ms`): every stage's time scaled by the
/// ratio of the probes, since the probe moves with the whole machine.
#[derive(Debug, Clone, Serialize)]
pub struct AtSpeed {
    pub probe_ms: f64,
    pub hours: f64,
    pub hours_lo: f64,
    pub hours_hi: f64,
}

/// The slowest probe at which the projection still meets a goal (`--goal-hours`).
#[derive(Debug, Clone, Serialize)]
pub struct Goal {
    pub hours: f64,
    /// The projection meets the goal while the probe takes at most this long (ms a trial)...
    pub probe_ms_max: f64,
    /// ... and across its whole 95% range while it takes at most this long.
    pub probe_ms_max_range: f64,
}

#[derive(Debug, Clone, Serialize)]
pub struct TimingReport {
    pub stages: Vec<StageTime>,
    /// Per measured scene (every per-scene stage committed): seconds per per-scene stage.
    pub scenes: Vec<(String, BTreeMap<String, f64>)>,
    pub projection: Projection,
    /// Labelled trials (simulate's `trials` metric, one per procedure) per second of simulate.
    pub trials_per_s: Option<f64>,
    /// Absent when no measured scene's `simulate` shard timed the probe.
    pub speed: Option<Speed>,
    pub at_speed: Option<AtSpeed>,
    pub goal: Option<Goal>,
    /// Stages of the recipe with no shard committed at all, current or stale: the projection
    /// leaves them out.
    pub unmeasured: Vec<String>,
    /// The recipe was cut by `run --until` (the store's recorded one after such a run): the
    /// stages the projection does not cover at all.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub cut: Option<graspforge_pipeline::Cut>,
}

/// The shards a stage is timed from: its current ones, or, where it has none, its stale ones.
struct Timed {
    stage: String,
    planned: usize,
    shards: Vec<ShardCost>,
    /// `shards` are stale.
    stale: bool,
    /// Stale shards left out beside current ones.
    stale_unused: usize,
}

/// What to read the projection against: another probe speed, a goal.
#[derive(Debug, Clone, Copy, Default)]
pub struct SpeedQuery {
    /// Project at this probe figure (ms a trial) too.
    pub probe_ms: Option<f64>,
    /// The slowest probe that meets this many hours.
    pub goal_hours: Option<f64>,
}

/// The committed shards of `recipe`, by stage and scene, projected to `scenes` scenes on
/// `cores` cores. A stage is per-scene when its shard ids are the scene ids. A stage is timed
/// from its current shards; one that has none yet (its code version or a parameter changed
/// since it ran) from its stale ones, and the report says so, since a projection without the
/// stage would leave out its time; a stage never run is named in `unmeasured`.
pub fn timing(
    engine: &Engine,
    recipe: &Recipe,
    scenes: usize,
    cores: usize,
    query: SpeedQuery,
) -> Result<TimingReport, PipelineError> {
    let mut unmeasured = Vec::new();
    let mut timed: Vec<Timed> = Vec::new();
    // A stage is per-scene when its shard ids are scene ids: the ids the recipe plans for
    // `scenes`, whether those shards are current, stale or not yet committed.
    let mut scene_ids: BTreeSet<String> = BTreeSet::new();
    for sc in engine.shard_costs(recipe)? {
        if sc.stage == "scenes" {
            scene_ids.extend(sc.planned.iter().cloned());
        }
        let (current, stale): (Vec<ShardCost>, Vec<ShardCost>) =
            sc.shards.into_iter().partition(|c| c.is_current());
        let planned = sc.planned.len();
        match (current.is_empty(), stale.is_empty()) {
            (true, true) => unmeasured.push(sc.stage),
            (true, false) => timed.push(Timed {
                stage: sc.stage,
                planned,
                shards: stale,
                stale: true,
                stale_unused: 0,
            }),
            (false, _) => timed.push(Timed {
                stage: sc.stage,
                planned,
                shards: current,
                stale: false,
                stale_unused: stale.len(),
            }),
        }
    }
    let mut stages: Vec<StageTime> = Vec::new();
    let mut per_scene: BTreeMap<String, BTreeMap<String, f64>> = BTreeMap::new();
    let (mut trials, mut sim_s) = (0.0, 0.0);
    // (scene, shard seconds, probe ms a trial) of each simulate shard that timed the probe.
    let mut probes: Vec<(String, f64, f64)> = Vec::new();
    for t in &timed {
        let mut st = StageTime {
            stage: t.stage.clone(),
            shards: t.shards.len(),
            seconds: 0.0,
            share: 0.0,
            per_scene: true,
            planned: t.planned,
            stale: if t.stale { t.shards.len() } else { 0 },
            stale_why: Vec::new(),
            stale_unused: t.stale_unused,
        };
        for c in &t.shards {
            st.seconds += c.seconds;
            for r in &c.stale_reasons {
                if !st.stale_why.contains(r) {
                    st.stale_why.push(r.clone());
                }
            }
            if scene_ids.contains(c.shard_id.as_str()) {
                *per_scene
                    .entry(c.shard_id.clone())
                    .or_default()
                    .entry(c.stage.clone())
                    .or_default() += c.seconds;
            } else {
                st.per_scene = false;
            }
            if c.stage == "simulate" {
                // One `<procedure>.<outcome>` count per labelled trial (an unstable one has
                // no label).
                let unstable = Outcome::Unstable.name();
                trials += c
                    .metrics
                    .iter()
                    .filter(|(k, _)| {
                        k.contains('.')
                            && !k.starts_with("rejects.")
                            && k.rsplit_once('.').map(|(_, o)| o) != Some(unstable)
                    })
                    .map(|(_, v)| v)
                    .sum::<f64>();
                sim_s += c.seconds;
                if let Some(&ms) = c.timings.get(sims::PROBE_MS_PER_TRIAL)
                    && ms > 0.0
                {
                    probes.push((c.shard_id.clone(), c.seconds, ms));
                }
            }
        }
        stages.push(st);
    }
    let total: f64 = stages.iter().map(|s| s.seconds).sum::<f64>().max(1e-9);
    for s in &mut stages {
        s.share = s.seconds / total;
    }
    let fixed_s: f64 = stages
        .iter()
        .filter(|s| !s.per_scene)
        .map(|s| s.seconds)
        .sum();
    let per_stage_scene: BTreeSet<&str> = stages
        .iter()
        .filter(|s| s.per_scene)
        .map(|s| s.stage.as_str())
        .collect();
    // Only scenes every per-scene stage has committed: a scene still simulating would pull
    // the mean down.
    let scenes_v: Vec<(String, BTreeMap<String, f64>)> = per_scene
        .into_iter()
        .map(|(k, mut v)| {
            v.retain(|s, _| per_stage_scene.contains(s.as_str()));
            (k, v)
        })
        .filter(|(_, v)| v.len() == per_stage_scene.len())
        .collect();
    let totals: Vec<f64> = scenes_v.iter().map(|(_, v)| v.values().sum()).collect();
    let n = totals.len().max(1) as f64;
    let (mean, sd) = mean_sd(&totals);
    let hours = |m: f64| (fixed_s + scenes as f64 * m) / cores as f64 / 3600.0;
    let se = 1.96 * sd / n.sqrt();
    let projection = Projection {
        scenes,
        cores,
        scene_mean_s: mean,
        scene_sd_s: sd,
        fixed_s,
        hours: hours(mean),
        hours_lo: hours((mean - se).max(0.0)),
        hours_hi: hours(mean + se),
    };
    // Only the measured scenes' shards, as for the projection.
    let measured: BTreeSet<&str> = scenes_v.iter().map(|(k, _)| k.as_str()).collect();
    let probes: Vec<(f64, f64)> = probes
        .into_iter()
        .filter(|(k, ..)| measured.contains(k.as_str()))
        .map(|(_, s, ms)| (s, ms))
        .collect();
    let speed = speed(&probes, measured.len(), mean);
    let at_speed = match (&speed, query.probe_ms) {
        (Some(sp), Some(ms)) => {
            let k = ms / sp.ms_per_trial;
            Some(AtSpeed {
                probe_ms: ms,
                hours: projection.hours * k,
                hours_lo: projection.hours_lo * k,
                hours_hi: projection.hours_hi * k,
            })
        }
        _ => None,
    };
    let goal = match (&speed, query.goal_hours) {
        (Some(sp), Some(h)) => Some(Goal {
            hours: h,
            probe_ms_max: sp.ms_per_trial * h / projection.hours.max(1e-12),
            probe_ms_max_range: sp.ms_per_trial * h / projection.hours_hi.max(1e-12),
        }),
        _ => None,
    };
    Ok(TimingReport {
        stages,
        scenes: scenes_v,
        projection,
        trials_per_s: (sim_s > 0.0).then(|| trials / sim_s),
        speed,
        at_speed,
        goal,
        unmeasured,
        cut: recipe.cut.clone(),
    })
}

/// The run's speed from its shards' probes: their time-weighted harmonic mean, the figure
/// that turns the run's seconds into probe trials (Σ seconds / Σ seconds ÷ probe).
fn speed(probes: &[(f64, f64)], of_shards: usize, scene_mean_s: f64) -> Option<Speed> {
    if probes.is_empty() {
        return None;
    }
    let secs: f64 = probes.iter().map(|p| p.0).sum();
    let trials: f64 = probes.iter().map(|(s, ms)| s / ms).sum();
    let figures: Vec<f64> = probes.iter().map(|p| p.1).collect();
    let (plain, sd) = mean_sd(&figures);
    // Shards of no time at all weigh nothing: then the plain mean.
    let ms_per_trial = if trials > 0.0 { secs / trials } else { plain };
    Some(Speed {
        shards: probes.len(),
        of_shards,
        ms_per_trial,
        sd_ms: sd,
        min_ms: figures.iter().copied().fold(f64::INFINITY, f64::min),
        max_ms: figures.iter().copied().fold(0.0, f64::max),
        scene_mean_probe_trials: scene_mean_s * 1e3 / ms_per_trial,
    })
}

/// Mean and sample standard deviation (0 for fewer than two values; the mean of none is 0).
fn mean_sd(xs: &[f64]) -> (f64, f64) {
    let n = xs.len().max(1) as f64;
    let mean = xs.iter().sum::<f64>() / n;
    let sd = (xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1.0).max(1.0)).sqrt();
    (mean, sd)
}

/// The report as text: the stage table, then the projection.
pub fn render_text(r: &TimingReport) -> String {
    let mut s = String::from(
        "| stage | shards | time (s, summed over workers) | share |\n|---|---|---|---|\n",
    );
    for t in &r.stages {
        let shards = match (t.stale, t.stale_unused) {
            (0, 0) => t.shards.to_string(),
            (0, u) => format!("{} (and {u} stale, not counted)", t.shards),
            (n, _) => format!("{n} stale"),
        };
        s.push_str(&format!(
            "| {}{} | {} | {:.0} | {:.1}% |\n",
            t.stage,
            if t.per_scene { "" } else { " (fixed)" },
            shards,
            t.seconds,
            100.0 * t.share
        ));
    }
    for t in r.stages.iter().filter(|t| t.stale > 0) {
        s.push_str(&format!(
            "\n{}: no shard committed under the current recipe and build, so timed from {} \
             ({}): an earlier build's, recipe's or inputs' times",
            t.stage,
            if t.stale == 1 {
                "its 1 stale shard".to_string()
            } else {
                format!("its {} stale shards", t.stale)
            },
            t.stale_why.join("; ")
        ));
    }
    if !r.unmeasured.is_empty() {
        s.push_str(&format!(
            "\nnot measured (never committed): {}; the projection leaves {} out",
            r.unmeasured.join(", "),
            if r.unmeasured.len() == 1 {
                "it"
            } else {
                "them"
            }
        ));
    }
    if let Some(c) = &r.cut {
        s.push_str(&format!("\n{}", c.describe_last_run()));
    }
    if r.stages.iter().any(|t| t.stale > 0) || !r.unmeasured.is_empty() || r.cut.is_some() {
        s.push('\n');
    }
    let p = &r.projection;
    s.push_str(&format!(
        "\nper scene: {:.0} ± {:.0} s (mean ± sd over {} scenes); fixed: {:.0} s\n\
         projected: {} scenes on {} cores: {:.1} h (95% range {:.1}–{:.1} h)\n",
        p.scene_mean_s,
        p.scene_sd_s,
        r.scenes.len(),
        p.fixed_s,
        p.scenes,
        p.cores,
        p.hours,
        p.hours_lo,
        p.hours_hi
    ));
    // The simulate figures below are an earlier build's when simulate is timed from stale
    // shards.
    let sim_stale = if r
        .stages
        .iter()
        .any(|t| t.stage == "simulate" && t.stale > 0)
    {
        " (from simulate's stale shards)"
    } else {
        ""
    };
    if let Some(t) = r.trials_per_s {
        s.push_str(&format!(
            "simulate: {t:.1} labelled trials/s per worker{sim_stale}\n"
        ));
    }
    match &r.speed {
        Some(sp) => {
            s.push_str(&format!(
                "speed probe: {:.2} ms a trial (sd {:.2}, {:.2}–{:.2} over the simulate shards \
                 of {} of {} scenes){sim_stale}; a scene is {:.0} probe trials of work\n",
                sp.ms_per_trial,
                sp.sd_ms,
                sp.min_ms,
                sp.max_ms,
                sp.shards,
                sp.of_shards,
                sp.scene_mean_probe_trials
            ));
            if let Some(a) = &r.at_speed {
                s.push_str(&format!(
                    "at a probe of {:.2} ms: {:.1} h (95% range {:.1}–{:.1} h)\n",
                    a.probe_ms, a.hours, a.hours_lo, a.hours_hi
                ));
            }
            if let Some(g) = &r.goal {
                s.push_str(&format!(
                    "{:.1} h is met while the probe takes ≤ {:.2} ms a trial (≤ {:.2} ms across the range)\n",
                    g.hours, g.probe_ms_max, g.probe_ms_max_range
                ));
            }
        }
        None => s.push_str(
            "speed probe: none recorded (simulate shards committed before it, or with \
             simulate.speed_probe = false), so the projection holds at this run's speed only\n",
        ),
    }
    s
}

/// `dir/timing.png`: one stacked bar per measured scene (time per per-scene stage) and the
/// share of each stage over the run.
pub fn draw(r: &TimingReport, dir: &Path) -> Result<PathBuf, String> {
    font()?;
    std::fs::create_dir_all(dir).map_err(|x| format!("{}: {x}", dir.display()))?;
    let path = dir.join("timing.png");
    let stages: Vec<&str> = r
        .stages
        .iter()
        .filter(|s| s.per_scene)
        .map(|s| s.stage.as_str())
        .collect();
    // Stages timed from stale shards (`StageTime::stale`), marked in the legend.
    let stale: Vec<&str> = r
        .stages
        .iter()
        .filter(|s| s.stale > 0)
        .map(|s| s.stage.as_str())
        .collect();
    let e = |x: &dyn std::fmt::Debug| format!("{x:?}");
    {
        let root = BitMapBackend::new(&path, (1200, 520)).into_drawing_area();
        root.fill(&WHITE).map_err(|x| e(&x))?;
        let n = r.scenes.len().max(1);
        let max = r
            .scenes
            .iter()
            .map(|(_, v)| v.values().sum::<f64>())
            .fold(0.0, f64::max)
            .max(1e-9)
            * 1.1;
        let mut chart = ChartBuilder::on(&root)
            .caption(
                format!(
                    "Time per scene by stage (projected {} scenes on {} cores: {:.1} h{})",
                    r.projection.scenes,
                    r.projection.cores,
                    r.projection.hours,
                    r.speed
                        .as_ref()
                        .map(|sp| format!(" at a probe of {:.2} ms a trial", sp.ms_per_trial))
                        .unwrap_or_default()
                ),
                ("sans-serif", 22),
            )
            .margin(14)
            .x_label_area_size(if n > 20 { 70 } else { 40 })
            .y_label_area_size(70)
            .build_cartesian_2d(-0.5f64..n as f64 - 0.5, 0.0..max)
            .map_err(|x| e(&x))?;
        let labels: Vec<String> = r.scenes.iter().map(|(k, _)| k.clone()).collect();
        chart
            .configure_mesh()
            .disable_x_mesh()
            .y_desc("seconds (one worker)")
            .x_desc("scene")
            .x_labels(n + 1)
            .x_label_formatter(&|v| {
                let i = v.round();
                if (v - i).abs() > 1e-6 || i < 0.0 {
                    return String::new();
                }
                labels.get(i as usize).cloned().unwrap_or_default()
            })
            .draw()
            .map_err(|x| e(&x))?;
        for (si, st) in stages.iter().enumerate() {
            let colour = Palette99::pick(si).mix(0.9);
            let rects: Vec<Rectangle<(f64, f64)>> = r
                .scenes
                .iter()
                .enumerate()
                .map(|(i, (_, v))| {
                    let below: f64 = stages[..si]
                        .iter()
                        .map(|s| v.get(*s).copied().unwrap_or(0.0))
                        .sum();
                    let h = v.get(*st).copied().unwrap_or(0.0);
                    Rectangle::new(
                        [(i as f64 - 0.4, below), (i as f64 + 0.4, below + h)],
                        colour.filled(),
                    )
                })
                .collect();
            let share = r
                .stages
                .iter()
                .find(|s| s.stage == *st)
                .map_or(0.0, |s| s.share);
            chart
                .draw_series(rects)
                .map_err(|x| e(&x))?
                .label(format!(
                    "{st}{} ({:.1}%)",
                    if stale.contains(st) { ", stale" } else { "" },
                    100.0 * share
                ))
                .legend(move |(x, y)| {
                    Rectangle::new([(x, y - 5), (x + 12, y + 5)], colour.filled())
                });
        }
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::UpperRight)
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .label_font(("sans-serif", 15))
            .draw()
            .map_err(|x| e(&x))?;
        root.present().map_err(|x| e(&x))?;
    }
    Ok(path)
}
