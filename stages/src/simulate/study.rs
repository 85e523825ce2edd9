//! Re-running stored trials under other settings or from perturbed poses: the label
//! convergence study (`examples/label_convergence.rs`) and the audit's label-robustness check
//! both start from the trials a store holds.

use std::collections::BTreeMap;
use std::sync::Arc;

use graspforge_pipeline::{ShardContext, StageError};
use graspforge_schemas::{scenes as sschema, simulations as schema};
use parry3d::math::{Pose, Vector as Vec3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rapier3d::glamx::Quat;

use super::SimulateParams;
use super::trial::{GripperModel, NoObserver, Outcome, Procedure, TrialResult, TrialScene, run};
use super::{passed_candidates, trial_scene};
use crate::common::columns::Rows;
use crate::common::inputs::{CandidateKey, candidate_key};

/// One trial the store holds, with what is needed to run it again.
#[derive(Clone)]
pub struct StoredTrial {
    pub scene_id: String,
    /// The scene's bodies, shared by the scene's trials.
    pub scene: Arc<TrialScene>,
    pub key: CandidateKey,
    pub pose: Pose,
    /// The target's object id and mass (kg).
    pub object: String,
    pub mass: f32,
    /// The stored labels (None where that procedure was not run).
    pub tug: Option<Outcome>,
    pub released: Option<Outcome>,
}

impl StoredTrial {
    pub fn stored(&self, procedure: Procedure) -> Option<Outcome> {
        match procedure {
            Procedure::Tug => self.tug,
            Procedure::Released => self.released,
        }
    }

    /// Run this trial again under `p`, from `pose` (the stored one, or a perturbed one), with
    /// every object's mass and inertia multiplied by `mass_scale` (a density change).
    pub fn rerun(
        &self,
        model: &GripperModel,
        procedure: Procedure,
        p: &SimulateParams,
        pose: &Pose,
        mass_scale: f32,
    ) -> TrialResult {
        let scaled;
        let scene = if mass_scale == 1.0 {
            &*self.scene
        } else {
            scaled = TrialScene {
                bodies: self
                    .scene
                    .bodies
                    .iter()
                    .map(|b| {
                        let mut b = (**b).clone();
                        b.mass *= mass_scale;
                        b.inertia *= mass_scale;
                        Arc::new(b)
                    })
                    .collect(),
                support: self.scene.support,
            };
            &scaled
        };
        run(
            scene,
            self.key.0,
            model,
            pose,
            procedure,
            p,
            &mut NoObserver,
        )
        .expect("a stored trial's target is in its scene")
    }
}

/// The simulated trials of `scene`, in candidate order.
pub fn stored_trials(ctx: &ShardContext, scene: &str) -> Result<Vec<StoredTrial>, StageError> {
    let bodies = Arc::new(trial_scene(ctx, scene)?);
    let mut objects: BTreeMap<u32, String> = BTreeMap::new();
    for b in ctx
        .inputs
        .read(crate::names::SCENES, scene, sschema::SCENE_OBJECTS)?
    {
        let r = Rows::new(sschema::SCENE_OBJECTS, &b);
        for i in 0..r.len() {
            objects.insert(r.u32("instance_id", i)?, r.str("object_id", i)?);
        }
    }
    let poses: BTreeMap<CandidateKey, Pose> = passed_candidates(ctx, scene)?.into_iter().collect();
    let mut out = Vec::new();
    for b in ctx
        .inputs
        .read(crate::names::SIMULATE, scene, schema::SIMULATIONS)?
    {
        let r = Rows::new(schema::SIMULATIONS, &b);
        for i in 0..r.len() {
            let key = candidate_key(&r, i)?;
            let outcome = |column: &str| -> Result<Option<Outcome>, StageError> {
                r.opt_str(column, i)?
                    .map(|s| {
                        Outcome::parse(&s).ok_or_else(|| {
                            StageError::new(format!(
                                "simulations/{scene}: {column} {s:?} is not an outcome"
                            ))
                        })
                    })
                    .transpose()
            };
            let pose = *poses.get(&key).ok_or_else(|| {
                StageError::new(format!(
                    "simulations/{scene}: {key:?} has no passing candidate"
                ))
            })?;
            let mass = bodies
                .bodies
                .iter()
                .find(|b| b.instance == key.0)
                .map(|b| b.mass)
                .ok_or_else(|| StageError::new(format!("scene {scene}: no instance {}", key.0)))?;
            out.push(StoredTrial {
                scene_id: scene.to_string(),
                scene: bodies.clone(),
                key,
                pose,
                object: objects.get(&key.0).cloned().unwrap_or_default(),
                mass,
                tug: outcome("tug_outcome")?,
                released: outcome("released_outcome")?,
            });
        }
    }
    Ok(out)
}

/// Mass bands of the convergence study, kg: `[lo, hi)` with a label.
pub const MASS_BANDS: [(f32, f32, &str); 5] = [
    (0.0, 0.002, "< 2 g"),
    (0.002, 0.005, "2–5 g"),
    (0.005, 0.010, "5–10 g"),
    (0.010, 0.025, "10–25 g"),
    (0.025, f32::INFINITY, "≥ 25 g"),
];

pub fn mass_band(mass: f32) -> usize {
    MASS_BANDS
        .iter()
        .position(|&(lo, hi, _)| mass >= lo && mass < hi)
        .unwrap_or(MASS_BANDS.len() - 1)
}

/// At most `n` trials, stratified by mass band and stored `tug` outcome: strata are visited in
/// turn, each giving its next trial in a seeded shuffled order, so rare outcomes and bands get
/// as many trials as common ones until they run out.
pub fn stratified_sample(trials: &[StoredTrial], n: usize, seed: u64) -> Vec<usize> {
    use rand::seq::SliceRandom;
    let mut strata: BTreeMap<(usize, Option<&'static str>), Vec<usize>> = BTreeMap::new();
    for (i, t) in trials.iter().enumerate() {
        strata
            .entry((mass_band(t.mass), t.tug.map(|o| o.name())))
            .or_default()
            .push(i);
    }
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    for v in strata.values_mut() {
        v.shuffle(&mut rng);
    }
    let mut out = Vec::new();
    let mut round = 0;
    while out.len() < n.min(trials.len()) {
        for v in strata.values() {
            if let Some(&i) = v.get(round)
                && out.len() < n
            {
                out.push(i);
            }
        }
        round += 1;
    }
    out.sort_unstable();
    out
}

/// `pose` moved by `mm` millimetres along a random direction and turned by `deg` degrees about
/// a random axis through its origin (the fingertips), both drawn from `rng`.
pub fn perturb(pose: &Pose, mm: f32, deg: f32, rng: &mut ChaCha8Rng) -> Pose {
    let mut unit = || loop {
        let v = Vec3::new(
            rng.random_range(-1.0f32..1.0),
            rng.random_range(-1.0f32..1.0),
            rng.random_range(-1.0f32..1.0),
        );
        let l = v.length();
        if l > 0.1 && l <= 1.0 {
            return v / l;
        }
    };
    let (t, axis) = (unit(), unit());
    let turn = Quat::from_axis_angle(axis, deg.to_radians());
    Pose::from_parts(
        pose.translation + t * (mm * 1e-3),
        (turn * pose.rotation).normalize(),
    )
}

/// The `simulate` parameters a recipe recorded (a tag's), read by this code: the ones it no
/// longer has are dropped and returned by name, the ones the recipe lacks take today's
/// defaults.
pub fn recorded_params(
    recorded: &serde_json::Value,
) -> Result<(SimulateParams, Vec<String>), String> {
    let mut v = recorded.clone();
    let known = serde_json::to_value(SimulateParams::default()).map_err(|e| e.to_string())?;
    let mut gone = Vec::new();
    if let (Some(r), Some(k)) = (v.as_object_mut(), known.as_object()) {
        gone = r.keys().filter(|x| !k.contains_key(*x)).cloned().collect();
        for g in &gone {
            r.remove(g);
        }
    }
    let p = serde_json::from_value(v).map_err(|e| format!("simulate parameters: {e}"))?;
    Ok((p, gone))
}

/// `p` with `key=value` overrides (JSON values; bare words are strings), as `--set` writes them.
pub fn with_overrides(p: &SimulateParams, sets: &[String]) -> Result<SimulateParams, String> {
    let mut v = serde_json::to_value(p).map_err(|e| e.to_string())?;
    for s in sets {
        let (k, val) = s
            .split_once('=')
            .ok_or_else(|| format!("{s:?}: expected key=value"))?;
        let val = serde_json::from_str(val).unwrap_or(serde_json::Value::String(val.into()));
        v.as_object_mut()
            .expect("parameters are an object")
            .insert(k.into(), val);
    }
    serde_json::from_value(v).map_err(|e| format!("{sets:?}: {e}"))
}

/// How often labels flip when the grasp pose moves a little: per object, of the sampled
/// trials, how many change label when re-run from a pose perturbed by `mm` and `deg`.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Robustness {
    pub object: String,
    /// Trials drawn for this object.
    pub sampled: u32,
    /// Of those, the ones whose label changed between the two re-runs, both decided.
    pub flipped: u32,
    /// Of those, the ones with an `unstable` re-run: the integrator lost the trial, so it says
    /// nothing about the grasp and counts neither as a flip nor as a hold.
    pub unknown: u32,
}

impl Robustness {
    /// The trials both of whose re-runs decided: the flip rate's base.
    pub fn decided(&self) -> u32 {
        self.sampled - self.unknown
    }
    /// Flipped ÷ decided; None with nothing decided.
    pub fn rate(&self) -> Option<f64> {
        (self.decided() > 0).then(|| self.flipped as f64 / self.decided() as f64)
    }
}

/// Re-run a seeded sample of at most `samples` of `trials` (those with a stored `procedure`
/// label) under `p` from their own pose and from a perturbed one; a flip is a difference of
/// two decided labels, and a pair with an `unstable` re-run is unknown. Each trial's
/// perturbation is drawn from derive_seed(`seed`, "robustness", scene/key), so the result does
/// not depend on threads.
pub fn robustness(
    trials: &[StoredTrial],
    model: &GripperModel,
    procedure: Procedure,
    p: &SimulateParams,
    samples: usize,
    seed: u64,
    (mm, deg): (f32, f32),
) -> Vec<Robustness> {
    use rand::seq::index::sample;
    use rayon::prelude::*;
    let labelled: Vec<&StoredTrial> = trials
        .iter()
        .filter(|t| t.stored(procedure).is_some())
        .collect();
    let mut rng = ChaCha8Rng::seed_from_u64(graspforge_pipeline::derive_seed(
        seed,
        "robustness",
        "sample",
    ));
    let mut pick: Vec<usize> =
        sample(&mut rng, labelled.len(), samples.min(labelled.len())).into_vec();
    pick.sort_unstable();
    // Per trial: Some(flipped), or None where a re-run was unstable.
    let flips: Vec<(String, Option<bool>)> = pick
        .par_iter()
        .map(|&i| {
            let t = labelled[i];
            let key = format!("{}/{}", t.scene_id, super::replay::format_key(t.key));
            let mut r = ChaCha8Rng::seed_from_u64(graspforge_pipeline::derive_seed(
                seed,
                "robustness",
                &key,
            ));
            let pose = perturb(&t.pose, mm, deg, &mut r);
            // Against a re-run from the stored pose under the same parameters, so a store
            // labelled by other code or settings does not count as flips.
            let here = t.rerun(model, procedure, p, &t.pose, 1.0).score();
            let moved = t.rerun(model, procedure, p, &pose, 1.0).score();
            let flipped = here.zip(moved).map(|(a, b)| a != b);
            (t.object.clone(), flipped)
        })
        .collect();
    let mut by: BTreeMap<String, Robustness> = BTreeMap::new();
    for (object, flipped) in flips {
        let e = by.entry(object.clone()).or_insert(Robustness {
            object,
            sampled: 0,
            flipped: 0,
            unknown: 0,
        });
        e.sampled += 1;
        match flipped {
            Some(f) => e.flipped += f as u32,
            None => e.unknown += 1,
        }
    }
    by.into_values().collect()
}
