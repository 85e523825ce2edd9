//! `graspforge diff A B`: what changed between two dataset versions (tags of one store, or the
//! current state of two stores): the recipe's parameter differences, per stage the shards
//! added / removed / changed (same id, new key) / unchanged, the trials whose labels changed
//! (keyed by the candidate key), and the change in success rate per object.

use std::collections::{BTreeMap, BTreeSet, HashMap};
use std::sync::Arc;

use arrow_array::{StringArray, UInt8Array, UInt32Array};
use graspforge_pipeline::engine::Snapshot;
use graspforge_pipeline::parquet_io::{FileMeta, Layout, encode};
use graspforge_pipeline::{Engine, PipelineError};
use graspforge_schemas::BatchBuilder;
use graspforge_schemas::{diff as schema, scenes as sschema, simulations as simschema};
use graspforge_stages::columns::Rows;
use graspforge_stages::inputs::{CandidateKey, candidate_key};
use serde::Serialize;
use serde_json::Value;

/// One side of a diff: the engine of its store and the version.
pub struct Side<'a> {
    pub engine: &'a Engine,
    pub snapshot: Snapshot,
}

#[derive(Debug, Clone, Default, Serialize)]
pub struct StageDiff {
    pub stage: String,
    pub added: usize,
    pub removed: usize,
    pub changed: usize,
    pub unchanged: usize,
}

#[derive(Debug, Clone, Serialize)]
pub struct TrialChange {
    pub scene: String,
    pub key: CandidateKey,
    pub change: &'static str,
    pub tug: (Option<String>, Option<String>),
    pub released: (Option<String>, Option<String>),
}

#[derive(Debug, Clone, Serialize)]
pub struct ObjectDelta {
    pub object: String,
    pub trials: (u64, u64),
    pub rate: (f64, f64),
}

#[derive(Debug, Clone, Serialize)]
pub struct DiffReport {
    pub a: String,
    pub b: String,
    /// A side's recipe was cut by `run --until` (a store's recorded recipe after such a run):
    /// the stages it left out show as removed or added, though the other side's were never
    /// compared with anything.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub a_cut: Option<graspforge_pipeline::Cut>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub b_cut: Option<graspforge_pipeline::Cut>,
    /// `stage.param: before → after` (and the seed).
    pub params: Vec<String>,
    pub stages: Vec<StageDiff>,
    pub trials_added: usize,
    pub trials_removed: usize,
    pub trials_changed: usize,
    pub trials_unchanged: usize,
    pub changes: Vec<TrialChange>,
    /// Objects whose tug success rate differs.
    pub objects: Vec<ObjectDelta>,
}

fn flatten(prefix: &str, v: &Value, out: &mut BTreeMap<String, String>) {
    match v {
        Value::Object(m) => {
            for (k, x) in m {
                flatten(&format!("{prefix}.{k}"), x, out);
            }
        }
        _ => {
            out.insert(prefix.to_string(), v.to_string());
        }
    }
}

type Labels = HashMap<(String, CandidateKey), (Option<String>, Option<String>, Option<u8>)>;
/// (scene, instance) → object id.
type Objects = HashMap<(String, u32), String>;

fn err(e: graspforge_pipeline::StageError) -> PipelineError {
    PipelineError::Usage(e.to_string())
}

/// Every trial's (tug outcome, released outcome, tug score), and instance → object.
fn labels(side: &Side) -> Result<(Labels, Objects), PipelineError> {
    let mut out: Labels = HashMap::new();
    let mut objects = HashMap::new();
    let empty = BTreeMap::new();
    for key in side
        .snapshot
        .shards
        .get(graspforge_stages::names::SIMULATE)
        .unwrap_or(&empty)
        .values()
    {
        for b in side.engine.read_key(key, simschema::SIMULATIONS)? {
            let r = Rows::new(simschema::SIMULATIONS, &b);
            use arrow_array::Array;
            use arrow_array::cast::AsArray;
            let s = |n: &str| b.column_by_name(n).map(|c| c.as_string::<i32>().clone());
            let (t, rl) = (s("tug_outcome"), s("released_outcome"));
            let ts = b
                .column_by_name("tug_score")
                .map(|c| c.as_primitive::<arrow_array::types::UInt8Type>().clone());
            for i in 0..r.len() {
                let get = |a: &Option<StringArray>| {
                    a.as_ref()
                        .and_then(|a| (!a.is_null(i)).then(|| a.value(i).to_string()))
                };
                let score = ts
                    .as_ref()
                    .and_then(|a| (!a.is_null(i)).then(|| a.value(i)));
                out.insert(
                    (
                        r.str("scene_id", i).map_err(err)?,
                        candidate_key(&r, i).map_err(err)?,
                    ),
                    (get(&t), get(&rl), score),
                );
            }
        }
    }
    for key in side
        .snapshot
        .shards
        .get(graspforge_stages::names::SCENES)
        .unwrap_or(&empty)
        .values()
    {
        for b in side.engine.read_key(key, sschema::SCENE_OBJECTS)? {
            let r = Rows::new(sschema::SCENE_OBJECTS, &b);
            for i in 0..r.len() {
                objects.insert(
                    (
                        r.str("scene_id", i).map_err(err)?,
                        r.u32("instance_id", i).map_err(err)?,
                    ),
                    r.str("object_id", i).map_err(err)?,
                );
            }
        }
    }
    Ok((out, objects))
}

pub fn diff(a: &Side, b: &Side) -> Result<DiffReport, PipelineError> {
    // Parameters.
    let mut params = Vec::new();
    if a.snapshot.recipe.seed != b.snapshot.recipe.seed {
        params.push(format!(
            "seed: {} → {}",
            a.snapshot.recipe.seed, b.snapshot.recipe.seed
        ));
    }
    let (mut fa, mut fb) = (BTreeMap::new(), BTreeMap::new());
    for (st, v) in &a.snapshot.recipe.stages {
        flatten(st, v, &mut fa);
    }
    for (st, v) in &b.snapshot.recipe.stages {
        flatten(st, v, &mut fb);
    }
    let keys: BTreeSet<&String> = fa.keys().chain(fb.keys()).collect();
    for k in keys {
        let (x, y) = (fa.get(k), fb.get(k));
        if x != y {
            let show = |v: Option<&String>| v.cloned().unwrap_or_else(|| "(absent)".into());
            params.push(format!("{k}: {} → {}", show(x), show(y)));
        }
    }
    // Shards.
    let stages: BTreeSet<&String> = a
        .snapshot
        .shards
        .keys()
        .chain(b.snapshot.shards.keys())
        .collect();
    let empty = BTreeMap::new();
    let mut stage_diffs = Vec::new();
    for st in stages {
        let (x, y) = (
            a.snapshot.shards.get(st).unwrap_or(&empty),
            b.snapshot.shards.get(st).unwrap_or(&empty),
        );
        let mut d = StageDiff {
            stage: st.clone(),
            ..Default::default()
        };
        for (id, k) in x {
            match y.get(id) {
                None => d.removed += 1,
                Some(k2) if k2 == k => d.unchanged += 1,
                Some(_) => d.changed += 1,
            }
        }
        d.added = y.keys().filter(|id| !x.contains_key(*id)).count();
        stage_diffs.push(d);
    }
    // Trials.
    let ((la, oa), (lb, ob)) = (labels(a)?, labels(b)?);
    let all: BTreeSet<&(String, CandidateKey)> = la.keys().chain(lb.keys()).collect();
    let mut changes = Vec::new();
    let mut unchanged = 0;
    for k in all {
        let (x, y) = (la.get(k), lb.get(k));
        let change = match (x, y) {
            (Some(_), None) => "removed",
            (None, Some(_)) => "added",
            (Some(x), Some(y)) if x.0 == y.0 && x.1 == y.1 => {
                unchanged += 1;
                continue;
            }
            _ => "changed",
        };
        changes.push(TrialChange {
            scene: k.0.clone(),
            key: k.1,
            change,
            tug: (x.and_then(|v| v.0.clone()), y.and_then(|v| v.0.clone())),
            released: (x.and_then(|v| v.1.clone()), y.and_then(|v| v.1.clone())),
        });
    }
    // Success rate per object, before → after.
    let rate = |l: &Labels, o: &Objects| {
        let mut m: BTreeMap<String, (u64, u64)> = BTreeMap::new();
        for ((scene, key), v) in l {
            if let Some(s) = v.2 {
                let obj = o
                    .get(&(scene.clone(), key.0))
                    .cloned()
                    .unwrap_or_else(|| format!("{scene}/{}", key.0));
                let e = m.entry(obj).or_default();
                e.0 += 1;
                e.1 += s as u64;
            }
        }
        m
    };
    let (ra, rb) = (rate(&la, &oa), rate(&lb, &ob));
    let objs: BTreeSet<&String> = ra.keys().chain(rb.keys()).collect();
    let mut objects = Vec::new();
    for o in objs {
        let (x, y) = (
            ra.get(o).copied().unwrap_or((0, 0)),
            rb.get(o).copied().unwrap_or((0, 0)),
        );
        let r = |(t, s): (u64, u64)| if t == 0 { 0.0 } else { s as f64 / t as f64 };
        if x != y {
            objects.push(ObjectDelta {
                object: o.clone(),
                trials: (x.0, y.0),
                rate: (r(x), r(y)),
            });
        }
    }
    let count = |c: &str| changes.iter().filter(|t| t.change == c).count();
    Ok(DiffReport {
        a: a.snapshot.label.clone(),
        b: b.snapshot.label.clone(),
        a_cut: a.snapshot.recipe.cut.clone(),
        b_cut: b.snapshot.recipe.cut.clone(),
        params,
        stages: stage_diffs,
        trials_added: count("added"),
        trials_removed: count("removed"),
        trials_changed: count("changed"),
        trials_unchanged: unchanged,
        changes,
        objects,
    })
}

/// The changed trials as Parquet (schema `trial_changes`).
pub fn changes_parquet(r: &DiffReport) -> Result<Vec<u8>, PipelineError> {
    let c = &r.changes;
    let opt = |f: fn(&TrialChange) -> Option<&str>| {
        Arc::new(StringArray::from_iter(c.iter().map(f))) as arrow_array::ArrayRef
    };
    let t = schema::trial_changes();
    let b = BatchBuilder::new(&t)
        .array(
            "scene_id",
            Arc::new(StringArray::from_iter_values(
                c.iter().map(|x| x.scene.as_str()),
            )),
        )?
        .array(
            "instance_id",
            Arc::new(UInt32Array::from_iter_values(c.iter().map(|x| x.key.0))),
        )?
        .array(
            "centre_id",
            Arc::new(UInt32Array::from_iter_values(c.iter().map(|x| x.key.1))),
        )?
        .array(
            "direction_index",
            Arc::new(UInt8Array::from_iter_values(c.iter().map(|x| x.key.2))),
        )?
        .array(
            "angle_index",
            Arc::new(UInt8Array::from_iter_values(c.iter().map(|x| x.key.3))),
        )?
        .array(
            "depth_index",
            Arc::new(UInt8Array::from_iter_values(c.iter().map(|x| x.key.4))),
        )?
        .array(
            "change",
            Arc::new(StringArray::from_iter_values(c.iter().map(|x| x.change))),
        )?
        .array("tug_before", opt(|x| x.tug.0.as_deref()))?
        .array("tug_after", opt(|x| x.tug.1.as_deref()))?
        .array("released_before", opt(|x| x.released.0.as_deref()))?
        .array("released_after", opt(|x| x.released.1.as_deref()))?
        .finish()
        .map_err(|e| PipelineError::Usage(e.to_string()))?;
    Ok(encode(
        &t,
        &[b],
        &FileMeta {
            stage: "diff",
            shard_id: "",
            shard_key: "",
        },
        Layout::default(),
    )?
    .to_vec())
}

/// The terminal summary.
pub fn render_text(r: &DiffReport) -> String {
    use std::fmt::Write;
    let mut s = String::new();
    let _ = writeln!(s, "A: {}\nB: {}", r.a, r.b);
    for (side, cut) in [("A", &r.a_cut), ("B", &r.b_cut)] {
        if let Some(c) = cut {
            let _ = writeln!(s, "{side}: {}", c.describe());
        }
    }
    let _ = writeln!(s, "\nparameters:");
    if r.params.is_empty() {
        let _ = writeln!(s, "  no difference");
    }
    for p in &r.params {
        let _ = writeln!(s, "  {p}");
    }
    let _ = writeln!(
        s,
        "\n{:>12} {:>6} {:>8} {:>8} {:>10}",
        "stage", "added", "removed", "changed", "unchanged"
    );
    for d in &r.stages {
        let _ = writeln!(
            s,
            "{:>12} {:>6} {:>8} {:>8} {:>10}",
            d.stage, d.added, d.removed, d.changed, d.unchanged
        );
    }
    let _ = writeln!(
        s,
        "\ntrials: {} changed, {} added, {} removed, {} unchanged",
        r.trials_changed, r.trials_added, r.trials_removed, r.trials_unchanged
    );
    let mut moves: BTreeMap<String, usize> = BTreeMap::new();
    for c in r.changes.iter().filter(|c| c.change == "changed") {
        let show = |v: &Option<String>| v.clone().unwrap_or_else(|| "-".into());
        *moves
            .entry(format!("tug {} → {}", show(&c.tug.0), show(&c.tug.1)))
            .or_default() += 1;
    }
    for (m, n) in &moves {
        let _ = writeln!(s, "  {m}: {n}");
    }
    if r.objects.is_empty() {
        let _ = writeln!(
            s,
            "\ntug success rate per object, A → B: no object's rate changed"
        );
    } else {
        let _ = writeln!(s, "\ntug success rate per object, A → B:");
        for o in &r.objects {
            let _ = writeln!(
                s,
                "  {:<28} {:>5.1}% ({}) → {:>5.1}% ({})",
                o.object,
                100.0 * o.rate.0,
                o.trials.0,
                100.0 * o.rate.1,
                o.trials.1
            );
        }
    }
    s
}
