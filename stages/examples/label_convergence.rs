//! Label convergence: does a stored label say something about the grasp, or about the
//! integrator? A seeded sample of a store's trials, stratified by mass band and stored `tug`
//! outcome, is re-run under each setting and under that setting's reference (4× finer dt and 8×
//! the solver iterations); the table gives, per mass band, how often the two agree, and the
//! setting's cost in trials per second on one core.
//!
//!   graspforge run datasets/recipes/demo.toml && graspforge tag demo
//!   cargo run --release -p graspforge-stages --example label_convergence -- \
//!       STORE TAG [--samples N] [--seed S] [--procedures tug,released] [--density]
//!       [--mass-scale S] [--flips] [SETTING...]
//!
//! The trials are those of the tagged dataset version, read whatever keys the current code
//! gives its shards. A SETTING is a comma-separated list of `simulate` parameter overrides on
//! top of the tagged recipe's (e.g. `solver_iterations=32` or `dt=0.004,contact_frequency=2000`);
//! none given, the recipe's own. With `--density`, the first setting is also run with every mass × 6 and × 20
//! (300 and 1000 kg/m³ for a store made at 50) to show how labels move with density. With
//! `--perturb 0.001,1`, each setting is also run from every pose moved by that many mm and
//! turned by as many degrees (a seeded direction per trial), against itself unmoved: how far
//! a label is a continuous property of the grasp. `--no-reference` skips the reference runs.

use std::error::Error;
use std::time::Instant;

use graspforge_pipeline::{Engine, NoProgress, ShardContext, Store, derive_seed};
use graspforge_stages::simulate::SimulateParams;
use graspforge_stages::study::{
    MASS_BANDS, StoredTrial, mass_band, perturb, recorded_params, stored_trials, stratified_sample,
    with_overrides,
};
use graspforge_stages::trial::{GripperModel, Outcome, Procedure};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;

struct Args {
    store: String,
    tag: String,
    samples: usize,
    seed: u64,
    procedures: Vec<Procedure>,
    density: bool,
    mass_scale: f32,
    flips: bool,
    perturb: Vec<f32>,
    no_reference: bool,
    settings: Vec<String>,
}

fn args() -> Result<Args, String> {
    let mut it = std::env::args().skip(1);
    let mut a = Args {
        store: String::new(),
        tag: String::new(),
        samples: 320,
        seed: 1,
        procedures: vec![Procedure::Tug, Procedure::Released],
        density: false,
        mass_scale: 1.0,
        flips: false,
        perturb: Vec::new(),
        no_reference: false,
        settings: Vec::new(),
    };
    let mut positional = Vec::new();
    while let Some(x) = it.next() {
        let mut value = |name: &str| it.next().ok_or(format!("{name} needs a value"));
        match x.as_str() {
            "--samples" => {
                a.samples = value("--samples")?
                    .parse()
                    .map_err(|e| format!("--samples: {e}"))?
            }
            "--seed" => {
                a.seed = value("--seed")?
                    .parse()
                    .map_err(|e| format!("--seed: {e}"))?
            }
            "--procedures" => {
                a.procedures = value("--procedures")?
                    .split(',')
                    .map(|s| Procedure::parse(s).ok_or(format!("--procedures: {s:?}")))
                    .collect::<Result<_, _>>()?
            }
            "--density" => a.density = true,
            "--flips" => a.flips = true,
            "--no-reference" => a.no_reference = true,
            "--perturb" => {
                a.perturb = value("--perturb")?
                    .split(',')
                    .map(|x| x.parse().map_err(|e| format!("--perturb: {x:?}: {e}")))
                    .collect::<Result<_, String>>()?
            }
            "--mass-scale" => {
                a.mass_scale = value("--mass-scale")?
                    .parse()
                    .map_err(|e| format!("--mass-scale: {e}"))?
            }
            _ => positional.push(x),
        }
    }
    if positional.len() < 2 {
        return Err("usage: label_convergence STORE TAG [--samples N] [--seed S] [--procedures tug,released] [--density] [--mass-scale S] [--flips] [--perturb MM,...] [--no-reference] [SETTING...]".into());
    }
    a.store = positional.remove(0);
    a.tag = positional.remove(0);
    a.settings = positional;
    if a.settings.is_empty() {
        a.settings.push(String::new());
    }
    Ok(a)
}

/// One trial's scores, per procedure: None where the trial was `unstable`.
type Labels = Vec<Option<u8>>;

/// The labels of `trials` under `p` (scores per procedure, None where the trial was
/// `unstable`: unknown, not a failure) and the CPU seconds they took.
fn labels(
    trials: &[&StoredTrial],
    model: &GripperModel,
    procedures: &[Procedure],
    p: &SimulateParams,
    mass_scale: f32,
    moved: Option<(f32, u64)>,
) -> (Vec<Labels>, f64, Vec<Vec<Outcome>>) {
    let runs: Vec<(Vec<Outcome>, f64)> = trials
        .par_iter()
        .enumerate()
        .map(|(i, t)| {
            // With `moved = (mm, seed)`, the pose moves by mm and turns by as many degrees,
            // drawn per trial from the seed.
            let pose = match moved {
                Some((mm, seed)) => {
                    let mut rng =
                        ChaCha8Rng::seed_from_u64(derive_seed(seed, "perturb", &i.to_string()));
                    perturb(&t.pose, mm, mm, &mut rng)
                }
                None => t.pose,
            };
            let t0 = Instant::now();
            let l = procedures
                .iter()
                .map(|&pr| t.rerun(model, pr, p, &pose, mass_scale).outcome)
                .collect();
            (l, t0.elapsed().as_secs_f64())
        })
        .collect();
    let secs = runs.iter().map(|r| r.1).sum();
    let outcomes: Vec<Vec<Outcome>> = runs.into_iter().map(|r| r.0).collect();
    let scores = outcomes
        .iter()
        .map(|o| o.iter().map(|&x| x.score()).collect())
        .collect();
    (scores, secs, outcomes)
}

/// "agree/total (pct)" per mass band and overall, for procedure `k`, over the trials decided
/// in both (a pair with an `unstable` side is unknown, in neither count).
fn agreement(trials: &[&StoredTrial], a: &[Labels], b: &[Labels], k: usize) -> (Vec<String>, f64) {
    let mut per = vec![(0usize, 0usize); MASS_BANDS.len()];
    for (i, t) in trials.iter().enumerate() {
        let (Some(x), Some(y)) = (a[i][k], b[i][k]) else {
            continue;
        };
        let e = &mut per[mass_band(t.mass)];
        e.1 += 1;
        e.0 += (x == y) as usize;
    }
    let worst = per
        .iter()
        .filter(|e| e.1 > 0)
        .map(|e| e.0 as f64 / e.1 as f64)
        .fold(1.0, f64::min);
    (
        per.iter()
            .map(|&(ok, n)| {
                if n == 0 {
                    "–".into()
                } else {
                    format!("{:.1}% ({ok}/{n})", 100.0 * ok as f64 / n as f64)
                }
            })
            .collect(),
        worst,
    )
}

/// The success rate of procedure `k`, %, over its decided trials.
fn rate(l: &[Labels], k: usize) -> f64 {
    let decided = l.iter().filter(|x| x[k].is_some()).count();
    100.0 * l.iter().filter(|x| x[k] == Some(1)).count() as f64 / decided.max(1) as f64
}

fn main() -> Result<(), Box<dyn Error>> {
    let a = args()?;
    let engine = Engine::new(Store::open(&a.store)?, graspforge_stages::registry());
    let snap = engine.snapshot(Some(&a.tag), None)?;
    let sim = graspforge_stages::simulate::NAME;
    let scenes: Vec<String> = snap
        .shards
        .get(sim)
        .ok_or("the tag has no simulate shards")?
        .keys()
        .cloned()
        .collect();
    // A tag made by older code may hold parameters this code no longer has: drop them (and
    // say so); parameters it lacks take today's defaults.
    let (base, gone) = recorded_params(
        snap.recipe
            .stages
            .get(sim)
            .ok_or("the tagged recipe has no simulate stage")?,
    )?;
    for g in &gone {
        eprintln!("note: the tag's simulate.{g} is no longer a parameter; ignored");
    }
    let seed = snap.recipe.seed;
    let trials =
        engine.with_snapshot_inputs(&snap, |inputs| -> Result<Vec<StoredTrial>, String> {
            let mut all = Vec::new();
            for s in &scenes {
                let ctx = ShardContext {
                    recipe_seed: seed,
                    seed: derive_seed(seed, sim, s),
                    inputs,
                    progress: &NoProgress,
                    scratch: &graspforge_pipeline::NoScratch,
                };
                all.extend(stored_trials(&ctx, s).map_err(|e| format!("scene {s}: {e}"))?);
            }
            Ok(all)
        })??;
    let pick = stratified_sample(&trials, a.samples, a.seed);
    // With --mass-scale every run scales the scene's masses, and the bands are of the scaled
    // target masses.
    let scaled: Vec<StoredTrial> = pick
        .iter()
        .map(|&i| StoredTrial {
            mass: trials[i].mass * a.mass_scale,
            ..trials[i].clone()
        })
        .collect();
    let sample: Vec<&StoredTrial> = scaled.iter().collect();
    let model =
        graspforge_stages::simulate::gripper_model(&graspforge_stages::inputs::recipe_gripper(
            snap.recipe.stages.iter().map(|(n, p)| (n.as_str(), p)),
        )?)?;
    let names: Vec<&str> = a
        .procedures
        .iter()
        .map(|p| match p {
            Procedure::Tug => "tug",
            Procedure::Released => "released",
        })
        .collect();
    let mut bands = vec![0usize; MASS_BANDS.len()];
    for t in &sample {
        bands[mass_band(t.mass)] += 1;
    }
    println!(
        "{} of {} stored trials, stratified by mass band and tug outcome (seed {}); per band: {}",
        sample.len(),
        trials.len(),
        a.seed,
        MASS_BANDS
            .iter()
            .zip(&bands)
            .map(|(b, n)| format!("{} {n}", b.2))
            .collect::<Vec<_>>()
            .join(", ")
    );
    println!();
    let head: Vec<&str> = MASS_BANDS.iter().map(|b| b.2).collect();
    println!(
        "| setting | label | {} | worst band | success rate (setting / reference) | trials/s per core (setting / reference) |",
        head.join(" | ")
    );
    println!("|---|---|{}---|---|---|", "---|".repeat(head.len()));
    let mut first = None;
    for s in &a.settings {
        let sets: Vec<String> = s
            .split(',')
            .filter(|x| !x.is_empty())
            .map(String::from)
            .collect();
        let p = with_overrides(&base, &sets)?;
        let reference = SimulateParams {
            dt: p.dt / 4.0,
            solver_iterations: p.solver_iterations * 8,
            ..p.clone()
        };
        let (l, secs, o) = labels(&sample, &model, &a.procedures, &p, a.mass_scale, None);
        // Without a reference (--no-reference, for the perturbation rows only) the setting is
        // its own: every cell reads 100%.
        let (lr, secs_r, or) = if a.no_reference {
            (l.clone(), secs, o.clone())
        } else {
            labels(
                &sample,
                &model,
                &a.procedures,
                &reference,
                a.mass_scale,
                None,
            )
        };
        if a.flips {
            for (i, t) in sample.iter().enumerate() {
                // A flip is two decided labels that differ; an unstable side is unknown.
                let flipped = l[i]
                    .iter()
                    .zip(&lr[i])
                    .any(|(a, b)| matches!((a, b), (Some(x), Some(y)) if x != y));
                if flipped {
                    eprintln!(
                        "flip {} {} {:.1} g: {:?} -> reference {:?}",
                        t.scene_id,
                        graspforge_stages::replay::format_key(t.key),
                        t.mass * 1e3,
                        o[i],
                        or[i]
                    );
                }
            }
        }
        for (k, name) in names.iter().enumerate() {
            let (cells, worst) = agreement(&sample, &l, &lr, k);
            println!(
                "| {} | {name} | {} | {:.1}% | {:.1}% / {:.1}% | {:.1} / {:.1} |",
                if s.is_empty() { "recipe" } else { s },
                cells.join(" | "),
                100.0 * worst,
                rate(&l, k),
                rate(&lr, k),
                sample.len() as f64 / secs,
                sample.len() as f64 / secs_r,
            );
        }
        // The same setting from poses moved by each --perturb size (mm and degrees): a label
        // that is a continuous property of the grasp flips less the smaller the move.
        for &mm in &a.perturb {
            let (lp, secs_p, _) = labels(
                &sample,
                &model,
                &a.procedures,
                &p,
                a.mass_scale,
                Some((mm, a.seed)),
            );
            for (k, name) in names.iter().enumerate() {
                let (cells, worst) = agreement(&sample, &l, &lp, k);
                println!(
                    "| {}, moved {mm} mm / {mm}° | {name} | {} | {:.1}% | {:.1}% / {:.1}% | {:.1} |",
                    if s.is_empty() { "recipe" } else { s },
                    cells.join(" | "),
                    100.0 * worst,
                    rate(&l, k),
                    rate(&lp, k),
                    sample.len() as f64 / secs_p,
                );
            }
        }
        if first.is_none() {
            first = Some((p, l));
        }
    }
    // The stored labels against the recipe's own parameters: a re-run reproduces them.
    if a.settings[0].is_empty() {
        let (_, l) = first.as_ref().expect("one setting ran");
        let same = sample
            .iter()
            .zip(l)
            .filter(|(t, l)| {
                a.procedures
                    .iter()
                    .zip(l.iter())
                    .all(|(&pr, &x)| t.stored(pr).map(|o| o.score()) == Some(x))
            })
            .count();
        println!();
        println!(
            "re-run under the recipe's parameters: {same} of {} trials give their stored labels",
            sample.len()
        );
    }
    if a.density {
        let (p, l50) = first.expect("one setting ran");
        println!();
        println!(
            "| density (mass × scale) | label | labels equal to × 1: {} | success rate |",
            head.join(" | ")
        );
        println!("|---|---|{}---|", "---|".repeat(head.len()));
        for (k, name) in names.iter().enumerate() {
            println!(
                "| × 1 | {name} | {} | {:.1}% |",
                vec!["–"; head.len()].join(" | "),
                rate(&l50, k)
            );
        }
        for scale in [6.0f32, 20.0] {
            let (l, _, _) = labels(
                &sample,
                &model,
                &a.procedures,
                &p,
                scale * a.mass_scale,
                None,
            );
            for (k, name) in names.iter().enumerate() {
                let (cells, _) = agreement(&sample, &l, &l50, k);
                println!(
                    "| × {scale} | {name} | {} | {:.1}% |",
                    cells.join(" | "),
                    rate(&l, k)
                );
            }
        }
        println!("(a change is 100% minus a cell)");
    }
    Ok(())
}
