//! The audit as an HTML report with PNG plots (plotters), for a person to open offline:
//! `OUT/index.html` next to its images. Text in the plots uses the embedded DejaVu Sans
//! (fonts/, its licence beside it), so the report looks the same on any machine.

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use plotters::prelude::*;
use plotters::style::FontStyle;

use crate::audit::{AuditReport, Rate, render_text};

static FONT: OnceLock<Result<(), String>> = OnceLock::new();

pub(crate) fn font() -> Result<(), String> {
    FONT.get_or_init(|| {
        plotters::style::register_font(
            "sans-serif",
            FontStyle::Normal,
            include_bytes!("../fonts/DejaVuSans.ttf"),
        )
        .map_err(|_| "the embedded font does not load".to_string())
    })
    .clone()
}

type Plot = Result<(), String>;

/// One drawing area of a PNG.
pub(crate) type Panel<'a> = DrawingArea<BitMapBackend<'a>, plotters::coord::Shift>;

/// Write `dir/file`, a 1500 × 460 PNG of three panels side by side that `draw` fills (the
/// learning curves, the evaluation); returns its path.
pub(crate) fn three_panels(
    dir: &Path,
    file: &str,
    draw: impl FnOnce(&[Panel]) -> Plot,
) -> Result<PathBuf, String> {
    font()?;
    std::fs::create_dir_all(dir).map_err(|x| format!("{}: {x}", dir.display()))?;
    let path = dir.join(file);
    {
        let root = BitMapBackend::new(&path, (1500, 460)).into_drawing_area();
        root.fill(&WHITE).map_err(e)?;
        draw(&root.split_evenly((1, 3)))?;
        root.present().map_err(e)?;
    }
    Ok(path)
}

fn e<E: std::fmt::Debug>(x: E) -> String {
    format!("{x:?}")
}

/// Bars of `values` with category `labels`.
fn bars(path: &Path, title: &str, labels: &[String], values: &[f64], y: &str) -> Plot {
    let root = BitMapBackend::new(path, (900, 420)).into_drawing_area();
    root.fill(&WHITE).map_err(e)?;
    let max = values.iter().cloned().fold(0.0, f64::max).max(1e-9) * 1.1;
    let n = values.len().max(1);
    let mut chart = ChartBuilder::on(&root)
        .caption(title, ("sans-serif", 22))
        .margin(12)
        .x_label_area_size(if n > 12 { 110 } else { 40 })
        .y_label_area_size(60)
        .build_cartesian_2d((0..(n - 1).max(1)).into_segmented(), 0.0..max)
        .map_err(e)?;
    chart
        .configure_mesh()
        .disable_x_mesh()
        .y_desc(y)
        .x_labels(n)
        .x_label_style(("sans-serif", 12).into_font().transform(if n > 12 {
            FontTransform::Rotate90
        } else {
            FontTransform::None
        }))
        .x_label_formatter(&|v| match v {
            SegmentValue::CenterOf(i) => labels.get(*i).cloned().unwrap_or_default(),
            _ => String::new(),
        })
        .draw()
        .map_err(e)?;
    chart
        .draw_series(
            Histogram::vertical(&chart)
                .style(RGBColor(70, 110, 190).filled())
                .margin(4)
                .data(values.iter().enumerate().map(|(i, v)| (i, *v))),
        )
        .map_err(e)?;
    root.present().map_err(e)
}

/// Success rate by angle × depth as a heat map.
fn heat(path: &Path, cells: &[Vec<f64>]) -> Plot {
    let root = BitMapBackend::new(path, (900, 420)).into_drawing_area();
    root.fill(&WHITE).map_err(e)?;
    let (na, nd) = (
        cells.len().max(1),
        cells.first().map_or(1, |r| r.len().max(1)),
    );
    let mut chart = ChartBuilder::on(&root)
        .caption("tug success by angle × depth", ("sans-serif", 22))
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(60)
        .build_cartesian_2d(0..nd, 0..na)
        .map_err(e)?;
    chart
        .configure_mesh()
        .disable_mesh()
        .x_desc("depth index (D = 0.01·(d+1) m)")
        .y_desc("angle index (π·a/12)")
        .draw()
        .map_err(e)?;
    chart
        .draw_series(cells.iter().enumerate().flat_map(|(a, row)| {
            row.iter().enumerate().map(move |(d, v)| {
                let c = if v.is_nan() {
                    RGBColor(230, 230, 230)
                } else {
                    let t = v.clamp(0.0, 1.0);
                    RGBColor(
                        (250.0 - 200.0 * t) as u8,
                        (240.0 - 90.0 * t) as u8,
                        (230.0 - 30.0 * t) as u8,
                    )
                };
                Rectangle::new([(d, a), (d + 1, a + 1)], c.filled())
            })
        }))
        .map_err(e)?;
    root.present().map_err(e)
}

/// The `n` rows with the most trials, in key order.
fn most_trials(mut rows: Vec<Rate>, n: usize) -> Vec<Rate> {
    rows.sort_by(|x, y| y.trials.cmp(&x.trials).then(x.key.cmp(&y.key)));
    rows.truncate(n);
    rows.sort_by(|x, y| x.key.cmp(&y.key));
    rows
}

fn rate_bars(path: &Path, title: &str, rows: &[Rate]) -> Plot {
    percent_bars(path, title, rows, "success, %")
}

fn percent_bars(path: &Path, title: &str, rows: &[Rate], unit: &str) -> Plot {
    // Object ids lose their set prefix (builtin/, a folder) to fit under the bars.
    let labels: Vec<String> = rows
        .iter()
        .map(|r| r.key.rsplit('/').next().unwrap_or(&r.key).to_string())
        .collect();
    let values: Vec<f64> = rows.iter().map(|r| 100.0 * r.rate).collect();
    bars(path, title, &labels, &values, unit)
}

fn hist(path: &Path, title: &str, h: &[u64]) -> Plot {
    let labels: Vec<String> = (0..h.len())
        .map(|i| format!("{:.1}", i as f64 / 10.0))
        .collect();
    let values: Vec<f64> = h.iter().map(|&x| x as f64).collect();
    bars(path, title, &labels, &values, "count")
}

fn escape(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
}

/// Write `out/index.html` and its PNGs; returns the HTML's path.
pub fn write_html(a: &AuditReport, out: &Path) -> Result<PathBuf, String> {
    font()?;
    std::fs::create_dir_all(out).map_err(|x| format!("{}: {x}", out.display()))?;
    let mut plots: Vec<(&str, String)> = Vec::new();
    let mut add = |file: &'static str, title: String, r: Plot| -> Plot {
        r?;
        plots.push((file, title));
        Ok(())
    };
    for (proc_, mix) in &a.outcomes {
        let file: &'static str = if proc_ == "tug" {
            "outcomes-tug.png"
        } else {
            "outcomes-released.png"
        };
        let labels: Vec<String> = mix.keys().cloned().collect();
        let values: Vec<f64> = mix.values().map(|&v| v as f64).collect();
        add(
            file,
            format!("Outcomes ({proc_})"),
            bars(
                &out.join(file),
                &format!("outcomes, {proc_}"),
                &labels,
                &values,
                "trials",
            ),
        )?;
    }
    add(
        "per-level.png",
        "Success per difficulty level".into(),
        rate_bars(
            &out.join("per-level.png"),
            "success per difficulty level",
            &a.per_level,
        ),
    )?;
    add(
        "per-scene.png",
        "Success per scene".into(),
        rate_bars(
            &out.join("per-scene.png"),
            "success per scene",
            &a.per_scene,
        ),
    )?;
    // Per object: the rates' distribution (it scales to thousands of objects), and the 40
    // objects with the most trials.
    let by_trials = most_trials(a.per_object.clone(), 40);
    add(
        "per-object.png",
        "Success per object (the 40 with most trials)".into(),
        rate_bars(
            &out.join("per-object.png"),
            "success per object",
            &by_trials,
        ),
    )?;
    // Label robustness: the flip fraction of the 40 objects with the most decided samples (a
    // sample with an unstable re-run is unknown, in neither count).
    if !a.robustness.is_empty() {
        let flips = most_trials(
            a.robustness
                .iter()
                .filter_map(|r| {
                    Some(Rate {
                        key: r.object.clone(),
                        trials: r.decided() as u64,
                        successes: r.flipped as u64,
                        rate: r.rate()?,
                    })
                })
                .collect(),
            40,
        );
        add(
            "flips.png",
            "Labels that flip when the grasp moves 1 mm and turns 1°, per object".into(),
            percent_bars(
                &out.join("flips.png"),
                "label flips per object",
                &flips,
                "flipped, %",
            ),
        )?;
    }
    add(
        "angle-depth.png",
        "Success by angle × depth (cream 0%, dark blue 100%, grey: no trials)".into(),
        heat(&out.join("angle-depth.png"), &a.angle_depth),
    )?;
    add(
        "gcs.png",
        "Normalised GCS".into(),
        hist(
            &out.join("gcs.png"),
            "normalised GCS per centre",
            &a.gcs_histogram,
        ),
    )?;
    add(
        "ads.png",
        "Normalised ADS (released)".into(),
        hist(
            &out.join("ads.png"),
            "normalised ADS (released) per centre and class",
            &a.ads_histogram,
        ),
    )?;
    // The evaluation's charts (AP per method and split, the Top-k curve, clutter removal).
    let mut evaluation = a.evaluation.clone();
    if let Some(ev) = evaluation.as_mut() {
        crate::evaluation::write_plots(ev, out)?;
        plots.push((
            "evaluation.png",
            "Evaluation: AP Top-1, the Top-k curve and clutter removal per method".into(),
        ));
    }
    let mut html = String::from(
        "<!doctype html><html><head><meta charset=\"utf-8\"><title>graspforge audit</title>\
         <style>body{font-family:sans-serif;max-width:960px;margin:2em auto;color:#222}\
         img{display:block;margin:1em 0;border:1px solid #ddd}pre{background:#f6f6f6;padding:1em;\
         overflow-x:auto;font-size:12px}.anomaly{color:#a40}</style></head><body>",
    );
    html.push_str(&format!(
        "<h1>graspforge audit</h1><p>{} — label <b>{}</b>: {} trials, {} successes ({:.1}%); \
         approach classes with a success: {} of 800.</p>",
        escape(&a.store),
        escape(&a.label),
        a.trials,
        a.successes,
        100.0 * a.successes as f64 / a.trials.max(1) as f64,
        a.classes_with_success
    ));
    html.push_str("<h2>Anomalies</h2><ul>");
    if a.anomalies.is_empty() {
        html.push_str("<li>none</li>");
    }
    for x in &a.anomalies {
        html.push_str(&format!("<li class=\"anomaly\">{}</li>", escape(x)));
    }
    html.push_str("</ul>");
    for (file, title) in &plots {
        html.push_str(&format!(
            "<h2>{}</h2><img class=\"plot\" src=\"{file}\" alt=\"{}\" width=\"900\" height=\"420\">",
            escape(title),
            escape(title)
        ));
    }
    html.push_str(&format!(
        "<h2>Summary</h2><pre>{}</pre>",
        escape(&render_text(a))
    ));
    if let Some(ev) = &evaluation {
        html.push_str(&format!(
            "<h2>Evaluation</h2><pre>{}</pre>",
            escape(&crate::evaluation::render_text(ev))
        ));
    }
    // Marks each plot that decoded, so a headless browser can check the report renders.
    html.push_str(
        "<script>window.addEventListener('load',()=>{const i=[...document.querySelectorAll('img.plot')];\
         document.body.dataset.plotsLoaded=i.filter(x=>x.complete&&x.naturalWidth>0).length;\
         document.body.dataset.plots=i.length;});</script></body></html>",
    );
    let path = out.join("index.html");
    std::fs::write(&path, html).map_err(|x| format!("{}: {x}", path.display()))?;
    Ok(path)
}
