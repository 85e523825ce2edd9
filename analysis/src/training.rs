//! `graspforge train-report`: the committed `training_metrics` of a store as a table, as JSON,
//! and as PNG learning curves (the loss on train and val per epoch, each loss term on val,
//! and the centre Spearman).

use std::path::{Path, PathBuf};

use arrow_array::Array;
use arrow_array::cast::AsArray;
use arrow_array::types::{Float64Type, UInt32Type};
use graspforge_pipeline::{Engine, PipelineError, Recipe};
use graspforge_schemas::train as schema;
use plotters::coord::types::RangedCoordf64;
use plotters::prelude::*;
use serde::Serialize;

/// One epoch: the train row and, if the recipe validates, the val row.
#[derive(Debug, Clone, Serialize)]
pub struct Epoch {
    pub epoch: u32,
    pub train: Terms,
    pub val: Option<Terms>,
    /// Spearman of predicted vs true GCS at the val clouds' grasp centres.
    pub centre_spearman: Option<f64>,
    /// From the commit's provenance; null for a commit that did not record its timings.
    pub train_examples_per_second: Option<f64>,
    /// Train and val passes together (provenance, as above).
    pub seconds: Option<f64>,
}

#[derive(Debug, Clone, Copy, Serialize)]
pub struct Terms {
    pub examples: u32,
    pub affordance: f64,
    pub approach: f64,
    pub grasp: f64,
    pub total: f64,
    pub lr: f64,
}

#[derive(Debug, Clone, Serialize)]
pub struct TrainingReport {
    pub epochs: Vec<Epoch>,
    /// Where the PNG curves were written, if asked.
    pub plots: Vec<PathBuf>,
}

/// Read the committed metrics of the recipe's `train` stage.
pub fn report(engine: &Engine, recipe: &Recipe) -> Result<TrainingReport, PipelineError> {
    let batches = engine.read_table(recipe, schema_stage(), schema::TRAINING_METRICS)?;
    // Timings live in the commit's provenance (they differ run to run; the table doesn't).
    let timings: std::collections::BTreeMap<String, f64> = engine
        .committed(recipe, schema_stage())?
        .into_iter()
        .flat_map(|e| e.provenance.timings)
        .collect();
    let seconds = |epoch: u32, split: &str| {
        timings
            .get(&schema::epoch_seconds_key(epoch, split))
            .copied()
    };
    if batches.is_empty() {
        return Err(PipelineError::Usage(
            "no committed `train` shard in this store: run a recipe with [stages.train]".into(),
        ));
    }
    let mut epochs: Vec<Epoch> = Vec::new();
    for b in &batches {
        let col = |n: &str| {
            b.column_by_name(n)
                .ok_or_else(|| PipelineError::Usage(format!("training_metrics: no column `{n}`")))
        };
        let f = |n: &str| col(n).map(|c| c.as_primitive::<Float64Type>().clone());
        let (epoch, split) = (
            col("epoch")?.as_primitive::<UInt32Type>().clone(),
            col("split")?.as_string::<i32>().clone(),
        );
        let examples = col("examples")?.as_primitive::<UInt32Type>().clone();
        let (aff, app, gr, tot, lr, rho) = (
            f("affordance")?,
            f("approach")?,
            f("grasp")?,
            f("total")?,
            f("lr")?,
            f("centre_spearman")?,
        );
        for i in 0..b.num_rows() {
            let t = Terms {
                examples: examples.value(i),
                affordance: aff.value(i),
                approach: app.value(i),
                grasp: gr.value(i),
                total: tot.value(i),
                lr: lr.value(i),
            };
            let e = epoch.value(i);
            if epochs.last().is_none_or(|x| x.epoch != e) {
                epochs.push(Epoch {
                    epoch: e,
                    train: t,
                    val: None,
                    centre_spearman: None,
                    train_examples_per_second: None,
                    seconds: None,
                });
            }
            let x = epochs.last_mut().expect("pushed");
            let secs = seconds(e, split.value(i));
            if let Some(s) = secs {
                *x.seconds.get_or_insert(0.0) += s;
            }
            match split.value(i) {
                "val" => {
                    x.val = Some(t);
                    x.centre_spearman = rho.is_valid(i).then(|| rho.value(i));
                }
                _ => {
                    x.train = t;
                    x.train_examples_per_second = secs.map(|s| t.examples as f64 / s.max(1e-9));
                }
            }
        }
    }
    Ok(TrainingReport {
        epochs,
        plots: Vec::new(),
    })
}

fn schema_stage() -> &'static str {
    graspforge_stages::names::TRAIN
}

pub fn render_text(r: &TrainingReport) -> String {
    let mut s = String::from(
        "epoch  train loss  val loss  val affordance  val approach  val grasp  centre ρ  train ex/s  seconds\n",
    );
    let o = |x: Option<f64>, p: usize| x.map_or("-".to_string(), |v| format!("{v:.p$}"));
    for e in &r.epochs {
        s += &format!(
            "{:>5}  {:>10.4}  {:>8}  {:>14}  {:>12}  {:>9}  {:>8}  {:>10}  {:>7}\n",
            e.epoch,
            e.train.total,
            o(e.val.map(|v| v.total), 4),
            o(e.val.map(|v| v.affordance), 5),
            o(e.val.map(|v| v.approach), 5),
            o(e.val.map(|v| v.grasp), 5),
            o(e.centre_spearman, 3),
            o(e.train_examples_per_second, 1),
            o(e.seconds, 1)
        );
    }
    if let (Some(a), Some(b)) = (r.epochs.first(), r.epochs.last())
        && let (Some(va), Some(vb)) = (a.val, b.val)
    {
        s += &format!(
            "\nval loss {:.4} → {:.4} ({:+.1}%) over {} epochs\n",
            va.total,
            vb.total,
            100.0 * (vb.total / va.total - 1.0),
            r.epochs.len()
        );
    }
    for p in &r.plots {
        s += &format!("wrote {}\n", p.display());
    }
    s
}

fn e<E: std::fmt::Debug>(x: E) -> String {
    format!("{x:?}")
}

type Series<'a> = (&'a str, RGBColor, Vec<(f64, f64)>);

/// Draw `series` (lines with dots, and a legend) on a chart whose y axis is `Y`.
fn lines<'a, Y>(
    chart: &mut ChartContext<'a, BitMapBackend<'a>, Cartesian2d<RangedCoordf64, Y>>,
    x: &str,
    y: &str,
    series: &[Series],
) -> Result<(), String>
where
    Y: Ranged<ValueType = f64> + plotters::coord::ranged1d::ValueFormatter<f64>,
{
    chart
        .configure_mesh()
        .x_desc(x)
        .y_desc(y)
        .draw()
        .map_err(e)?;
    for (name, colour, p) in series {
        let c = *colour;
        chart
            .draw_series(LineSeries::new(p.iter().copied(), c.stroke_width(2)))
            .map_err(e)?
            .label(*name)
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], c.stroke_width(2)));
        chart
            .draw_series(p.iter().map(|&(x, v)| Circle::new((x, v), 3, c.filled())))
            .map_err(e)?;
    }
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .draw()
        .map_err(e)
}

/// Lines of `series` over the epochs, on a log y axis if `log` and every value is positive.
fn curves(
    area: &DrawingArea<BitMapBackend, plotters::coord::Shift>,
    title: &str,
    y: &str,
    log: bool,
    series: &[Series],
) -> Result<(), String> {
    let (mut lo, mut hi, mut xmax) = (f64::INFINITY, f64::NEG_INFINITY, 1.0f64);
    for &(x, v) in series.iter().flat_map(|s| s.2.iter()) {
        lo = lo.min(v);
        hi = hi.max(v);
        xmax = xmax.max(x);
    }
    if !lo.is_finite() {
        (lo, hi) = (0.0, 1.0);
    }
    let mut builder = ChartBuilder::on(area);
    builder
        .caption(title, ("sans-serif", 20))
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(70);
    if log && lo > 0.0 {
        let mut chart = builder
            .build_cartesian_2d(0.0..xmax, ((lo * 0.9)..(hi * 1.1)).log_scale())
            .map_err(e)?;
        lines(&mut chart, "epoch", &format!("{y} (log)"), series)
    } else {
        let pad = ((hi - lo) * 0.08).max(1e-6);
        let mut chart = builder
            .build_cartesian_2d(0.0..xmax, (lo - pad)..(hi + pad))
            .map_err(e)?;
        lines(&mut chart, "epoch", y, series)
    }
}

const BLUE_: RGBColor = RGBColor(70, 110, 190);
const ORANGE: RGBColor = RGBColor(220, 120, 40);
const GREEN_: RGBColor = RGBColor(60, 150, 80);

/// Write `training-loss.png` (total loss on train and val; each val term relative to its
/// first epoch; the centre Spearman) into `dir`.
pub fn write_plots(r: &mut TrainingReport, dir: &Path) -> Result<(), String> {
    let path = crate::report::three_panels(dir, "training-loss.png", |panels| {
        let at = |f: &dyn Fn(&Epoch) -> Option<f64>| -> Vec<(f64, f64)> {
            r.epochs
                .iter()
                .filter_map(|x| f(x).map(|v| (x.epoch as f64 + 1.0, v)))
                .collect()
        };
        curves(
            &panels[0],
            "total loss",
            "weighted loss",
            true,
            &[
                ("train", BLUE_, at(&|x| Some(x.train.total))),
                ("val", ORANGE, at(&|x| x.val.map(|v| v.total))),
            ],
        )?;
        let first = r.epochs.iter().find_map(|x| x.val);
        let rel =
            |g: fn(&Terms) -> f64| at(&|x| x.val.zip(first).map(|(v, f)| g(&v) / g(&f).max(1e-12)));
        curves(
            &panels[1],
            "val loss terms (÷ epoch 1)",
            "relative loss",
            false,
            &[
                ("affordance", BLUE_, rel(|t| t.affordance)),
                ("approach", ORANGE, rel(|t| t.approach)),
                ("grasp", GREEN_, rel(|t| t.grasp)),
            ],
        )?;
        curves(
            &panels[2],
            "val: Spearman of affordance vs GCS at centres",
            "Spearman ρ",
            false,
            &[("centre ρ", BLUE_, at(&|x| x.centre_spearman))],
        )?;
        Ok(())
    })?;
    r.plots.push(path);
    Ok(())
}
