//! Stage `train`: Sim-GraspNet trained on the dataset's `train` scenes and validated on its
//! `val` scenes each epoch (never reading a `test` scene), streaming one scene at a time from
//! the committed clouds, centres and scores shards. One shard: its key covers the parameters,
//! the seed and the key of every shard it reads, so a changed label retrains and an unchanged
//! dataset does not.

use std::sync::Arc;
use std::time::Instant;

use arrow_array::types::{Float32Type, UInt32Type};
use arrow_array::{Float64Array, RecordBatch, StringArray, UInt32Array};
use burn::prelude::*;
use graspforge_pipeline::params::{Finite, POSITIVE};
use graspforge_pipeline::{
    ParamProblem, PlanContext, ShardContext, ShardOutput, ShardPlan, Stage, StageError, StageInfo,
    derive_seed,
};
use graspforge_schemas::{BatchBuilder, train as schema};
use graspforge_stages::arrays::lists;
use graspforge_stages::clouds::{SceneClouds, Which};
use graspforge_stages::names;
use graspforge_stages::targets::scene_targets;
use rand::SeedableRng;
use rand::seq::SliceRandom;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::batch::make_batch;
use crate::checkpoint::{Checkpoint, MetricRow};
use crate::example::{Cloud, Example, ExampleOptions, build_example};
use crate::fit::{LossValues, adam, evaluate_with_affordance, step};
use crate::loss::LossWeights;
use crate::metrics::spearman;
use crate::net::{NetConfig, SimGraspNet};

pub const NAME: &str = names::TRAIN;

/// The scratch file holding the last epoch checkpoint.
const CHECKPOINT: &str = "epoch-checkpoint";
/// Scenes whose examples wait, built, for the training step (one more is being built).
const PREFETCH: usize = 2;

/// The state a checkpoint holds, loaded into `model` and a fresh optimizer: (optimizer,
/// metric rows, epochs done).
fn resume(
    bytes: &[u8],
    epochs: u32,
    model: &mut SimGraspNet,
    optim: burn::optim::ModuleOptimizer,
    dev: &Device,
) -> Result<(burn::optim::ModuleOptimizer, Vec<MetricRow>, u32), crate::TrainError> {
    let c = Checkpoint::from_bytes(bytes)?;
    if c.epochs_done > epochs {
        return Err(crate::TrainError::Checkpoint(format!(
            "{} epochs done, the recipe asks for {epochs}",
            c.epochs_done
        )));
    }
    model.set_weights(&c.weights, dev)?;
    Ok((
        optim.load_record(c.optimizer_record()?),
        c.rows,
        c.epochs_done,
    ))
}

/// Which network shape (see docs/training.md).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum NetPreset {
    /// The released widths, 20,000 points, 2,048 seeds: for a GPU.
    Paper,
    /// The same architecture sized for a 2-core CPU.
    Cpu,
    /// For tests.
    Tiny,
}

/// Which clouds of a scene are examples.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum CloudChoice {
    /// The single views.
    Sv,
    /// The merged multi-view cloud.
    Mv,
    Both,
}

impl CloudChoice {
    /// The clouds this choice reads.
    pub fn which(self) -> Which {
        match self {
            CloudChoice::Sv => Which::Sv,
            CloudChoice::Mv => Which::Mv,
            CloudChoice::Both => Which::All,
        }
    }
}

/// Which burn backend trains.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum TrainBackend {
    /// burn's flex CPU backend (every build).
    Cpu,
    /// CUDA, GPU 0 (a build with the `cuda` feature: `cargo build --release --features cuda`).
    Cuda,
}

impl TrainBackend {
    /// The device, or why this build cannot give it.
    pub fn device(self) -> Result<Device, String> {
        match self {
            TrainBackend::Cpu => Ok(Device::flex()),
            #[cfg(feature = "cuda")]
            TrainBackend::Cuda => Ok(Device::cuda(0)),
            #[cfg(not(feature = "cuda"))]
            TrainBackend::Cuda => Err(
                "this build has no CUDA backend: rebuild with `cargo build --release --features cuda`"
                    .into(),
            ),
        }
    }
}

impl Finite for NetPreset {}
impl Finite for CloudChoice {}
impl Finite for TrainBackend {}

graspforge_pipeline::params! {
    pub struct TrainParams {
        /// Where to train: `cpu` (burn's flex backend) or `cuda` (a build with the `cuda`
        /// feature). In the key: backends round differently, so their weights differ.
        pub backend: TrainBackend = TrainBackend::Cpu, unit "choice";
        /// Network shape: `paper`, `cpu` or `tiny`.
        pub preset: NetPreset = NetPreset::Cpu, unit "choice";
        /// Clouds used as examples: `sv`, `mv` or `both`.
        pub clouds: CloudChoice = CloudChoice::Mv, unit "choice";
        /// Passes over the train scenes.
        pub epochs: u32 = 10, unit "count", range 1..;
        /// Examples per optimisation step (released: 8).
        pub batch_size: u32 = 4, unit "count", range 1..;
        /// Adam learning rate at the first epoch (released: 1e-4 at batch 8).
        pub lr: f64 = 1e-3, unit "1", range POSITIVE;
        /// Epochs (0-based) from which the learning rate is multiplied by `lr_decay` once
        /// more, a step schedule (released: [30, 34, 38]); empty keeps it constant.
        pub lr_milestones: Vec<u32> = Vec::new(), unit "list";
        /// The factor applied at each milestone (released: 0.1).
        pub lr_decay: f64 = 0.1, unit "1", range POSITIVE;
        /// Loss weight of the affordance term (released: 45).
        pub affordance_weight: f64 = 45.0, unit "1", range 0.0..;
        /// Loss weight of the approach term (released: 95).
        pub approach_weight: f64 = 95.0, unit "1", range 0.0..;
        /// Loss weight of the grasp term (released: 70).
        pub grasp_weight: f64 = 70.0, unit "1", range 0.0..;
        /// Train the approach head on the normalised ADS instead of its binary target.
        pub soft_approach: bool = false, unit "flag";
        /// Augment training examples (scale U(0.9, 1.2), rotation ±30° about x).
        pub augment: bool = true, unit "flag";
        /// Crop each cloud to the objects' bounding box in x and y grown by this margin
        /// before sampling its points (0 keeps the whole cloud, as released): uncropped,
        /// the table is most of the points and the affordance head learns only "table = 0".
        pub crop_margin: f64 = 0.05, unit "m", range 0.0..;
        /// Weigh the affordance loss so the known table points and the known object points
        /// count half each (false: a plain mean over known points, as released). Unbalanced,
        /// the table (most points, target 0) teaches the head that up-facing, low, flat
        /// surfaces score 0, which ranks the objects' best grasp spots last.
        pub balance_affordance: bool = true, unit "flag";
        /// Train on at most this many of the train scenes, the first in scene order (0 = all
        /// of them): a learning curve of the evaluation against the amount of training data.
        pub max_train_scenes: u32 = 0, unit "count";
    }
}

impl TrainParams {
    /// The learning rate of `epoch` (0-based): `lr` × `lr_decay`^(milestones ≤ epoch).
    pub fn lr_at(&self, epoch: u32) -> f64 {
        let passed = self.lr_milestones.iter().filter(|&&m| m <= epoch).count();
        self.lr * self.lr_decay.powi(passed as i32)
    }

    pub fn net(&self) -> NetConfig {
        match self.preset {
            NetPreset::Paper => NetConfig::paper(),
            NetPreset::Cpu => NetConfig::cpu(),
            NetPreset::Tiny => NetConfig::tiny(),
        }
    }
    pub fn weights(&self) -> LossWeights {
        LossWeights {
            affordance: self.affordance_weight as f32,
            approach: self.approach_weight as f32,
            grasp: self.grasp_weight as f32,
        }
    }
}

/// A scene's split as `scenes` planned it (None without a `splits` stage).
#[derive(Deserialize)]
struct SceneSplit {
    split: Option<[String; 2]>,
}

/// What `plan` hands `run_shard`: the scenes of each split that has scores.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct TrainPlan {
    pub train: Vec<String>,
    pub val: Vec<String>,
}

pub struct Train;

/// Running sums of loss terms over examples.
#[derive(Default)]
struct Sums {
    n: u32,
    v: [f64; 4],
}

impl Sums {
    fn add(&mut self, l: LossValues, n: usize) {
        for (s, x) in self
            .v
            .iter_mut()
            .zip([l.affordance, l.approach, l.grasp, l.total])
        {
            *s += x as f64 * n as f64;
        }
        self.n += n as u32;
    }
    fn mean(&self) -> [f64; 4] {
        self.v.map(|x| x / self.n.max(1) as f64)
    }
}

impl Train {
    /// The examples of one scene: each chosen cloud with the scene's targets.
    fn scene_examples(
        p: &TrainParams,
        cfg: &NetConfig,
        ctx: &ShardContext,
        scene: &str,
        opts: &ExampleOptions,
        draw: &str,
    ) -> Result<Vec<Example>, StageError> {
        let t = scene_targets(ctx.inputs, scene)?;
        let mut out = Vec::new();
        // Only the images of the chosen kind are read, and one cloud is rebuilt at a time.
        let clouds = SceneClouds::open(ctx.inputs, scene, p.clouds.which())?;
        for m in &clouds.clouds {
            let c = clouds.points(m.cloud_id)?;
            let cloud = Cloud {
                points: &c.points,
                normals: &c.normals,
                instances: &c.instance_ids,
            };
            let seed = derive_seed(ctx.seed, draw, &format!("{scene}/{}", m.cloud_id));
            out.push(
                build_example(scene, &cloud, &t, cfg, opts, seed).map_err(StageError::caused_by)?,
            );
        }
        Ok(out)
    }
}

impl Stage for Train {
    type Params = TrainParams;

    const INFO: StageInfo = StageInfo {
        name: NAME,
        version: 1,
        description: "Train Sim-GraspNet (burn, CPU by default) on the train scenes, validating on the val scenes each epoch; commits the weights, the per-epoch losses and the resolved config",
        inputs: &[names::SCENES, names::CLOUDS, names::CENTRES, names::SCORES],
        optional_inputs: &[],
        tables: &[
            schema::training_metrics,
            schema::model_weights,
            schema::model_config,
        ],
        item_unit: Some("scenes"),
    };

    fn check(&self, p: &TrainParams) -> Result<(), ParamProblem> {
        if let Err(m) = p.backend.device() {
            return ParamProblem::err("backend", m);
        }
        if let Err(e) = p.net().check() {
            return ParamProblem::err("preset", e.to_string());
        }
        Ok(())
    }

    /// The parameters in the key, without `max_train_scenes` at its default (0), so that the
    /// parameter's arrival left every trained model's key as it was.
    fn key_params(&self, p: &TrainParams) -> serde_json::Value {
        let mut v = serde_json::to_value(p).expect("parameters serialise");
        if p.max_train_scenes == 0
            && let Some(m) = v.as_object_mut()
        {
            m.remove("max_train_scenes");
        }
        v
    }

    fn plan(&self, p: &TrainParams, ctx: &PlanContext) -> Result<Vec<ShardPlan>, StageError> {
        let scored: std::collections::BTreeSet<&str> = ctx
            .upstream(names::SCORES)?
            .iter()
            .map(|s| s.id.as_str())
            .collect();
        let mut plan = TrainPlan {
            train: Vec::new(),
            val: Vec::new(),
        };
        for s in ctx.upstream(names::SCENES)? {
            if !scored.contains(s.id.as_str()) {
                continue;
            }
            let split: SceneSplit = s.data()?;
            // Without a `splits` stage every scene is `all`: all of them train, none validate.
            match split.split.as_ref().map(|x| x[0].as_str()) {
                None | Some("train") | Some("all") => plan.train.push(s.id.clone()),
                Some("val") => plan.val.push(s.id.clone()),
                _ => {} // test: never read
            }
        }
        if plan.train.is_empty() {
            return Err(StageError::new(
                "no scored scene in the train split: nothing to train on",
            ));
        }
        if p.max_train_scenes > 0 {
            plan.train.truncate(p.max_train_scenes as usize);
        }
        let reads = plan
            .train
            .iter()
            .chain(&plan.val)
            .flat_map(|id| {
                [names::CLOUDS, names::CENTRES, names::SCORES]
                    .map(|st| (st.to_string(), id.clone()))
            })
            .collect();
        let mut shard = ShardPlan::new("model").with_data(&plan);
        shard.reads = reads;
        Ok(vec![shard])
    }

    fn run_shard(
        &self,
        p: &TrainParams,
        shard: &ShardPlan,
        ctx: &ShardContext,
    ) -> Result<ShardOutput, StageError> {
        let plan: TrainPlan = shard.data()?;
        let cfg = p.net();
        cfg.check().map_err(StageError::caused_by)?;
        let w = p.weights();
        let dev = p.backend.device().map_err(StageError::new)?.autodiff();
        let mut model = SimGraspNet::new(&cfg, ctx.seed, &dev);
        let mut optim = adam();
        let mut rows: Vec<MetricRow> = Vec::new();
        // Resume from the last epoch checkpoint of this very key, if a run was killed. One
        // that does not decode or fit (cut short, or from another build of this stage) is
        // set aside, and training starts over: a bad working file must not block the shard.
        let mut first_epoch = 0;
        let mut discarded = false;
        if let Some(bytes) = ctx.scratch.load(CHECKPOINT)? {
            match resume(&bytes, p.epochs, &mut model, optim.clone(), &dev) {
                Ok((o, r, e)) => (optim, rows, first_epoch) = (o, r, e),
                Err(_) => {
                    model = SimGraspNet::new(&cfg, ctx.seed, &dev);
                    discarded = true;
                }
            }
        }
        let train_opts = ExampleOptions {
            augment: p.augment,
            soft_approach: p.soft_approach,
            crop_margin: (p.crop_margin > 0.0).then_some(p.crop_margin as f32),
            balance_affordance: p.balance_affordance,
            ..Default::default()
        };
        let val_opts = ExampleOptions {
            augment: false,
            centre_pairs: true,
            ..train_opts.clone()
        };
        let batch = p.batch_size as usize;
        // Progress counts the train scenes read, over all epochs.
        let per_epoch = plan.train.len() as u64;
        ctx.progress
            .items(per_epoch * (p.epochs - first_epoch.min(p.epochs)) as u64);
        for epoch in first_epoch..p.epochs {
            let t0 = Instant::now();
            let mut order = plan.train.clone();
            order.shuffle(&mut ChaCha8Rng::seed_from_u64(derive_seed(
                ctx.seed,
                "train.order",
                &epoch.to_string(),
            )));
            let lr = p.lr_at(epoch);
            let mut sums = Sums::default();
            let draw = format!("train.example.{epoch}");
            let mut pending: Vec<Example> = Vec::new();
            let mut run_batch = |pending: &mut Vec<Example>, model: SimGraspNet| -> SimGraspNet {
                let take: Vec<Example> = pending.drain(..pending.len().min(batch)).collect();
                let refs: Vec<&Example> = take.iter().collect();
                let b = make_batch(&cfg, &refs, &dev);
                let (m, v) = step(model, &mut optim, &cfg, &b, &w, lr);
                sums.add(v, take.len());
                ctx.progress.message(&format!(
                    "epoch {}/{}  loss {:.3}  {:.1} examples/s",
                    epoch + 1,
                    p.epochs,
                    sums.mean()[3],
                    sums.n as f64 / t0.elapsed().as_secs_f64().max(1e-9)
                ));
                m
            };
            // A second thread reads and builds the next scenes' examples (at most PREFETCH
            // scenes ahead) while this one trains: memory holds a few scenes, never the split.
            model = std::thread::scope(|sc| -> Result<SimGraspNet, StageError> {
                let (tx, rx) = std::sync::mpsc::sync_channel(PREFETCH);
                let (order, draw, opts, cfg) = (&order, &draw, &train_opts, &cfg);
                sc.spawn(move || {
                    for scene in order {
                        // A panic here becomes this scene's error, message kept, instead
                        // of a silently short epoch.
                        let r = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
                            Self::scene_examples(p, cfg, ctx, scene, opts, draw)
                        }))
                        .unwrap_or_else(|e| {
                            Err(StageError::new(format!(
                                "building the examples of scene {scene} panicked: {}",
                                graspforge_pipeline::panic_message(e.as_ref())
                            )))
                        });
                        let failed = r.is_err();
                        if tx.send(r).is_err() || failed {
                            break;
                        }
                    }
                });
                let mut model = model;
                for examples in rx {
                    pending.extend(examples?);
                    ctx.progress.done(1);
                    while pending.len() >= batch {
                        model = run_batch(&mut pending, model);
                    }
                }
                while !pending.is_empty() {
                    model = run_batch(&mut pending, model);
                }
                Ok(model)
            })?;
            let row = |split: &str, sums: &Sums, secs: f64, spearman: Option<f64>| MetricRow {
                epoch,
                split: split.to_string(),
                examples: sums.n,
                losses: sums.mean(),
                lr,
                wall_seconds: secs,
                centre_spearman: spearman,
            };
            rows.push(row("train", &sums, t0.elapsed().as_secs_f64(), None));
            if !plan.val.is_empty() {
                ctx.progress
                    .message(&format!("epoch {}/{}  validating", epoch + 1, p.epochs));
                let t0 = Instant::now();
                let frozen = model.valid();
                let plain = dev.clone().without_autodiff();
                let mut sums = Sums::default();
                // The centre metric ranks centres within each cloud (as a grasp policy
                // ranks them) and averages over clouds; pooling clouds would mix their
                // offsets into the ranking.
                let mut per_cloud: Vec<f64> = Vec::new();
                for scene in &plan.val {
                    let ex = Self::scene_examples(p, &cfg, ctx, scene, &val_opts, "train.val")?;
                    for chunk in ex.chunks(batch) {
                        let refs: Vec<&Example> = chunk.iter().collect();
                        let b = make_batch(&cfg, &refs, &plain);
                        let (v, a) = evaluate_with_affordance(&frozen, &cfg, &b, &w);
                        sums.add(v, chunk.len());
                        for (j, e) in chunk.iter().enumerate() {
                            let predicted: Vec<f64> = e
                                .centre_points
                                .iter()
                                .map(|&i| a[j * cfg.points + i as usize] as f64)
                                .collect();
                            let truth: Vec<f64> = e.centre_gcs.iter().map(|&g| g as f64).collect();
                            per_cloud.extend(spearman(&predicted, &truth));
                        }
                    }
                }
                let rho = (!per_cloud.is_empty())
                    .then(|| per_cloud.iter().sum::<f64>() / per_cloud.len() as f64);
                rows.push(row("val", &sums, t0.elapsed().as_secs_f64(), rho));
            }
            let c = Checkpoint::capture(epoch + 1, &rows, &model, &optim)
                .map_err(StageError::caused_by)?;
            ctx.scratch.save(CHECKPOINT, &c.to_bytes())?;
        }
        let mut out = ShardOutput::default();
        let last = |split: &str| rows.iter().rev().find(|r| r.split == split);
        if let Some(r) = last("train") {
            out.metrics.insert("final.train.total".into(), r.losses[3]);
        }
        if let Some(r) = last("val") {
            out.metrics.insert("final.val.total".into(), r.losses[3]);
            if let Some(rho) = r.centre_spearman {
                out.metrics.insert("final.val.centre_spearman".into(), rho);
            }
        }
        out.metrics.insert("epochs".into(), p.epochs as f64);
        // Wall time per pass, resumed epochs' included (their checkpoint kept it): provenance,
        // not a table, so the same recipe writes the same bytes however fast it ran.
        for r in &rows {
            out.timings
                .insert(schema::epoch_seconds_key(r.epoch, &r.split), r.wall_seconds);
        }
        out.metrics
            .insert("resumed_at_epoch".into(), first_epoch as f64);
        if discarded {
            out.metrics.insert("checkpoint_discarded".into(), 1.0);
        }
        let err = StageError::caused_by;
        let f = |k: usize| {
            Arc::new(Float64Array::from_iter_values(
                rows.iter().map(|r| r.losses[k]),
            ))
        };
        let metrics = BatchBuilder::new(&schema::training_metrics())
            .array(
                "epoch",
                Arc::new(UInt32Array::from_iter_values(rows.iter().map(|r| r.epoch))),
            )
            .map_err(err)?
            .array(
                "split",
                Arc::new(StringArray::from_iter_values(
                    rows.iter().map(|r| r.split.as_str()),
                )),
            )
            .map_err(err)?
            .array(
                "examples",
                Arc::new(UInt32Array::from_iter_values(
                    rows.iter().map(|r| r.examples),
                )),
            )
            .map_err(err)?
            .array("affordance", f(0))
            .map_err(err)?
            .array("approach", f(1))
            .map_err(err)?
            .array("grasp", f(2))
            .map_err(err)?
            .array("total", f(3))
            .map_err(err)?
            .array(
                "lr",
                Arc::new(Float64Array::from_iter_values(rows.iter().map(|r| r.lr))),
            )
            .map_err(err)?
            .array(
                "centre_spearman",
                Arc::new(Float64Array::from_iter(
                    rows.iter().map(|r| r.centre_spearman),
                )),
            )
            .map_err(err)?
            .finish()
            .map_err(err)?;
        let weights = model.weights();
        let shapes: Vec<Vec<u32>> = weights
            .iter()
            .map(|w| w.1.iter().map(|&d| d as u32).collect())
            .collect();
        let wb: RecordBatch = BatchBuilder::new(&schema::model_weights())
            .array(
                "name",
                Arc::new(StringArray::from_iter_values(
                    weights.iter().map(|w| w.0.as_str()),
                )),
            )
            .map_err(err)?
            .array(
                "shape",
                lists::<UInt32Type>(shapes.iter().map(Vec::as_slice)),
            )
            .map_err(err)?
            .array(
                "values",
                lists::<Float32Type>(weights.iter().map(|w| w.2.as_slice())),
            )
            .map_err(err)?
            .finish()
            .map_err(err)?;
        let config = serde_json::json!({
            "net": cfg,
            "loss": w,
            "examples": train_opts,
            "inputs": cfg.input_shapes(),
        });
        let cb = BatchBuilder::new(&schema::model_config())
            .array(
                "preset",
                Arc::new(StringArray::from(vec![
                    serde_json::to_value(p.preset)
                        .ok()
                        .and_then(|v| v.as_str().map(str::to_string))
                        .unwrap_or_default(),
                ])),
            )
            .map_err(err)?
            .array(
                "config",
                Arc::new(StringArray::from(vec![config.to_string()])),
            )
            .map_err(err)?
            .finish()
            .map_err(err)?;
        out.tables
            .insert(schema::TRAINING_METRICS.into(), vec![metrics]);
        out.tables.insert(schema::MODEL_WEIGHTS.into(), vec![wb]);
        out.tables.insert(schema::MODEL_CONFIG.into(), vec![cb]);
        Ok(out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn max_train_scenes_at_its_default_leaves_the_key_parameters_as_they_were() {
        let p = TrainParams::default();
        let v = Train.key_params(&p);
        assert!(v.get("max_train_scenes").is_none(), "{v}");
        assert!(v.get("epochs").is_some());
        let q = TrainParams {
            max_train_scenes: 12,
            ..Default::default()
        };
        assert_eq!(Train.key_params(&q)["max_train_scenes"], 12);
    }

    #[test]
    fn the_learning_rate_steps_down_at_each_milestone() {
        let p = TrainParams {
            lr: 1e-3,
            lr_milestones: vec![4, 2],
            lr_decay: 0.1,
            ..Default::default()
        };
        let got: Vec<f64> = (0..6).map(|e| p.lr_at(e)).collect();
        let want = [1e-3, 1e-3, 1e-4, 1e-4, 1e-5, 1e-5];
        for (g, w) in got.iter().zip(want) {
            assert!((g - w).abs() < 1e-15, "{got:?}");
        }
        assert_eq!(
            TrainParams::default().lr_at(100),
            1e-3,
            "constant by default"
        );
    }
}
