//! Stage `evaluate`: one shard per test scene (AP over its clouds) and one per clutter-removal
//! scene (dropped fresh from the novel objects). Every shard loads the committed model, and
//! runs each method on the same clouds with the same gripper and the same `tug` trial as the
//! labels (`simulate`'s parameters, `collision`'s gripper, `candidates`' depth grid).

use graspforge_datasets::gripper::Gripper;
use graspforge_pipeline::params::Finite;
use graspforge_pipeline::{
    ParamProblem, PlanContext, ShardContext, ShardOutput, ShardPlan, Stage, StageError, StageInfo,
    derive_seed,
};
use graspforge_schemas::{evaluations as schema, train as tschema};
use graspforge_stages::candidates::CandidatesParams;
use graspforge_stages::clouds::CloudsParams;
use graspforge_stages::common::inputs::GripperPlan;
use graspforge_stages::common::split_rule::SplitsPlan;
use graspforge_stages::names;
use graspforge_stages::scenes::{ScenePlan, ScenesParams};
use graspforge_stages::simulate::SimulateParams;
use graspforge_stages::trial::GripperModel;
use graspforge_train::stage::CloudChoice;
use rand::SeedableRng;
use rand::seq::SliceRandom;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::baselines::{Baseline, BaselineOptions};
use crate::cloud::PointCloud;
use crate::grasp::{Grasp, GripperBoxes};
use crate::infer::{Crop, InferOptions, Policy, refine};

pub const NAME: &str = names::EVALUATE;

graspforge_pipeline::params! {
    pub struct EvaluateParams {
        /// Which clouds of a test scene are evaluated: `sv`, `mv` or `both`.
        pub clouds: CloudChoice = CloudChoice::Both, unit "choice";
        /// At most this many single views per test scene, the first by cloud id (0 = all).
        pub max_sv_views: u32 = 0, unit "count";
        /// Seeds are drawn by FPS over this fraction of the sampled points with the highest
        /// predicted affordance.
        pub seed_fraction: f64 = 0.5, unit "1", range 0.0..=1.0;
        /// Approach classes decoded per seed (its best ones).
        pub approaches_per_seed: u32 = 1, unit "count", range 1..;
        /// Angle × depth cells decoded per seed and class, the best ones (the paper: 1; up to
        /// all 84, to let the refinement fall back on a seed's collision-free cells).
        pub cells_per_seed: u32 = 1, unit "count", range 1..;
        /// The model's grasps scoring below this are dropped (the paper: 0.2).
        pub min_score: f64 = 0.2, unit "1", range 0.0..=1.0;
        /// NMS: two grasps closer than this (gripper origins) ...
        pub nms_translation: f64 = 0.02, unit "m", range 0.0..;
        /// ... and closer than this in rotation (a half turn about the approach is the same
        /// grasp) are duplicates; the lower-scoring one is dropped.
        pub nms_rotation_deg: f64 = 30.0, unit "deg", range 0.0..=180.0;
        /// A grasp with more than this many cloud points inside a finger or the base collides
        /// (the released policy: 0).
        pub collision_tolerance: u32 = 0, unit "count";
        /// AP executes the top 10% of each cloud's kept grasps (at least one), at most this
        /// many (0 = no cap). A cap below 10% of a cloud's kept grasps makes its Top-5% and
        /// Top-10% precision over the capped count.
        pub max_executed: u32 = 0, unit "count";
        /// Points sampled per cloud by each baseline.
        pub baseline_samples: u32 = 60, unit "count", range 1..;
        /// GPD-like baseline: friction cone half angle of its antipodal test.
        pub gpd_friction_deg: f64 = 30.0, unit "deg", range 0.0..=90.0;
        /// Clutter removal: scenes dropped fresh from the novel objects (0 = none).
        pub clutter_scenes: u32 = 20, unit "count";
        /// Clutter removal: objects per scene.
        pub clutter_objects: u32 = 5, unit "count", range 1..;
        /// Clutter removal: the fixed camera, looking at the table's centre (the clouds
        /// stage's intrinsics).
        pub clutter_camera: [f64; 3] = [1.0, 0.0, 1.2], unit "m";
        /// Clutter removal: a scene ends after this many consecutive failures ...
        pub clutter_failures: u32 = 2, unit "count", range 1..;
        /// ... or after this many rounds (0 = twice its objects).
        pub clutter_max_rounds: u32 = 0, unit "count";
        /// Clutter removal: after an object is removed the rest settle this long.
        pub clutter_settle: f64 = 1.0, unit "s", range 0.0..;
    }
}

/// Which policy grasps.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Method {
    Model,
    Gpd,
    Random,
}

impl Method {
    pub const ALL: [Method; 3] = [Method::Model, Method::Gpd, Method::Random];
    pub fn name(self) -> &'static str {
        match self {
            Method::Model => schema::METHODS[0],
            Method::Gpd => schema::METHODS[1],
            Method::Random => schema::METHODS[2],
        }
    }
}

/// What a shard evaluates.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ShardKind {
    /// A test scene's clouds; `tag` is `similar` or `novel`.
    Ap { scene: String, tag: String },
    /// A fresh scene of these objects (instance k + 1 is objects[k]).
    Clutter {
        index: u32,
        objects: Vec<String>,
        tag: String,
    },
}

/// The upstream facts every shard acts with: the gripper `collision` checked with,
/// `simulate`'s physics, `scenes`' drop and table, `clouds`' camera intrinsics and
/// `candidates`' depth grid.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Upstream {
    pub gripper: String,
    pub simulate: SimulateParams,
    pub scenes: ScenesParams,
    pub clouds: CloudsParams,
    pub depth_min: f64,
    pub depth_step: f64,
}

/// What `plan` hands every shard.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EvalPlan {
    pub kind: ShardKind,
    pub upstream: Upstream,
}

pub struct Evaluate;

/// Everything a shard grasps and executes with.
pub struct Setup {
    pub policy: Policy,
    pub model_gripper: GripperModel,
    pub baseline: BaselineOptions,
    pub up: Upstream,
    pub params: EvaluateParams,
}

impl Setup {
    fn new(p: &EvaluateParams, up: Upstream, ctx: &ShardContext) -> Result<Self, StageError> {
        let read = |t: &str| ctx.inputs.read(names::TRAIN, "model", t);
        let model = graspforge_train::load_trained(
            &read(tschema::MODEL_CONFIG)?,
            &read(tschema::MODEL_WEIGHTS)?,
            &burn::prelude::Device::flex(),
        )
        .map_err(StageError::caused_by)?;
        let g = Gripper::load(&up.gripper).map_err(StageError::caused_by)?;
        let boxes = GripperBoxes::from_gripper(&g).map_err(StageError::caused_by)?;
        let opts = InferOptions {
            crop: match model.examples.crop_margin {
                Some(margin) => Crop::AboveTable {
                    table_z: 0.0,
                    margin,
                },
                None => Crop::None,
            },
            seed_fraction: p.seed_fraction as f32,
            approaches_per_seed: p.approaches_per_seed as usize,
            cells_per_seed: p.cells_per_seed as usize,
            collision_tolerance: p.collision_tolerance as usize,
            nms_translation: p.nms_translation as f32,
            nms_rotation_deg: p.nms_rotation_deg as f32,
            min_score: p.min_score as f32,
            depth_min: up.depth_min as f32,
            depth_step: up.depth_step as f32,
        };
        Ok(Setup {
            policy: Policy { model, boxes, opts },
            model_gripper: GripperModel::from_gripper(&g).map_err(StageError::new)?,
            baseline: BaselineOptions {
                samples: p.baseline_samples as usize,
                friction_deg: p.gpd_friction_deg as f32,
                ..Default::default()
            },
            up,
            params: p.clone(),
        })
    }

    /// `method`'s kept grasps of `cloud`, best first; `seed` draws its randomness.
    pub fn grasps(&self, method: Method, cloud: &PointCloud, seed: u64) -> Vec<Grasp> {
        let pol = &self.policy;
        let b = Baseline {
            boxes: &pol.boxes,
            opts: &pol.opts,
            o: &self.baseline,
            angles: pol.model.cfg.angles,
            depths: pol.model.cfg.depths,
        };
        // The baselines' hand scores and random scores have no 0.2 floor: GPD keeps any
        // scored hypothesis, random all.
        let (all, floor) = match method {
            Method::Model => return pol.grasps(cloud, None, seed),
            Method::Gpd => (b.gpd(cloud, seed), f32::MIN_POSITIVE),
            Method::Random => (b.random(cloud, seed), 0.0),
        };
        refine(&pol.boxes, cloud, all, &pol.opts, floor)
    }

    /// The seed of `method` on item `item` of this shard.
    pub fn seed(ctx: &ShardContext, method: Method, item: &str) -> u64 {
        derive_seed(ctx.seed, method.name(), item)
    }
}

impl Finite for Method {}

impl Stage for Evaluate {
    type Params = EvaluateParams;

    const INFO: StageInfo = StageInfo {
        name: NAME,
        version: 1,
        description: "Grasps of the trained model, a GPD-like and a random baseline, executed by the labels' tug trial: AP per test cloud, and clutter removal on fresh scenes of novel objects",
        inputs: &[
            names::OBJECTS,
            names::SCENES,
            names::CLOUDS,
            names::CANDIDATES,
            names::COLLISION,
            names::SIMULATE,
            names::TRAIN,
        ],
        optional_inputs: &[names::SPLITS],
        tables: &[schema::evaluations, schema::evaluation_clouds],
        item_unit: Some("clouds"),
    };

    fn check(&self, p: &EvaluateParams) -> Result<(), ParamProblem> {
        if p.clutter_camera.iter().all(|x| *x == 0.0) {
            return ParamProblem::err(
                "clutter_camera",
                "the camera cannot sit at the table's centre",
            );
        }
        Ok(())
    }

    fn plan(&self, p: &EvaluateParams, ctx: &PlanContext) -> Result<Vec<ShardPlan>, StageError> {
        let gripper = ctx
            .upstream(names::COLLISION)?
            .first()
            .map(|s| s.data::<GripperPlan>())
            .transpose()?
            .map(|g| g.gripper)
            .ok_or_else(|| {
                StageError::new("collision has no shard: no gripper to evaluate with")
            })?;
        let cand: CandidatesParams = ctx.upstream_params(names::CANDIDATES)?;
        let up = Upstream {
            gripper,
            simulate: ctx.upstream_params(names::SIMULATE)?,
            scenes: ctx.upstream_params(names::SCENES)?,
            clouds: ctx.upstream_params(names::CLOUDS)?,
            depth_min: cand.depth_min,
            depth_step: cand.depth_step,
        };
        // The upstream parameters a shard uses enter its key through the fingerprint (the
        // gripper, the trial's physics, the drop, the camera intrinsics, the depth grid).
        let fingerprint = blake3::hash(
            serde_json::to_string(&(&up.gripper, &up.simulate, &up.scenes, &up.clouds, cand))
                .expect("parameters serialise")
                .as_bytes(),
        )
        .to_hex()
        .to_string();
        let model = (names::TRAIN.to_string(), "model".to_string());
        let mut out = Vec::new();
        for s in ctx.upstream(names::SCENES)? {
            let sp: ScenePlan = s.data()?;
            let Some([split, tag]) = sp.split else {
                continue;
            };
            if split != "test" {
                continue;
            }
            let mut reads = vec![
                model.clone(),
                (names::SCENES.to_string(), s.id.clone()),
                (names::CLOUDS.to_string(), s.id.clone()),
            ];
            reads.extend(
                s.reads
                    .iter()
                    .filter(|(st, _)| st == names::OBJECTS)
                    .cloned(),
            );
            let plan = EvalPlan {
                kind: ShardKind::Ap {
                    scene: s.id.clone(),
                    tag,
                },
                upstream: up.clone(),
            };
            let mut sh = ShardPlan::new(format!("ap-{}", s.id)).with_data(&plan);
            sh.reads = reads;
            sh.fingerprint = Some(fingerprint.clone());
            out.push(sh);
        }
        // Clutter removal draws from the novel objects (all objects without a `splits` stage,
        // when the model has seen every object anyway).
        let (pool, tag): (Vec<String>, &str) = match ctx.upstream.get(names::SPLITS) {
            Some(s) => match s.first() {
                Some(sh) => (sh.data::<SplitsPlan>()?.rule.novel, "novel"),
                None => (Vec::new(), "novel"),
            },
            None => (
                ctx.upstream(names::OBJECTS)?
                    .iter()
                    .map(|o| o.id.clone())
                    .collect(),
                "similar",
            ),
        };
        if !pool.is_empty() {
            for k in 0..p.clutter_scenes {
                let id = format!("clutter-{k:03}");
                let mut r = ChaCha8Rng::seed_from_u64(derive_seed(ctx.recipe_seed, NAME, &id));
                let mut objects = pool.clone();
                objects.shuffle(&mut r);
                // Without replacement while the pool lasts, then with.
                while objects.len() < p.clutter_objects as usize {
                    let more = objects.clone();
                    objects.extend(more);
                }
                objects.truncate(p.clutter_objects as usize);
                let mut reads = vec![model.clone()];
                let mut ids = objects.clone();
                ids.sort();
                ids.dedup();
                reads.extend(ids.into_iter().map(|o| (names::OBJECTS.to_string(), o)));
                let plan = EvalPlan {
                    kind: ShardKind::Clutter {
                        index: k,
                        objects,
                        tag: tag.to_string(),
                    },
                    upstream: up.clone(),
                };
                let mut sh = ShardPlan::new(id).with_data(&plan);
                sh.reads = reads;
                sh.fingerprint = Some(fingerprint.clone());
                out.push(sh);
            }
        }
        Ok(out)
    }

    fn run_shard(
        &self,
        p: &EvaluateParams,
        shard: &ShardPlan,
        ctx: &ShardContext,
    ) -> Result<ShardOutput, StageError> {
        let EvalPlan { kind, upstream } = shard.data()?;
        let setup = Setup::new(p, upstream, ctx)?;
        let (grasps, clouds, rejects) = match &kind {
            ShardKind::Ap { scene, tag } => {
                let (g, c) = super::ap::run(&setup, ctx, scene, tag)?;
                (g, c, Vec::new())
            }
            ShardKind::Clutter {
                index,
                objects,
                tag,
            } => super::clutter::run(&setup, ctx, *index, objects, tag)?,
        };
        let mut out = ShardOutput {
            rejects,
            ..Default::default()
        };
        for m in Method::ALL {
            let executed = grasps.iter().filter(|g| g.key.method == m).count();
            let ok = grasps
                .iter()
                .filter(|g| g.key.method == m && g.success)
                .count();
            out.metrics
                .insert(format!("{}.executed", m.name()), executed as f64);
            out.metrics
                .insert(format!("{}.successes", m.name()), ok as f64);
        }
        out.tables.insert(
            schema::EVALUATIONS.into(),
            vec![super::rows::grasps_batch(&grasps).map_err(StageError::caused_by)?],
        );
        out.tables.insert(
            schema::EVALUATION_CLOUDS.into(),
            vec![super::rows::clouds_batch(&clouds).map_err(StageError::caused_by)?],
        );
        Ok(out)
    }
}
