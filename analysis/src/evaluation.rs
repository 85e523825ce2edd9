//! `graspforge eval-report`: the committed `evaluation_summary` as a table (the paper's
//! Table III layout: AP Top-1 / 1% / 5% / 10% per method, split and cloud kind), as JSON, and
//! as PNG charts: AP Top-1 per method and split, the Top-k curve, and clutter removal.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use graspforge_pipeline::{Engine, PipelineError, Recipe};
use graspforge_schemas::evaluations::{self as schema, SummaryRow};
use graspforge_stages::columns::Rows;
use plotters::prelude::*;
use serde::Serialize;

/// One row of `evaluation_summary`.
pub type Metric = SummaryRow;

#[derive(Debug, Clone, Serialize)]
pub struct EvalReport {
    pub metrics: Vec<Metric>,
    pub plots: Vec<PathBuf>,
}

/// The k of an AP metric name, in percent (`top1` is 0, `top5pct` 5).
fn k_of(metric: &str) -> Option<f64> {
    if metric == "top1" {
        return Some(0.0);
    }
    metric
        .strip_prefix("top")?
        .strip_suffix("pct")?
        .parse()
        .ok()
}

fn stage_err(e: graspforge_pipeline::StageError) -> PipelineError {
    PipelineError::Usage(format!("{}: {e}", schema::EVALUATION_SUMMARY))
}

/// Read the committed summary of the recipe's `eval_summary` stage.
pub fn report(engine: &Engine, recipe: &Recipe) -> Result<EvalReport, PipelineError> {
    let batches = engine.read_table(
        recipe,
        graspforge_stages::names::EVAL_SUMMARY,
        schema::EVALUATION_SUMMARY,
    )?;
    if batches.is_empty() {
        return Err(PipelineError::Usage(
            "no committed `eval_summary` shard in this store: run a recipe with [stages.evaluate] and [stages.eval_summary]".into(),
        ));
    }
    let mut metrics = Vec::new();
    for b in &batches {
        let r = Rows::new(schema::EVALUATION_SUMMARY, b);
        for i in 0..r.len() {
            metrics.push(Metric {
                task: r.str("task", i).map_err(stage_err)?,
                method: r.str("method", i).map_err(stage_err)?,
                split: r.str("split", i).map_err(stage_err)?,
                cloud_kind: r.str("cloud_kind", i).map_err(stage_err)?,
                metric: r.str("metric", i).map_err(stage_err)?,
                value: r.opt_f64("value", i).map_err(stage_err)?,
                clouds: r.u32("clouds", i).map_err(stage_err)?,
                empty_clouds: r.u32("empty_clouds", i).map_err(stage_err)?,
                grasps: r.u32("grasps", i).map_err(stage_err)?,
                mean_kept: r.f64("mean_kept", i).map_err(stage_err)?,
            });
        }
    }
    Ok(EvalReport {
        metrics,
        plots: Vec::new(),
    })
}

impl EvalReport {
    pub fn value(
        &self,
        task: &str,
        method: &str,
        split: &str,
        kind: &str,
        metric: &str,
    ) -> Option<f64> {
        self.metrics
            .iter()
            .find(|m| {
                m.task == task
                    && m.method == method
                    && m.split == split
                    && m.cloud_kind == kind
                    && m.metric == metric
            })
            .and_then(|m| m.value)
    }
    /// The AP metrics the summary holds, Top-1 first, then by k.
    fn ap_metrics(&self) -> Vec<(String, f64)> {
        let mut m: Vec<(String, f64)> = self
            .metrics
            .iter()
            .filter(|m| m.task == "ap")
            .filter_map(|m| Some((m.metric.clone(), k_of(&m.metric)?)))
            .collect();
        m.sort_by(|a, b| a.1.total_cmp(&b.1));
        m.dedup();
        m
    }
    fn keys(&self, task: &str) -> Vec<(String, String)> {
        let mut k: Vec<(String, String)> = self
            .metrics
            .iter()
            .filter(|m| m.task == task)
            .map(|m| (m.split.clone(), m.cloud_kind.clone()))
            .collect();
        k.sort();
        k.dedup();
        k
    }
}

fn methods() -> [&'static str; 3] {
    schema::METHODS
}

pub fn render_text(r: &EvalReport) -> String {
    let o = |x: Option<f64>| x.map_or("-".to_string(), |v| format!("{v:.2}"));
    let mut s = String::from(
        "AP (%): per cloud, successes ÷ executed among the top 1 / top k% of the kept grasps, averaged over clouds\n",
    );
    let ap = r.ap_metrics();
    s += &format!("{:>8} {:>5} {:>7}", "split", "cloud", "method");
    for (_, k) in &ap {
        let head = if *k == 0.0 {
            "Top-1".to_string()
        } else {
            format!("Top-{k}%")
        };
        s += &format!(" {head:>7}");
    }
    s += &format!(" {:>6} {:>8} {:>10}\n", "clouds", "no grasp", "kept/cloud");
    for (split, kind) in r.keys("ap") {
        for m in methods() {
            s += &format!("{split:>8} {kind:>5} {m:>7}");
            for (name, _) in &ap {
                s += &format!(" {:>7}", o(r.value("ap", m, &split, &kind, name)));
            }
            let info = r.metrics.iter().find(|x| {
                x.task == "ap" && x.method == m && x.split == split && x.cloud_kind == kind
            });
            s += &format!(
                " {:>6} {:>8} {:>10.1}\n",
                info.map_or(0, |x| x.clouds),
                info.map_or(0, |x| x.empty_clouds),
                info.map_or(0.0, |x| x.mean_kept)
            );
        }
    }
    let clutter = r.keys("clutter");
    if !clutter.is_empty() {
        s += "\nclutter removal: GSR = successes ÷ attempts, DR = objects removed ÷ objects (%)\n";
        s += &format!(
            "{:>8} {:>7} {:>7} {:>7} {:>7} {:>9}\n",
            "split", "method", "GSR", "DR", "scenes", "attempts"
        );
        for (split, kind) in clutter {
            for m in methods() {
                let info = r.metrics.iter().find(|x| {
                    x.task == "clutter" && x.method == m && x.split == split && x.metric == "gsr"
                });
                s += &format!(
                    "{:>8} {:>7} {:>7} {:>7} {:>7} {:>9}\n",
                    split,
                    m,
                    o(r.value("clutter", m, &split, &kind, "gsr")),
                    o(r.value("clutter", m, &split, &kind, "dr")),
                    info.map_or(0, |x| x.clouds),
                    info.map_or(0, |x| x.grasps)
                );
            }
        }
    }
    for p in &r.plots {
        s += &format!("wrote {}\n", p.display());
    }
    s
}

fn e<E: std::fmt::Debug>(x: E) -> String {
    format!("{x:?}")
}

const COLOURS: [RGBColor; 3] = [
    RGBColor(70, 110, 190),
    RGBColor(220, 120, 40),
    RGBColor(150, 150, 150),
];

/// Grouped bars: per group (x), one bar per method, in percent.
fn grouped(
    area: &DrawingArea<BitMapBackend, plotters::coord::Shift>,
    title: &str,
    groups: &[String],
    values: &[[Option<f64>; 3]],
) -> Result<(), String> {
    let n = groups.len().max(1);
    let mut chart = ChartBuilder::on(area)
        .caption(title, ("sans-serif", 20))
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(50)
        // Below 0: a band for the group labels, inside the plot so they line up with it.
        .build_cartesian_2d(0.0..n as f64, -9.0..100.0)
        .map_err(e)?;
    chart
        .configure_mesh()
        .disable_x_mesh()
        .x_labels(0)
        .y_desc("%")
        .y_label_formatter(&|v| {
            if *v < 0.0 {
                String::new()
            } else {
                format!("{v:.0}")
            }
        })
        .draw()
        .map_err(e)?;
    for (g, label) in groups.iter().enumerate() {
        chart
            .draw_series(std::iter::once(Text::new(
                label.clone(),
                (g as f64 + 0.15, -2.5),
                ("sans-serif", 14),
            )))
            .map_err(e)?;
    }
    for (k, m) in methods().iter().enumerate() {
        let c = COLOURS[k];
        chart
            .draw_series(values.iter().enumerate().filter_map(|(g, v)| {
                let x0 = g as f64 + 0.15 + 0.23 * k as f64;
                v[k].map(|y| Rectangle::new([(x0, 0.0), (x0 + 0.2, y)], c.filled()))
            }))
            .map_err(e)?
            .label(*m)
            .legend(move |(x, y)| Rectangle::new([(x, y - 5), (x + 12, y + 5)], c.filled()));
    }
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .draw()
        .map_err(e)
}

/// Write `evaluation.png` into `dir`: AP Top-1 per (split, cloud kind) and method; AP
/// against k (Top-1 at 0, then 1, 5, 10%) per method and split; GSR and DR per method.
pub fn write_plots(r: &mut EvalReport, dir: &Path) -> Result<(), String> {
    let path = crate::report::three_panels(dir, "evaluation.png", |panels| {
        let keys = r.keys("ap");
        let groups: Vec<String> = keys.iter().map(|(s, k)| format!("{s} {k}")).collect();
        let values: Vec<[Option<f64>; 3]> = keys
            .iter()
            .map(|(s, k)| methods().map(|m| r.value("ap", m, s, k, "top1")))
            .collect();
        grouped(&panels[0], "AP Top-1", &groups, &values)?;
        // The Top-k curve.
        let ap = r.ap_metrics();
        let xmax = ap.last().map_or(10.0, |a| a.1).max(1.0) * 1.05;
        let mut chart = ChartBuilder::on(&panels[1])
            .caption("AP against k (Top-1 at k = 0)", ("sans-serif", 20))
            .margin(12)
            .x_label_area_size(40)
            .y_label_area_size(50)
            .build_cartesian_2d(0.0..xmax, 0.0..100.0)
            .map_err(e)?;
        chart
            .configure_mesh()
            .x_desc("top k (% of kept grasps)")
            .y_desc("AP, %")
            .draw()
            .map_err(e)?;
        let mut curves: BTreeMap<(usize, String), Vec<(f64, f64)>> = BTreeMap::new();
        for (k, m) in methods().iter().enumerate() {
            for (s, kind) in &keys {
                for (metric, x) in &ap {
                    if let Some(v) = r.value("ap", m, s, kind, metric) {
                        curves
                            .entry((k, format!("{m} {s} {kind}")))
                            .or_default()
                            .push((*x, v));
                    }
                }
            }
        }
        for ((k, name), pts) in curves {
            let c = COLOURS[k];
            let dashed = name.contains("novel");
            let style = if dashed {
                c.mix(0.6).stroke_width(2)
            } else {
                c.stroke_width(2)
            };
            chart
                .draw_series(LineSeries::new(pts.clone(), style))
                .map_err(e)?
                .label(name)
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], style));
            chart
                .draw_series(pts.iter().map(|&p| Circle::new(p, 3, c.filled())))
                .map_err(e)?;
        }
        chart
            .configure_series_labels()
            .label_font(("sans-serif", 11))
            .background_style(WHITE.mix(0.8))
            .border_style(BLACK)
            .draw()
            .map_err(e)?;
        let ck = r.keys("clutter");
        let groups: Vec<String> = ck
            .iter()
            .flat_map(|(s, _)| [format!("GSR {s}"), format!("DR {s}")])
            .collect();
        let values: Vec<[Option<f64>; 3]> = ck
            .iter()
            .flat_map(|(s, k)| {
                ["gsr", "dr"].map(|metric| methods().map(|m| r.value("clutter", m, s, k, metric)))
            })
            .collect();
        grouped(&panels[2], "clutter removal", &groups, &values)?;
        Ok(())
    })?;
    r.plots.push(path);
    Ok(())
}
