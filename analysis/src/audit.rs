//! `graspforge audit`: the label statistics a user asks for, aggregated with polars — counts at
//! every stage and what each rule removed, success rate per object, per difficulty level and
//! per scene, the outcome mix, coverage of the 800 approach classes, success by angle × depth,
//! score histograms, and anomalies (objects at 0% or 100% success, scenes with a zero GCS
//! range). Reads one scene's candidates at a time; the other tables are one row per trial,
//! object or centre.

use std::collections::{BTreeMap, BTreeSet, HashMap};

use graspforge_pipeline::engine::StageStatus;
use graspforge_pipeline::{Engine, PipelineError, Recipe};
use graspforge_schemas::{
    candidates as cschema, objects as oschema, scenes as sschema, scores as scschema,
    simulations as simschema,
};
use graspforge_stages::columns::Rows;
use graspforge_stages::names;
use polars::prelude::*;
use serde::Serialize;

#[derive(Debug, Clone, Serialize)]
pub struct Rate {
    pub key: String,
    pub trials: u64,
    pub successes: u64,
    pub rate: f64,
}

#[derive(Debug, Clone, Serialize)]
pub struct AuditReport {
    pub store: String,
    /// Per stage: committed shards, rows per table, metric totals (rules' removals included).
    pub stages: Vec<StageStatus>,
    /// Which simulated label the rates use.
    pub label: String,
    pub trials: u64,
    pub successes: u64,
    pub per_object: Vec<Rate>,
    pub per_level: Vec<Rate>,
    pub per_scene: Vec<Rate>,
    /// Outcome → count, per procedure.
    pub outcomes: BTreeMap<String, BTreeMap<String, u64>>,
    /// Approach classes (of 800) with any candidate, with a simulated trial, with a success.
    pub classes_with_candidates: usize,
    pub classes_simulated: usize,
    pub classes_with_success: usize,
    /// Success rate by angle index (rows) × depth index (columns); NaN where no trial.
    pub angle_depth: Vec<Vec<f64>>,
    /// Histograms of normalised GCS and ADS (released) in 10 bins over [0, 1].
    pub gcs_histogram: Vec<u64>,
    pub ads_histogram: Vec<u64>,
    /// Label robustness: per object, sampled trials re-run from a pose moved 1 mm and turned
    /// 1°, and how many changed label.
    pub robustness: Vec<graspforge_stages::study::Robustness>,
    /// Fraction of flips above which an object is an anomaly.
    pub flip_threshold: f64,
    pub anomalies: Vec<String>,
    /// The committed evaluation of a trained model (`evaluate`, `eval_summary`), if the recipe
    /// has one.
    pub evaluation: Option<crate::evaluation::EvalReport>,
}

/// How the audit checks label robustness.
#[derive(Debug, Clone, Copy)]
pub struct RobustnessCheck {
    /// Simulated candidates to re-run from a perturbed pose (0 = skip the check).
    pub samples: usize,
    /// Flip fraction above which an object is flagged (over at least 3 samples).
    pub threshold: f64,
}

impl Default for RobustnessCheck {
    fn default() -> Self {
        RobustnessCheck {
            samples: 200,
            threshold: 0.25,
        }
    }
}

/// Re-run a seeded sample of the stored trials from poses moved 1 mm and turned 1°.
fn label_robustness(
    engine: &Engine,
    recipe: &Recipe,
    label: &str,
    check: RobustnessCheck,
) -> Result<Vec<graspforge_stages::study::Robustness>, PipelineError> {
    use graspforge_stages::simulate::{NAME as SIM, SimulateParams};
    use graspforge_stages::study::{robustness, stored_trials};
    use graspforge_stages::trial::Procedure;
    if check.samples == 0 {
        return Ok(Vec::new());
    }
    let Some(stage) = recipe.stages.iter().find(|s| s.name == SIM) else {
        return Ok(Vec::new());
    };
    let p: SimulateParams = serde_json::from_value(stage.params_json.clone())
        .map_err(|e| PipelineError::Usage(format!("simulate parameters: {e}")))?;
    let model = graspforge_stages::inputs::recipe_gripper(
        recipe
            .stages
            .iter()
            .map(|s| (s.name.as_str(), &s.params_json)),
    )
    .and_then(|g| graspforge_stages::simulate::gripper_model(&g))
    .map_err(|e| PipelineError::Usage(e.to_string()))?;
    let procedure =
        Procedure::parse(label).ok_or_else(|| PipelineError::Usage(format!("label {label:?}")))?;
    let scenes: Vec<String> = engine
        .planned(recipe)?
        .iter()
        .find(|sp| sp.name() == SIM)
        .map(|sp| sp.shards.iter().map(|s| s.plan.id.clone()).collect())
        .unwrap_or_default();
    let trials = engine.with_inputs(recipe, |inputs| {
        let mut all = Vec::new();
        for s in &scenes {
            let ctx = graspforge_pipeline::ShardContext {
                recipe_seed: recipe.seed,
                seed: graspforge_pipeline::derive_seed(recipe.seed, SIM, s),
                inputs,
                progress: &graspforge_pipeline::NoProgress,
                scratch: &graspforge_pipeline::NoScratch,
            };
            match stored_trials(&ctx, s) {
                Ok(t) => all.extend(t),
                // A scene not simulated yet has no trials to re-run.
                Err(e) if e.to_string().contains("is not committed") => {}
                Err(e) => return Err(serr(e)),
            }
        }
        Ok(all)
    })??;
    Ok(robustness(
        &trials,
        &model,
        procedure,
        &p,
        check.samples,
        recipe.seed,
        (1.0, 1.0),
    ))
}

fn perr(e: PolarsError) -> PipelineError {
    PipelineError::Usage(format!("polars: {e}"))
}

fn serr(e: graspforge_pipeline::StageError) -> PipelineError {
    PipelineError::Usage(e.to_string())
}

fn rates(df: &DataFrame, by: &str) -> Result<Vec<Rate>, PipelineError> {
    let g = df
        .clone()
        .lazy()
        .group_by([col(by)])
        .agg([
            len().cast(DataType::UInt64).alias("trials"),
            col("score").sum().cast(DataType::UInt64).alias("successes"),
        ])
        .sort([by], Default::default())
        .collect()
        .map_err(perr)?;
    let keys_col = g
        .column(by)
        .map_err(perr)?
        .cast(&DataType::String)
        .map_err(perr)?;
    let keys: Vec<String> = keys_col
        .str()
        .map_err(perr)?
        .iter()
        .map(|k| k.unwrap_or("").to_string())
        .collect();
    let t = g
        .column("trials")
        .map_err(perr)?
        .u64()
        .map_err(perr)?
        .clone();
    let s = g
        .column("successes")
        .map_err(perr)?
        .u64()
        .map_err(perr)?
        .clone();
    Ok(keys
        .into_iter()
        .zip(t.into_no_null_iter().zip(s.into_no_null_iter()))
        .map(|(key, (trials, successes))| Rate {
            key,
            trials,
            successes,
            rate: successes as f64 / trials.max(1) as f64,
        })
        .collect())
}

fn histogram(values: impl Iterator<Item = f64>) -> Vec<u64> {
    let mut h = vec![0u64; 10];
    for v in values {
        h[((v * 10.0).floor() as usize).min(9)] += 1;
    }
    h
}

/// Audit the dataset `recipe` describes in `engine`'s store, rating the `label` procedure.
pub fn audit(
    engine: &Engine,
    recipe: &Recipe,
    label: &str,
    check: RobustnessCheck,
) -> Result<AuditReport, PipelineError> {
    let status = engine.status(recipe)?;
    // instance → object per scene, object → level.
    let mut level: HashMap<String, u32> = HashMap::new();
    for b in engine.read_table(recipe, graspforge_stages::names::OBJECTS, oschema::OBJECTS)? {
        let r = Rows::new(oschema::OBJECTS, &b);
        use arrow_array::cast::AsArray;
        let lv = b
            .column_by_name("level")
            .ok_or_else(|| PipelineError::Usage("objects: no level".into()))?
            .as_primitive::<arrow_array::types::UInt8Type>()
            .clone();
        for i in 0..r.len() {
            level.insert(r.str("object_id", i).map_err(serr)?, lv.value(i) as u32);
        }
    }
    let mut object_of: HashMap<(String, u32), String> = HashMap::new();
    for b in engine.read_table(
        recipe,
        graspforge_stages::names::SCENES,
        sschema::SCENE_OBJECTS,
    )? {
        let r = Rows::new(sschema::SCENE_OBJECTS, &b);
        for i in 0..r.len() {
            object_of.insert(
                (
                    r.str("scene_id", i).map_err(serr)?,
                    r.u32("instance_id", i).map_err(serr)?,
                ),
                r.str("object_id", i).map_err(serr)?,
            );
        }
    }
    // One row per trial.
    let (mut scene, mut object, mut lvl, mut score, mut angle, mut depth) =
        (vec![], vec![], vec![], vec![], vec![], vec![]);
    let mut outcomes: BTreeMap<String, BTreeMap<String, u64>> = BTreeMap::new();
    let mut simulated_keys: BTreeSet<(String, u32, u32, u8)> = BTreeSet::new();
    let mut success_keys: BTreeSet<(String, u32, u32, u8)> = BTreeSet::new();
    let sims = engine.read_table(
        recipe,
        graspforge_stages::names::SIMULATE,
        simschema::SIMULATIONS,
    )?;
    for b in &sims {
        let r = Rows::new(simschema::SIMULATIONS, b);
        use arrow_array::Array;
        use arrow_array::cast::AsArray;
        let sc = b
            .column_by_name(&format!("{label}_score"))
            .ok_or_else(|| PipelineError::Usage(format!("simulations: no {label}_score")))?
            .as_primitive::<arrow_array::types::UInt8Type>()
            .clone();
        for proc_ in ["tug", "released"] {
            let o = b
                .column_by_name(&format!("{proc_}_outcome"))
                .map(|c| c.as_string::<i32>().clone());
            if let Some(o) = o {
                for i in 0..o.len() {
                    if !o.is_null(i) {
                        *outcomes
                            .entry(proc_.into())
                            .or_default()
                            .entry(o.value(i).into())
                            .or_default() += 1;
                    }
                }
            }
        }
        for i in 0..r.len() {
            if sc.is_null(i) {
                continue;
            }
            let s = r.str("scene_id", i).map_err(serr)?;
            let inst = r.u32("instance_id", i).map_err(serr)?;
            let obj = object_of
                .get(&(s.clone(), inst))
                .cloned()
                .unwrap_or_else(|| format!("?{inst}"));
            let k = (
                s.clone(),
                inst,
                r.u32("centre_id", i).map_err(serr)?,
                r.u8("direction_index", i).map_err(serr)?,
            );
            simulated_keys.insert(k.clone());
            if sc.value(i) == 1 {
                success_keys.insert(k);
            }
            lvl.push(level.get(&obj).copied().unwrap_or(0));
            object.push(obj);
            scene.push(s);
            score.push(sc.value(i) as u32);
            angle.push(r.u8("angle_index", i).map_err(serr)? as u32);
            depth.push(r.u8("depth_index", i).map_err(serr)? as u32);
        }
    }
    let trials = score.len() as u64;
    let successes = score.iter().map(|&s| s as u64).sum();
    let df = DataFrame::new_infer_height(vec![
        Column::new("scene".into(), scene),
        Column::new("object".into(), object),
        Column::new("level".into(), lvl),
        Column::new("score".into(), score.clone()),
        Column::new("angle".into(), angle.clone()),
        Column::new("depth".into(), depth.clone()),
    ])
    .map_err(perr)?;
    let (per_object, per_level, per_scene) = if trials > 0 {
        (
            rates(&df, "object")?,
            rates(&df, "level")?,
            rates(&df, "scene")?,
        )
    } else {
        (vec![], vec![], vec![])
    };
    // Angle × depth.
    let (na, nd) = (
        angle.iter().max().map_or(0, |m| m + 1) as usize,
        depth.iter().max().map_or(0, |m| m + 1) as usize,
    );
    let mut cell = vec![vec![(0u64, 0u64); nd]; na];
    for i in 0..score.len() {
        let c = &mut cell[angle[i] as usize][depth[i] as usize];
        c.0 += 1;
        c.1 += score[i] as u64;
    }
    let angle_depth = cell
        .iter()
        .map(|r| {
            r.iter()
                .map(|&(t, s)| {
                    if t == 0 {
                        f64::NAN
                    } else {
                        s as f64 / t as f64
                    }
                })
                .collect()
        })
        .collect();
    // Approach classes: candidates scene by scene (the big table), the class of each
    // simulated and successful (centre, direction).
    let mut with_candidates: BTreeSet<u16> = BTreeSet::new();
    let mut simulated_classes: BTreeSet<u16> = BTreeSet::new();
    let mut success_classes: BTreeSet<u16> = BTreeSet::new();
    let scenes: Vec<String> = status
        .stages
        .iter()
        .find(|s| s.stage == names::CANDIDATES)
        .map(|_| {
            engine
                .planned(recipe)
                .map(|p| {
                    p.iter()
                        .find(|s| s.name() == names::CANDIDATES)
                        .map(|s| s.shards.iter().map(|k| k.plan.id.clone()).collect())
                        .unwrap_or_default()
                })
                .unwrap_or_default()
        })
        .unwrap_or_default();
    engine.with_inputs(recipe, |inputs| -> Result<(), PipelineError> {
        for s in &scenes {
            let Ok(batches) =
                inputs.read(graspforge_stages::names::CANDIDATES, s, cschema::CANDIDATES)
            else {
                continue;
            };
            for b in batches {
                let r = Rows::new(cschema::CANDIDATES, &b);
                use arrow_array::cast::AsArray;
                let cls = b
                    .column_by_name("approach_class")
                    .ok_or_else(|| PipelineError::Usage("candidates: no approach_class".into()))?
                    .as_primitive::<arrow_array::types::UInt16Type>()
                    .clone();
                for i in 0..r.len() {
                    let c = cls.value(i);
                    with_candidates.insert(c);
                    let k = (
                        s.clone(),
                        r.u32("instance_id", i).map_err(serr)?,
                        r.u32("centre_id", i).map_err(serr)?,
                        r.u8("direction_index", i).map_err(serr)?,
                    );
                    if simulated_keys.contains(&k) {
                        simulated_classes.insert(c);
                    }
                    if success_keys.contains(&k) {
                        success_classes.insert(c);
                    }
                }
            }
        }
        Ok(())
    })??;
    // Score histograms and zero-range scenes.
    let mut gcs = Vec::new();
    let mut zero_range: BTreeSet<String> = BTreeSet::new();
    for b in engine.read_table(
        recipe,
        graspforge_stages::names::SCORES,
        scschema::CENTRE_SCORES,
    )? {
        let r = Rows::new(scschema::CENTRE_SCORES, &b);
        use arrow_array::Array;
        use arrow_array::cast::AsArray;
        let g = b
            .column_by_name("gcs_normalised")
            .ok_or_else(|| PipelineError::Usage("centre_scores: no gcs_normalised".into()))?
            .as_primitive::<arrow_array::types::Float64Type>()
            .clone();
        for i in 0..r.len() {
            if r.bool("gcs_range_zero", i).map_err(serr)? {
                zero_range.insert(r.str("scene_id", i).map_err(serr)?);
            }
            if !g.is_null(i) {
                gcs.push(g.value(i));
            }
        }
    }
    let mut ads = Vec::new();
    for b in engine.read_table(
        recipe,
        graspforge_stages::names::SCORES,
        scschema::DIRECTION_SCORES,
    )? {
        use arrow_array::Array;
        use arrow_array::cast::AsArray;
        let a = b
            .column_by_name("ads_released_normalised")
            .ok_or_else(|| {
                PipelineError::Usage("direction_scores: no ads_released_normalised".into())
            })?
            .as_primitive::<arrow_array::types::Float64Type>()
            .clone();
        ads.extend((0..a.len()).filter(|&i| !a.is_null(i)).map(|i| a.value(i)));
    }
    let mut anomalies = Vec::new();
    for r in &per_object {
        if r.trials >= 5 && (r.successes == 0 || r.successes == r.trials) {
            anomalies.push(format!(
                "object {}: {} of {} trials succeed ({:.0}%)",
                r.key,
                r.successes,
                r.trials,
                100.0 * r.rate
            ));
        }
    }
    for s in &zero_range {
        anomalies.push(format!(
            "scene {s}: zero GCS range (every centre scores the same; normalised GCS is null)"
        ));
    }
    let robustness = label_robustness(engine, recipe, label, check)?;
    for r in &robustness {
        let rate = r.rate().unwrap_or(0.0);
        if r.decided() >= 3 && rate > check.threshold {
            anomalies.push(format!(
                "object {}: {} of {} labels flip when the grasp moves 1 mm and turns 1° ({:.0}% > {:.0}%)",
                r.object,
                r.flipped,
                r.decided(),
                100.0 * rate,
                100.0 * check.threshold
            ));
        }
    }
    Ok(AuditReport {
        store: status.store.clone(),
        stages: status.stages,
        label: label.into(),
        trials,
        successes,
        per_object,
        per_level,
        per_scene,
        outcomes,
        classes_with_candidates: with_candidates.len(),
        classes_simulated: simulated_classes.len(),
        classes_with_success: success_classes.len(),
        angle_depth,
        gcs_histogram: histogram(gcs.into_iter()),
        ads_histogram: histogram(ads.into_iter()),
        robustness,
        flip_threshold: check.threshold,
        anomalies,
        evaluation: recipe
            .stages
            .iter()
            .any(|s| s.name == graspforge_stages::names::EVAL_SUMMARY)
            .then(|| crate::evaluation::report(engine, recipe).ok())
            .flatten(),
    })
}

fn bar(n: u64, max: u64) -> String {
    "█".repeat(((n as f64 / max.max(1) as f64) * 30.0).round() as usize)
}

/// The terminal summary.
pub fn render_text(a: &AuditReport) -> String {
    use std::fmt::Write;
    let mut s = String::new();
    let _ = writeln!(s, "audit of {} (label: {})", a.store, a.label);
    let _ = writeln!(
        s,
        "\nstages (rows, shard time and throughput, and what each rule removed):"
    );
    for st in &a.stages {
        let rows: Vec<String> = st.rows.iter().map(|(t, n)| format!("{t} {n}")).collect();
        let _ = writeln!(s, "  {:<11} {}", st.stage, rows.join(", "));
        let _ = writeln!(
            s,
            "  {:<11}   {} shards in {:.1} s of shard time ({:.2} shards/s per worker)",
            "",
            st.committed,
            st.shard_seconds,
            st.committed as f64 / st.shard_seconds.max(1e-9)
        );
        if let Some(t) = st.metrics.get("trials") {
            let _ = writeln!(
                s,
                "  {:<11}   {:.1} trials/s per worker",
                "",
                t / st.shard_seconds.max(1e-9)
            );
        }
        let removed: Vec<String> = st
            .metrics
            .iter()
            .filter(|(k, _)| k.starts_with("rejects.") || k.starts_with("candidates."))
            .map(|(k, v)| format!("{} {}", k.split_once('.').map_or(k.as_str(), |x| x.1), v))
            .collect();
        if !removed.is_empty() {
            let _ = writeln!(s, "  {:<11}   {}", "", removed.join(", "));
        }
    }
    let _ = writeln!(
        s,
        "\n{} trials, {} successes ({:.1}%)",
        a.trials,
        a.successes,
        100.0 * a.successes as f64 / a.trials.max(1) as f64
    );
    for (proc_, mix) in &a.outcomes {
        let max = mix.values().copied().max().unwrap_or(1);
        let _ = writeln!(s, "\noutcomes, {proc_}:");
        for (o, n) in mix {
            let _ = writeln!(s, "  {o:<13} {n:>7} {}", bar(*n, max));
        }
    }
    for (title, rows) in [
        ("per difficulty level", &a.per_level),
        ("per scene", &a.per_scene),
        ("per object", &a.per_object),
    ] {
        let _ = writeln!(s, "\nsuccess {title}:");
        for r in rows.iter() {
            let _ = writeln!(
                s,
                "  {:<28} {:>5}/{:<5} {:>5.1}% {}",
                r.key,
                r.successes,
                r.trials,
                100.0 * r.rate,
                bar((r.rate * 1000.0) as u64, 1000)
            );
        }
    }
    let _ = writeln!(
        s,
        "\napproach classes of 800: {} with candidates, {} simulated, {} with a success",
        a.classes_with_candidates, a.classes_simulated, a.classes_with_success
    );
    let _ = writeln!(s, "\nsuccess by angle (rows) × depth (columns), %:");
    for (i, row) in a.angle_depth.iter().enumerate() {
        let cells: Vec<String> = row
            .iter()
            .map(|v| {
                if v.is_nan() {
                    "    -".into()
                } else {
                    format!("{:5.0}", 100.0 * v)
                }
            })
            .collect();
        let _ = writeln!(s, "  a{i:<2} {}", cells.join(""));
    }
    for (title, h) in [
        ("normalised GCS", &a.gcs_histogram),
        ("normalised ADS (released)", &a.ads_histogram),
    ] {
        let max = h.iter().copied().max().unwrap_or(1);
        let _ = writeln!(s, "\n{title} histogram:");
        for (i, n) in h.iter().enumerate() {
            let _ = writeln!(
                s,
                "  {:.1}–{:.1} {n:>7} {}",
                i as f64 / 10.0,
                (i + 1) as f64 / 10.0,
                bar(*n, max)
            );
        }
    }
    if !a.robustness.is_empty() {
        let (n, f, u) = a.robustness.iter().fold((0, 0, 0), |(n, f, u), r| {
            (n + r.decided(), f + r.flipped, u + r.unknown)
        });
        let _ = writeln!(
            s,
            "\nlabel robustness: {f} of {n} sampled trials change label when the grasp moves 1 mm and turns 1° ({:.1}%); {u} more unknown (a re-run was unstable); objects flagged above {:.0}%:",
            100.0 * f as f64 / n.max(1) as f64,
            100.0 * a.flip_threshold
        );
        let mut worst: Vec<_> = a.robustness.iter().filter(|r| r.flipped > 0).collect();
        worst.sort_by(|x, y| {
            let rate = |r: &graspforge_stages::study::Robustness| r.rate().unwrap_or(0.0);
            rate(y).total_cmp(&rate(x)).then(x.object.cmp(&y.object))
        });
        for r in worst.iter().take(10) {
            let _ = writeln!(
                s,
                "  {:<24} {:>3} of {:>3} flip",
                r.object,
                r.flipped,
                r.decided()
            );
        }
    }
    let _ = writeln!(s, "\nanomalies:");
    if a.anomalies.is_empty() {
        let _ = writeln!(s, "  none");
    }
    for x in &a.anomalies {
        let _ = writeln!(s, "  {x}");
    }
    s
}
