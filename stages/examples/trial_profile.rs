//! Where a trial's time goes, phase by phase, and what a change of settings does to it and to
//! the labels, trial by trial. Each SETTING (comma-separated `simulate` overrides, as
//! `label_convergence` takes them; none: the defaults) runs the same trials, both procedures;
//! the first is the baseline the others are compared with.
//!
//!   cargo run --release -p graspforge-stages --example trial_profile -- \
//!       [--store DIR --tag TAG [--samples N] [--seed S]] [--procedures tug,released]
//!       [--save F.json | --against F.json] [SETTING...]
//!
//! `--save` writes the first setting's outcomes; `--against` compares every setting with
//! outcomes saved so, by another build (the code before a change) on the same trials. Each
//! setting prints each outcome's count with its trials' mean steps and, against the first
//! setting (or the saved one), how many trials moved from which outcome to which, so a
//! systematic shift (say, fewer `collided`) shows apart from the chaotic flips that go both
//! ways.
//!
//! Without `--store`: the benchmark's 15-object clutter (`graspforge_stages::fixtures`, one
//! top-down grasp per object). With it: a seeded uniform sample of N (default 300) of the
//! tagged dataset's candidates that passed `collision`, over all its scenes, run with the
//! tagged recipe's simulate parameters under each SETTING's overrides.

use std::collections::BTreeMap;
use std::error::Error;
use std::sync::Arc;
use std::time::Instant;

use graspforge_pipeline::{Engine, NoProgress, ShardContext, Store, derive_seed};
use graspforge_stages::fixtures;
use graspforge_stages::simulate::{SimulateParams, passed_candidates, trial_scene};
use graspforge_stages::study::{recorded_params, with_overrides};
use graspforge_stages::trial::{
    GripperModel, Observer, Outcome, Phase, Procedure, TrialScene, run,
};
use parry3d::math::Pose;
use rand::SeedableRng;
use rand::seq::SliceRandom;
use rand_chacha::ChaCha8Rng;
use rapier3d::prelude::{PhysicsWorld, RigidBodyHandle};

#[derive(Default)]
struct PhaseClock {
    last: Option<Instant>,
    first: bool,
    /// phase → (steps, seconds, awake dynamic bodies, contact points, contact pairs; summed over steps)
    per: BTreeMap<String, (u64, f64, u64, u64, u64)>,
}

impl Observer for PhaseClock {
    fn step(&mut self, w: &PhysicsWorld, phase: Phase, _target: RigidBodyHandle, _drop: f32) {
        let now = Instant::now();
        let dt = self.last.map_or(0.0, |l| (now - l).as_secs_f64());
        let awake = w
            .bodies
            .iter()
            .filter(|(_, b)| b.is_dynamic() && !b.is_sleeping())
            .count() as u64;
        let (mut points, mut pairs) = (0u64, 0u64);
        for pair in w.narrow_phase.contact_pairs() {
            pairs += 1;
            points += pair
                .solver_manifolds()
                .iter()
                .map(|m| m.data.solver_contacts.len() as u64)
                .sum::<u64>();
        }
        // The first step of a trial also pays for building its world.
        let name = if self.first {
            "build+step 1".to_string()
        } else {
            format!("{phase:?}")
        };
        self.first = false;
        let e = self.per.entry(name).or_default();
        e.0 += 1;
        e.1 += dt;
        e.2 += awake;
        e.3 += points;
        e.4 += pairs;
        self.last = Some(Instant::now());
    }
}

type Trial = (Arc<TrialScene>, u32, Pose);

fn from_store(
    store: &str,
    tag: &str,
    samples: usize,
    seed: u64,
) -> Result<(Vec<Trial>, SimulateParams, GripperModel), Box<dyn Error>> {
    let engine = Engine::new(Store::open(store)?, graspforge_stages::registry());
    let snap = engine.snapshot(Some(tag), None)?;
    let col = graspforge_stages::collision::NAME;
    let scenes: Vec<String> = snap
        .shards
        .get(col)
        .ok_or("the tag has no collision shards")?
        .keys()
        .cloned()
        .collect();
    let sim = graspforge_stages::simulate::NAME;
    // The recipe's simulate parameters (today's defaults where it has none).
    let (params, gone) = recorded_params(
        snap.recipe
            .stages
            .get(sim)
            .unwrap_or(&serde_json::json!({})),
    )?;
    for g in &gone {
        eprintln!("note: the tag's simulate.{g} is no longer a parameter; ignored");
    }
    let model =
        graspforge_stages::simulate::gripper_model(&graspforge_stages::inputs::recipe_gripper(
            snap.recipe.stages.iter().map(|(n, p)| (n.as_str(), p)),
        )?)?;
    let rs = snap.recipe.seed;
    let all = engine.with_snapshot_inputs(&snap, |inputs| -> Result<Vec<Trial>, String> {
        let mut all = Vec::new();
        for s in &scenes {
            let ctx = ShardContext {
                recipe_seed: rs,
                seed: derive_seed(rs, sim, s),
                inputs,
                progress: &NoProgress,
                scratch: &graspforge_pipeline::NoScratch,
            };
            let scene = Arc::new(trial_scene(&ctx, s).map_err(|e| format!("scene {s}: {e}"))?);
            for (k, pose) in passed_candidates(&ctx, s).map_err(|e| format!("scene {s}: {e}"))? {
                all.push((scene.clone(), k.0, pose));
            }
        }
        Ok(all)
    })??;
    let mut idx: Vec<usize> = (0..all.len()).collect();
    idx.shuffle(&mut ChaCha8Rng::seed_from_u64(seed));
    idx.truncate(samples);
    idx.sort();
    eprintln!(
        "{} of {} passing candidates in {} scenes",
        idx.len(),
        all.len(),
        scenes.len()
    );
    Ok((
        idx.into_iter().map(|i| all[i].clone()).collect(),
        params,
        model,
    ))
}

fn main() -> Result<(), Box<dyn Error>> {
    let mut it = std::env::args().skip(1);
    let (mut store, mut tag, mut samples, mut seed) = (None, None, 300usize, 1u64);
    let mut procedures = vec![Procedure::Tug, Procedure::Released];
    let (mut save, mut against, mut cube) = (None, None, false);
    let mut settings = Vec::new();
    while let Some(a) = it.next() {
        match a.as_str() {
            "--store" => store = it.next(),
            "--tag" => tag = it.next(),
            "--samples" => samples = it.next().ok_or("--samples N")?.parse()?,
            "--seed" => seed = it.next().ok_or("--seed S")?.parse()?,
            "--save" => save = it.next(),
            "--cube" => cube = true,
            "--against" => against = it.next(),
            "--procedures" => {
                procedures = it
                    .next()
                    .ok_or("--procedures tug,released")?
                    .split(',')
                    .map(|s| Procedure::parse(s).ok_or(format!("--procedures: {s:?}")))
                    .collect::<Result<_, _>>()?
            }
            _ => settings.push(a),
        }
    }
    if settings.is_empty() {
        settings.push(String::new());
    }
    let (trials, base, g) = match store {
        Some(s) => from_store(
            &s,
            tag.as_deref().ok_or("--store needs --tag")?,
            samples,
            seed,
        )?,
        None if cube => (
            vec![(
                Arc::new(fixtures::single_cube()),
                1,
                fixtures::top_down(0.0, 0.0, 0.05),
            )],
            SimulateParams::default(),
            GripperModel::from_gripper(&fixtures::fetch()).unwrap(),
        ),
        None => {
            let clutter = fixtures::clutter();
            let (scene, grasps) = clutter.trials();
            let scene = Arc::new(scene);
            let trials = grasps
                .into_iter()
                .map(|(t, p)| (scene.clone(), t, p))
                .collect();
            (
                trials,
                SimulateParams::default(),
                GripperModel::from_gripper(&fixtures::fetch()).unwrap(),
            )
        }
    };
    // The baseline outcomes: another build's (`--against`, written by its `--save`), or the
    // first setting's.
    let mut baseline: BTreeMap<String, Vec<Outcome>> = match &against {
        Some(f) => {
            let v: BTreeMap<String, Vec<String>> =
                serde_json::from_str(&std::fs::read_to_string(f)?)?;
            v.into_iter()
                .map(|(k, o)| {
                    let o: Result<Vec<Outcome>, String> = o
                        .iter()
                        .map(|x| Outcome::parse(x).ok_or(x.clone()))
                        .collect();
                    o.map(|o| (k, o))
                })
                .collect::<Result<_, String>>()?
        }
        None => BTreeMap::new(),
    };
    for setting in &settings {
        let sets: Vec<String> = setting
            .split(',')
            .filter(|s| !s.is_empty())
            .map(String::from)
            .collect();
        let p = with_overrides(&base, &sets)?;
        println!("setting {:?}", setting);
        for &procedure in &procedures {
            let mut clock = PhaseClock::default();
            let mut outcomes = Vec::new();
            let mut steps_of = Vec::new();
            // Every measured field of every trial, to tell a bit-exact change from one that
            // only keeps the outcomes.
            let mut digest = std::hash::DefaultHasher::new();
            let t0 = Instant::now();
            for (scene, t, pose) in &trials {
                clock.last = Some(Instant::now());
                clock.first = true;
                let r = run(scene, *t, &g, pose, procedure, &p, &mut clock).unwrap();
                std::hash::Hash::hash(&format!("{r:?}"), &mut digest);
                outcomes.push(r.outcome);
                steps_of.push(r.steps);
            }
            let total = t0.elapsed().as_secs_f64();
            let steps: u64 = clock.per.values().map(|v| v.0).sum();
            let successes = outcomes.iter().filter(|&&o| o == Outcome::Success).count();
            // An unstable trial is unknown: it is left out of the success count's base.
            let decided = outcomes.iter().filter(|o| o.score().is_some()).count();
            let name = format!("{procedure:?}");
            let agree = match baseline.get(&name) {
                Some(b) => {
                    let same = b.iter().zip(&outcomes).filter(|(a, b)| a == b).count();
                    // Scores over the trials decided under both settings (as
                    // label_convergence counts agreement).
                    let both: Vec<(u8, u8)> = b
                        .iter()
                        .zip(&outcomes)
                        .filter_map(|(a, b)| a.score().zip(b.score()))
                        .collect();
                    let score = both.iter().filter(|(a, b)| a == b).count();
                    format!(
                        "; against the first setting: outcomes {:.2}%, scores {:.2}% of {} decided in both",
                        100.0 * same as f64 / b.len() as f64,
                        100.0 * score as f64 / both.len().max(1) as f64,
                        both.len()
                    )
                }
                None => String::new(),
            };
            println!(
                "  {name}: {:.2} ms a trial, {:.1} steps a trial, {:.1} µs a step, {successes} of {decided} decided succeed ({} unstable){agree}; results digest {:016x}",
                total * 1e3 / trials.len() as f64,
                steps as f64 / trials.len() as f64,
                total * 1e6 / steps as f64,
                trials.len() - decided,
                std::hash::Hasher::finish(&digest)
            );
            // Each outcome's count, and (against the first setting) each change's.
            let mut counts: BTreeMap<&str, (usize, u64)> = BTreeMap::new();
            for (o, n) in outcomes.iter().zip(&steps_of) {
                let e = counts.entry(o.name()).or_default();
                e.0 += 1;
                e.1 += *n as u64;
            }
            let counts: Vec<String> = counts
                .iter()
                .map(|(o, (k, n))| format!("{o} {k} ({:.0} steps)", *n as f64 / *k as f64))
                .collect();
            println!("    outcomes: {}", counts.join(", "));
            if let Some(b) = baseline.get(&name) {
                let mut moves: BTreeMap<(&str, &str), usize> = BTreeMap::new();
                for (a, o) in b.iter().zip(&outcomes).filter(|(a, o)| a != o) {
                    *moves.entry((a.name(), o.name())).or_default() += 1;
                }
                let moves: Vec<String> = moves
                    .iter()
                    .map(|((a, o), n)| format!("{a}→{o} {n}"))
                    .collect();
                println!("    changed: {}", moves.join(", "));
            }
            for (phase, (n, s, awake, points, pairs)) in &clock.per {
                let per = |x: u64| x as f64 / *n as f64;
                println!(
                    "    {phase:<11} {:>7.1} steps a trial {:>7.1} µs a step {:>6.2} awake bodies {:>7.1} solver contacts {:>7.1} pairs",
                    *n as f64 / trials.len() as f64,
                    s * 1e6 / *n as f64,
                    per(*awake),
                    per(*points),
                    per(*pairs),
                );
            }
            baseline.entry(name).or_insert(outcomes);
        }
    }
    if let Some(f) = save {
        let v: BTreeMap<&String, Vec<&str>> = baseline
            .iter()
            .map(|(k, o)| (k, o.iter().map(|x| x.name()).collect()))
            .collect();
        std::fs::write(f, serde_json::to_string(&v)?)?;
    }
    Ok(())
}
