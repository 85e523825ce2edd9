//! Stage `scores`: the Sim-Grasp training targets from the labels, one shard per scene
//! (`docs/reference.md` gives each formula's source).
//!
//! What is known about a candidate g, and its Individual Grasp Score:
//! - it failed `collision` (pass = false): IGS 0;
//! - it passed and was simulated: IGS = its simulation score (1/0);
//! - it passed but was not simulated (`simulate.max_trials_per_object`), its trial was
//!   `unstable` (the integrator failed, so its score is null), or `collision` never checked it
//!   (`collision.object_cap`): IGS null, unknown, never counted as a failure.
//!
//! Sums over a group of candidates (a centre, a (centre, class) or a (centre, direction)) are
//! estimated where some of the group are unknown, from the rates of the group's centre k:
//! p_sim = successes / simulated and p_pass = passed / checked. An unknown passed candidate
//! counts p_sim, an unchecked one p_pass · p_sim (0 when p_pass = 0), so a group's estimate is
//!
//!   S + U · p_sim + X · p_pass · p_sim
//!
//! with S its successes, U its passed-but-unsimulated and X its unchecked candidates: exact when
//! U = X = 0 (every candidate decided), null when it needs a rate the centre cannot give (a
//! centre with passing candidates and no trial, or with unchecked candidates and none checked).
//! A centre without candidates (the line of sight dropped it) sums to a known 0. Every row
//! records the counts it rests on (`candidates`, `checked`, `passed`, `simulated`,
//! `successes`), so a trainer can weight or mask it.
//!
//! - GCS_k (`centre_scores`): the estimate over the centre's grid, min-max normalised across
//!   the scene's centres with a known GCS. A zero range is recorded (`gcs_range_zero`) and the
//!   normalised value is null.
//! - ADS_{k,v}, paper (`approach_scores`): the estimate over the centre's candidates in class v.
//!   The paper's ADS is a dense K × V tensor over the scene's centres k and the 800 lattice
//!   classes v: a class with no candidates at a centre is 0, and it counts as 0 in that class's
//!   min and max over k. Only the pairs with candidates are stored, so an unlisted pair is 0, and
//!   its normalised value is 0 too: wherever the class's range is not zero, and where the class
//!   scores 0 at every centre (the tensor is 0 there). Only a class that scores the same
//!   positive value at every centre has no normalisation (null).
//! - ADS, released loader (`direction_scores`), per centre k and sampled direction a: the sum
//!   over the direction's angle × depth grid of (`success_weight` if success else the collision
//!   quality), min-max normalised over the centre's directions and binarised (greater than
//!   `binary_threshold`). Unknown candidates count their expected term: a passed one
//!   p_sim · w + (1 − p_sim) · 1 (its quality is 1), an unchecked one p_pass times that plus
//!   (1 − p_pass) times the mean quality of the centre's failed candidates. Each direction keeps
//!   its own row and its lattice class; where two directions of a centre snap to one class,
//!   both rows stay, and a class-level target (the export) takes the larger of the two.
//!
//! Every normalisation with a zero range is null (but the paper ADS's all-zero class), never a
//! division by zero.

use crate::names;
use std::collections::{BTreeMap, HashMap};
use std::sync::Arc;

use crate::columns::Rows;
use crate::inputs::{CandidateKey, candidate_key};
use crate::trial::{Outcome, Procedure};
use arrow_array::{
    ArrayRef, BooleanArray, Float32Array, Float64Array, StringArray, UInt8Array, UInt16Array,
    UInt32Array,
};
use graspforge_pipeline::{
    PlanContext, ShardContext, ShardOutput, ShardPlan, Stage, StageError, StageInfo,
};
use graspforge_schemas::{
    BatchBuilder, BatchError, candidates as cschema, centres as kschema, collisions as colschema,
    scores as schema, simulations as sschema,
};

pub const NAME: &str = names::SCORES;

graspforge_pipeline::params! {
    pub struct ScoresParams {
        /// Which simulated label is the simulation score: `tug` or `released`.
        pub label: Procedure = Procedure::Tug, unit "choice";
        /// Released loader: a success counts this much in ads_released.
        pub success_weight: f64 = 10.0, unit "1";
        /// Released loader: ads_binary = ads_released_normalised > this.
        pub binary_threshold: f64 = 0.9, unit "1";
    }
}

/// One candidate as the scores see it.
#[derive(Debug, Clone, PartialEq)]
pub struct Graded {
    pub key: CandidateKey,
    pub approach_class: u16,
    /// The collision verdict; None where `collision` did not check it (object_cap).
    pub pass: Option<bool>,
    /// Collision quality; None where not checked.
    pub quality: Option<f32>,
    /// The simulation score, if simulated.
    pub sim: Option<u8>,
}

impl Graded {
    /// IGS: 0 after a collision failure, the simulation score after a trial, else unknown.
    pub fn igs(&self) -> Option<u8> {
        match self.pass {
            Some(false) => Some(0),
            Some(true) => self.sim,
            None => None,
        }
    }
}

/// What a group of candidates rests on.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Tally {
    pub candidates: u32,
    pub checked: u32,
    pub passed: u32,
    pub simulated: u32,
    pub successes: u32,
    /// Sum of the collision quality of the candidates that failed collision.
    pub failed_quality: f64,
}

impl Tally {
    fn add(&mut self, g: &Graded) {
        self.candidates += 1;
        match g.pass {
            Some(true) => {
                self.checked += 1;
                self.passed += 1;
                if let Some(s) = g.sim {
                    self.simulated += 1;
                    self.successes += s as u32;
                }
            }
            Some(false) => {
                self.checked += 1;
                self.failed_quality += g.quality.unwrap_or(0.0) as f64;
            }
            None => {}
        }
    }
    fn unsimulated(&self) -> u32 {
        self.passed - self.simulated
    }
    fn unchecked(&self) -> u32 {
        self.candidates - self.checked
    }
}

/// A centre's rates, for estimating its unknown candidates.
#[derive(Debug, Clone, Copy)]
struct Rates {
    p_sim: Option<f64>,
    p_pass: Option<f64>,
    q_fail: Option<f64>,
}

impl Rates {
    fn of(c: &Tally) -> Self {
        let ratio = |a: f64, b: u32| (b > 0).then(|| a / b as f64);
        Rates {
            p_sim: ratio(c.successes as f64, c.simulated),
            p_pass: ratio(c.passed as f64, c.checked),
            q_fail: ratio(c.failed_quality, c.checked - c.passed),
        }
    }
}

/// S + U · p_sim + X · p_pass · p_sim (see the module doc); None where a needed rate is not
/// known.
fn estimate_successes(g: &Tally, r: &Rates) -> Option<f64> {
    let mut v = g.successes as f64;
    let (u, x) = (g.unsimulated(), g.unchecked());
    if u > 0 {
        v += u as f64 * r.p_sim?;
    }
    if x > 0 {
        let pp = r.p_pass?;
        if pp > 0.0 {
            v += x as f64 * pp * r.p_sim?;
        }
    }
    Some(v)
}

/// The released loader's sum over a group: known terms, then the expected terms of unknowns.
fn estimate_released(g: &Tally, r: &Rates, w: f64) -> Option<f64> {
    let mut v = g.successes as f64 * w + (g.simulated - g.successes) as f64 + g.failed_quality;
    // A passed candidate's expected term: w on success, else its quality 1.
    let passed_term = || r.p_sim.map(|ps| ps * w + (1.0 - ps));
    let (u, x) = (g.unsimulated(), g.unchecked());
    if u > 0 {
        v += u as f64 * passed_term()?;
    }
    if x > 0 {
        let pp = r.p_pass?;
        let pass_part = if pp > 0.0 { pp * passed_term()? } else { 0.0 };
        let fail_part = if pp < 1.0 {
            (1.0 - pp) * r.q_fail?
        } else {
            0.0
        };
        v += x as f64 * (pass_part + fail_part);
    }
    Some(v)
}

/// (x − lo) / (hi − lo) where the range is not zero.
fn normalise(x: Option<f64>, lo: f64, hi: f64) -> Option<f64> {
    let x = x?;
    (hi > lo).then(|| (x - lo) / (hi - lo))
}

/// Widen the range `r` (min, max) to hold `x`, if known.
fn widen(r: &mut Option<(f64, f64)>, x: Option<f64>) {
    if let Some(x) = x {
        *r = Some(r.map_or((x, x), |(lo, hi)| (lo.min(x), hi.max(x))));
    }
}

/// The min and max of the known values (None if none is known).
fn range(values: impl Iterator<Item = Option<f64>>) -> Option<(f64, f64)> {
    let mut r = None;
    values.for_each(|x| widen(&mut r, x));
    r
}

#[derive(Debug, Clone, PartialEq)]
pub struct CentreScore {
    pub instance: u32,
    pub centre: u32,
    pub tally: Tally,
    pub gcs: Option<f64>,
    pub gcs_normalised: Option<f64>,
    pub gcs_range_zero: bool,
}

#[derive(Debug, Clone, PartialEq)]
pub struct ApproachScore {
    pub instance: u32,
    pub centre: u32,
    pub class: u16,
    pub tally: Tally,
    pub ads: Option<f64>,
    pub ads_normalised: Option<f64>,
}

#[derive(Debug, Clone, PartialEq)]
pub struct DirectionScore {
    pub instance: u32,
    pub centre: u32,
    pub direction: u8,
    pub class: u16,
    pub tally: Tally,
    pub ads_released: Option<f64>,
    pub ads_released_normalised: Option<f64>,
    pub ads_binary: Option<bool>,
}

/// The centre, approach and direction tables of one scene.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct SceneScores {
    pub centres: Vec<CentreScore>,
    pub approaches: Vec<ApproachScore>,
    pub directions: Vec<DirectionScore>,
}

/// Aggregate one scene's graded candidates (pure; the stage and the tests call it). `scene` is
/// every grasp centre of the scene as (instance, centre), those without candidates (dropped by
/// the line of sight) included: their GCS is a known 0, and they count in the dense ADS.
pub fn score_scene(
    g: &[Graded],
    scene: &[(u32, u32)],
    p: &ScoresParams,
) -> Result<SceneScores, StageError> {
    type Centre = (u32, u32);
    let mut centres: BTreeMap<Centre, Tally> =
        scene.iter().map(|k| (*k, Tally::default())).collect();
    let mut classes: BTreeMap<(Centre, u16), Tally> = BTreeMap::new();
    let mut directions: BTreeMap<(Centre, u8), (u16, Tally)> = BTreeMap::new();
    for c in g {
        let k = (c.key.0, c.key.1);
        centres.entry(k).or_default().add(c);
        classes.entry((k, c.approach_class)).or_default().add(c);
        let d = directions
            .entry((k, c.key.2))
            .or_insert((c.approach_class, Tally::default()));
        if d.0 != c.approach_class {
            return Err(StageError::new(format!(
                "candidates of centre {k:?}, direction {} have two approach classes ({} and {})",
                c.key.2, d.0, c.approach_class
            )));
        }
        d.1.add(c);
    }
    let rates: BTreeMap<Centre, Rates> = centres.iter().map(|(k, t)| (*k, Rates::of(t))).collect();

    let mut out = SceneScores::default();
    let gcs: Vec<Option<f64>> = centres
        .iter()
        .map(|(k, t)| estimate_successes(t, &rates[k]))
        .collect();
    let r = range(gcs.iter().copied());
    for ((k, t), gcs) in centres.iter().zip(gcs) {
        let (lo, hi) = r.unwrap_or((0.0, 0.0));
        out.centres.push(CentreScore {
            instance: k.0,
            centre: k.1,
            tally: *t,
            gcs,
            gcs_normalised: normalise(gcs, lo, hi),
            gcs_range_zero: r.is_some_and(|(lo, hi)| hi == lo),
        });
    }

    // Paper ADS: dense over the scene's centres, a class absent at a centre counting 0.
    let ads: Vec<Option<f64>> = classes
        .iter()
        .map(|((k, _), t)| estimate_successes(t, &rates[k]))
        .collect();
    let mut by_class: BTreeMap<u16, (usize, Option<(f64, f64)>)> = BTreeMap::new();
    for (((_, v), _), a) in classes.iter().zip(&ads) {
        let e = by_class.entry(*v).or_insert((0, None));
        e.0 += 1;
        widen(&mut e.1, *a);
    }
    for (((k, v), t), a) in classes.iter().zip(ads) {
        let (present, known) = by_class[v];
        let absent_zero = present < centres.len();
        let (lo, hi) = match (known, absent_zero) {
            (Some((lo, hi)), true) => (lo.min(0.0), hi.max(0.0)),
            (Some(r), false) => r,
            (None, _) => (0.0, 0.0),
        };
        out.approaches.push(ApproachScore {
            instance: k.0,
            centre: k.1,
            class: *v,
            tally: *t,
            ads: a,
            // A class that scores 0 at every centre is 0 throughout the dense tensor (as its
            // unlisted pairs are): nothing to normalise, and 0 is its value.
            ads_normalised: if hi == 0.0 && lo == 0.0 {
                a.map(|_| 0.0)
            } else {
                normalise(a, lo, hi)
            },
        });
    }

    // Released loader: per (centre, direction), normalised over the centre's directions.
    let rel: Vec<Option<f64>> = directions
        .iter()
        .map(|((k, _), (_, t))| estimate_released(t, &rates[k], p.success_weight))
        .collect();
    let mut per_centre: BTreeMap<Centre, Option<(f64, f64)>> = BTreeMap::new();
    for (((k, _), _), a) in directions.iter().zip(&rel) {
        widen(per_centre.entry(*k).or_insert(None), *a);
    }
    for (((k, d), (class, t)), a) in directions.iter().zip(rel) {
        let (lo, hi) = per_centre[k].unwrap_or((0.0, 0.0));
        let n = normalise(a, lo, hi);
        out.directions.push(DirectionScore {
            instance: k.0,
            centre: k.1,
            direction: *d,
            class: *class,
            tally: *t,
            ads_released: a,
            ads_released_normalised: n,
            ads_binary: n.map(|x| x > p.binary_threshold),
        });
    }
    Ok(out)
}

/// The scene's candidates with their collision verdicts and simulation scores.
fn graded(ctx: &ShardContext, scene: &str, label: Procedure) -> Result<Vec<Graded>, StageError> {
    let label = label.name();
    let mut verdict: HashMap<CandidateKey, (Option<bool>, Option<f32>)> = HashMap::new();
    for b in ctx
        .inputs
        .read(crate::names::COLLISION, scene, colschema::COLLISIONS)?
    {
        let r = Rows::new(colschema::COLLISIONS, &b);
        for i in 0..r.len() {
            verdict.insert(
                candidate_key(&r, i)?,
                (r.opt_bool("pass", i)?, r.opt_f32("quality", i)?),
            );
        }
    }
    let mut sim: HashMap<CandidateKey, u8> = HashMap::new();
    let (column, outcome) = (format!("{label}_score"), format!("{label}_outcome"));
    for b in ctx
        .inputs
        .read(crate::names::SIMULATE, scene, sschema::SIMULATIONS)?
    {
        let r = Rows::new(sschema::SIMULATIONS, &b);
        for i in 0..r.len() {
            if let Some(s) = r.opt_u8(&column, i)? {
                sim.insert(candidate_key(&r, i)?, s);
                continue;
            }
            // A null score: an unstable trial decided nothing, so the candidate stays
            // unknown, as one that was not simulated; any other null is a missing label. The
            // outcome is read only here, not on every row.
            if r.opt_str(&outcome, i)?.as_deref() != Some(Outcome::Unstable.name()) {
                return Err(StageError::new(format!(
                    "scene {scene}: simulations has no `{label}` label; add it to simulate.procedures or set scores.label"
                )));
            }
        }
    }
    let mut out = Vec::new();
    for b in ctx
        .inputs
        .read(crate::names::CANDIDATES, scene, cschema::CANDIDATES)?
    {
        let r = Rows::new(cschema::CANDIDATES, &b);
        for i in 0..r.len() {
            let key = candidate_key(&r, i)?;
            let (pass, quality) = verdict.get(&key).copied().ok_or_else(|| {
                StageError::new(format!(
                    "scene {scene}: candidate {key:?} has no collision row"
                ))
            })?;
            out.push(Graded {
                key,
                approach_class: r.u16("approach_class", i)?,
                pass,
                quality,
                sim: sim.get(&key).copied(),
            });
        }
    }
    Ok(out)
}

pub struct Scores;

impl Stage for Scores {
    type Params = ScoresParams;

    /// The stage's static facts, in one place.
    const INFO: StageInfo = StageInfo {
        name: NAME,
        version: 2,
        description: "Sim-Grasp training targets: GCS per centre, ADS per centre and approach class (paper) and per centre and direction (released loader), IGS per candidate; unknown candidates are estimated or null, never failures",
        inputs: &[
            names::CENTRES,
            names::CANDIDATES,
            names::COLLISION,
            names::SIMULATE,
        ],
        optional_inputs: &[],
        tables: &[
            schema::centre_scores,
            schema::approach_scores,
            schema::direction_scores,
            schema::grasp_scores,
        ],
        item_unit: None,
    };

    fn plan(&self, _p: &ScoresParams, ctx: &PlanContext) -> Result<Vec<ShardPlan>, StageError> {
        Ok(ctx
            .upstream(crate::names::SIMULATE)?
            .iter()
            .map(|s| ShardPlan {
                id: s.id.clone(),
                fingerprint: None,
                reads: [
                    names::CENTRES,
                    names::CANDIDATES,
                    names::COLLISION,
                    names::SIMULATE,
                ]
                .iter()
                .map(|st| (st.to_string(), s.id.clone()))
                .collect(),
                data: serde_json::Value::Null,
            })
            .collect())
    }
    fn run_shard(
        &self,
        p: &ScoresParams,
        shard: &ShardPlan,
        ctx: &ShardContext,
    ) -> Result<ShardOutput, StageError> {
        let g = graded(ctx, &shard.id, p.label)?;
        let mut scene = Vec::new();
        for b in ctx
            .inputs
            .read(crate::names::CENTRES, &shard.id, kschema::CENTRES)?
        {
            let r = Rows::new(kschema::CENTRES, &b);
            for i in 0..r.len() {
                scene.push((r.u32("instance_id", i)?, r.u32("centre_id", i)?));
            }
        }
        let s = score_scene(&g, &scene, p)?;
        let mut out = ShardOutput::default();
        let m = &mut out.metrics;
        m.insert("centres".into(), s.centres.len() as f64);
        m.insert("approach_classes".into(), s.approaches.len() as f64);
        m.insert("directions".into(), s.directions.len() as f64);
        m.insert("grasps".into(), g.len() as f64);
        let unknown =
            |f: &dyn Fn(&CentreScore) -> bool| s.centres.iter().filter(|c| f(c)).count() as f64;
        m.insert("centres_gcs_null".into(), unknown(&|c| c.gcs.is_none()));
        m.insert(
            "centres_gcs_estimated".into(),
            unknown(&|c| c.gcs.is_some() && (c.tally.unsimulated() > 0 || c.tally.unchecked() > 0)),
        );
        m.insert(
            "grasps_igs_null".into(),
            g.iter().filter(|c| c.igs().is_none()).count() as f64,
        );
        if s.centres.first().is_some_and(|c| c.gcs_range_zero) {
            m.insert("scenes_zero_gcs_range".into(), 1.0);
        }
        let scene = |n: usize| Arc::new(StringArray::from(vec![shard.id.as_str(); n])) as ArrayRef;
        fn u32s<T>(v: &[T], f: impl Fn(&T) -> u32) -> ArrayRef {
            Arc::new(UInt32Array::from_iter_values(v.iter().map(f)))
        }
        fn f64s<T>(v: &[T], f: impl Fn(&T) -> Option<f64>) -> ArrayRef {
            Arc::new(Float64Array::from_iter(v.iter().map(f)))
        }
        /// The tally columns every score table carries.
        fn tally<'a, T>(
            b: BatchBuilder<'a>,
            v: &[T],
            t: impl Fn(&T) -> &Tally,
        ) -> Result<BatchBuilder<'a>, BatchError> {
            b.array("candidates", u32s(v, |x| t(x).candidates))?
                .array("checked", u32s(v, |x| t(x).checked))?
                .array("passed", u32s(v, |x| t(x).passed))?
                .array("simulated", u32s(v, |x| t(x).simulated))?
                .array("successes", u32s(v, |x| t(x).successes))
        }
        let c = &s.centres;
        let table = schema::centre_scores();
        let b = BatchBuilder::new(&table)
            .array("scene_id", scene(c.len()))?
            .array("instance_id", u32s(c, |r| r.instance))?
            .array("centre_id", u32s(c, |r| r.centre))?;
        let centres = tally(b, c, |r| &r.tally)?
            .array("gcs", f64s(c, |r| r.gcs))?
            .array("gcs_normalised", f64s(c, |r| r.gcs_normalised))?
            .col(
                "gcs_range_zero",
                BooleanArray::from_iter(c.iter().map(|r| Some(r.gcs_range_zero))),
            )?
            .finish()?;
        let a = &s.approaches;
        let table = schema::approach_scores();
        let b = BatchBuilder::new(&table)
            .array("scene_id", scene(a.len()))?
            .array("instance_id", u32s(a, |r| r.instance))?
            .array("centre_id", u32s(a, |r| r.centre))?
            .col(
                "approach_class",
                UInt16Array::from_iter_values(a.iter().map(|r| r.class)),
            )?;
        let approaches = tally(b, a, |r| &r.tally)?
            .array("ads", f64s(a, |r| r.ads))?
            .array("ads_normalised", f64s(a, |r| r.ads_normalised))?
            .finish()?;
        let d = &s.directions;
        let table = schema::direction_scores();
        let b = BatchBuilder::new(&table)
            .array("scene_id", scene(d.len()))?
            .array("instance_id", u32s(d, |r| r.instance))?
            .array("centre_id", u32s(d, |r| r.centre))?
            .col(
                "direction_index",
                UInt8Array::from_iter_values(d.iter().map(|r| r.direction)),
            )?
            .col(
                "approach_class",
                UInt16Array::from_iter_values(d.iter().map(|r| r.class)),
            )?;
        let directions = tally(b, d, |r| &r.tally)?
            .array("ads_released", f64s(d, |r| r.ads_released))?
            .array(
                "ads_released_normalised",
                f64s(d, |r| r.ads_released_normalised),
            )?
            .col(
                "ads_binary",
                BooleanArray::from_iter(d.iter().map(|r| r.ads_binary)),
            )?
            .finish()?;
        let u8s =
            |f: fn(&CandidateKey) -> u8| UInt8Array::from_iter_values(g.iter().map(|r| f(&r.key)));
        let grasps = BatchBuilder::new(&schema::grasp_scores())
            .array("scene_id", scene(g.len()))?
            .array("instance_id", u32s(&g, |r: &Graded| r.key.0))?
            .array("centre_id", u32s(&g, |r: &Graded| r.key.1))?
            .col("direction_index", u8s(|k| k.2))?
            .col("angle_index", u8s(|k| k.3))?
            .col("depth_index", u8s(|k| k.4))?
            .col(
                "approach_class",
                UInt16Array::from_iter_values(g.iter().map(|r| r.approach_class)),
            )?
            .col("igs", UInt8Array::from_iter(g.iter().map(|r| r.igs())))?
            .col(
                "collision_quality",
                Float32Array::from_iter(g.iter().map(|r| r.quality)),
            )?
            .finish()?;
        out.tables
            .insert(schema::CENTRE_SCORES.into(), vec![centres]);
        out.tables
            .insert(schema::APPROACH_SCORES.into(), vec![approaches]);
        out.tables
            .insert(schema::DIRECTION_SCORES.into(), vec![directions]);
        out.tables.insert(schema::GRASP_SCORES.into(), vec![grasps]);
        Ok(out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn g(key: CandidateKey, class: u16, pass: Option<bool>, sim: Option<u8>, q: f32) -> Graded {
        Graded {
            key,
            approach_class: class,
            pass,
            quality: pass.map(|_| q),
            sim,
        }
    }
    const PASS: Option<bool> = Some(true);
    const FAIL: Option<bool> = Some(false);
    const UNCHECKED: Option<bool> = None;

    /// Two centres. Centre 0: directions 0 and 1 both snap to class 5, direction 2 to class 7;
    /// one passed candidate is not simulated. Centre 1: direction 0 (class 5) has a candidate
    /// collision never checked, direction 1 is class 9. Classes 7 and 9 are absent at the
    /// other centre.
    fn scene() -> Vec<Graded> {
        vec![
            g((1, 0, 0, 0, 0), 5, PASS, Some(1), 1.0),
            g((1, 0, 0, 0, 1), 5, PASS, Some(0), 1.0),
            g((1, 0, 0, 1, 0), 5, FAIL, None, 0.5),
            g((1, 0, 1, 0, 0), 5, PASS, Some(1), 1.0),
            g((1, 0, 1, 0, 1), 5, FAIL, None, 0.75),
            g((1, 0, 2, 0, 0), 7, PASS, None, 1.0),
            g((1, 1, 0, 0, 0), 5, PASS, Some(0), 1.0),
            g((1, 1, 0, 0, 1), 5, UNCHECKED, None, 0.0),
            g((1, 1, 1, 0, 0), 9, FAIL, None, 0.25),
        ]
    }

    #[test]
    fn unknown_candidates_are_null_and_estimated_from_their_centre() {
        let c = scene();
        assert_eq!(c[2].igs(), Some(0), "a collision failure is a known 0");
        assert_eq!(c[5].igs(), None, "passed, not simulated: unknown");
        assert_eq!(c[7].igs(), None, "never checked: unknown, not a failure");
        let s = score_scene(&c, &[], &ScoresParams::default()).unwrap();
        let t0 = Tally {
            candidates: 6,
            checked: 6,
            passed: 4,
            simulated: 3,
            successes: 2,
            failed_quality: 1.25,
        };
        // Centre 0: 2 successes + 1 unsimulated × p_sim (2/3). Centre 1: p_sim = 0, so its
        // unchecked candidate adds 1 × 0.5 × 0 = 0. Normalised over the scene: 1 and 0.
        assert_eq!(s.centres[0].tally, t0);
        assert_eq!(s.centres[0].gcs, Some(2.0 + 2.0 / 3.0));
        assert_eq!(s.centres[1].gcs, Some(0.0));
        assert_eq!(
            [s.centres[0].gcs_normalised, s.centres[1].gcs_normalised],
            [Some(1.0), Some(0.0)]
        );
        // A centre whose passing candidates were never simulated has no rate: null, not 0.
        let only = vec![
            g((2, 0, 0, 0, 0), 5, PASS, None, 1.0),
            g((2, 0, 0, 0, 1), 5, FAIL, None, 0.5),
        ];
        let s = score_scene(&only, &[], &ScoresParams::default()).unwrap();
        assert_eq!(s.centres[0].gcs, None);
        assert_eq!(s.approaches[0].ads, None);
        assert_eq!(s.directions[0].ads_released, None);
        assert!(!s.centres[0].gcs_range_zero);
    }

    /// The paper's ADS is dense over K × V: a class absent at a centre counts 0 in its min.
    #[test]
    fn dense_paper_ads_with_an_absent_class() {
        let s = score_scene(&scene(), &[], &ScoresParams::default()).unwrap();
        let got: Vec<(u32, u16, Option<f64>, Option<f64>)> = s
            .approaches
            .iter()
            .map(|a| (a.centre, a.class, a.ads, a.ads_normalised))
            .collect();
        assert_eq!(
            got,
            vec![
                // Class 5 at both centres: 2 and 0 → 1 and 0.
                (0, 5, Some(2.0), Some(1.0)),
                // Class 7 only at centre 0 (0.667 estimated): centre 1 counts 0, so → 1, not null.
                (0, 7, Some(2.0 / 3.0), Some(1.0)),
                (1, 5, Some(0.0), Some(0.0)),
                // Class 9 only at centre 1, 0 there and 0 where absent: 0 throughout, so 0
                // (as its unlisted pair at centre 0 is).
                (1, 9, Some(0.0), Some(0.0)),
            ]
        );
    }

    /// The released loader's ADS is per (centre, direction); two directions in one class keep
    /// a row each.
    #[test]
    fn released_ads_per_direction_with_two_directions_in_one_class() {
        let s = score_scene(&scene(), &[], &ScoresParams::default()).unwrap();
        type Row = (u32, u8, u16, Option<f64>, Option<f64>, Option<bool>);
        let got: Vec<Row> = s
            .directions
            .iter()
            .map(|d| {
                (
                    d.centre,
                    d.direction,
                    d.class,
                    d.ads_released,
                    d.ads_released_normalised,
                    d.ads_binary,
                )
            })
            .collect();
        // Centre 0, weight 10: direction 0 = 10 + 1 + 0.5 = 11.5, direction 1 = 10 + 0.75 =
        // 10.75 (both class 5), direction 2 = one unsimulated passed candidate at its expected
        // term 10 · 2/3 + (1 − 2/3) = 7; normalised over the three: 1, 0.8333, 0.
        // Centre 1: direction 0 = 1 (simulated failure, quality 1) + the unchecked one at
        // p_pass (0.5) × 1 + 0.5 × the failed mean quality (0.25) = 1.625; direction 1 = 0.25.
        let p_sim = 2.0 / 3.0;
        let d2 = p_sim * 10.0 + (1.0 - p_sim);
        assert_eq!(
            got,
            vec![
                (0, 0, 5, Some(11.5), Some(1.0), Some(true)),
                (
                    0,
                    1,
                    5,
                    Some(10.75),
                    Some((10.75 - d2) / (11.5 - d2)),
                    Some(false)
                ),
                (0, 2, 7, Some(d2), Some(0.0), Some(false)),
                (1, 0, 5, Some(1.625), Some(1.0), Some(true)),
                (1, 1, 9, Some(0.25), Some(0.0), Some(false)),
            ]
        );
    }

    /// A centre the line of sight dropped has no candidates: its GCS is a known 0, not null,
    /// and it counts as an absent class in the dense ADS.
    #[test]
    fn a_centre_without_candidates_scores_a_known_zero() {
        let with = score_scene(
            &scene(),
            &[(1, 0), (1, 1), (1, 2)],
            &ScoresParams::default(),
        )
        .unwrap();
        let c = &with.centres[2];
        assert_eq!((c.centre, c.tally.candidates, c.gcs), (2, 0, Some(0.0)));
        assert_eq!(c.gcs_normalised, Some(0.0));
        // Class 5, at centres 0 and 1 only, now has centre 2 at 0 in its min: unchanged here
        // (its min was 0 already); class 9 is still 0 everywhere.
        assert_eq!(
            with.approaches,
            score_scene(&scene(), &[], &ScoresParams::default())
                .unwrap()
                .approaches
        );
    }

    #[test]
    fn a_zero_gcs_range_is_recorded_not_divided() {
        let cands = vec![
            g((1, 0, 0, 0, 0), 5, PASS, Some(0), 1.0),
            g((2, 0, 0, 0, 0), 5, FAIL, None, 0.5),
        ];
        let s = score_scene(&cands, &[], &ScoresParams::default()).unwrap();
        assert!(
            s.centres
                .iter()
                .all(|c| c.gcs_normalised.is_none() && c.gcs_range_zero),
            "{:?}",
            s.centres
        );
        // One direction per centre: the released normalisation has a zero range too.
        assert!(
            s.directions
                .iter()
                .all(|d| d.ads_released_normalised.is_none() && d.ads_binary.is_none())
        );
    }
}
