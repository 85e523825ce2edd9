//! Engine tests with toy stages on the in-memory store: the DAG, upstream reads and keys, and
//! staleness that propagates downstream. No grasp code involved.

use std::sync::Arc;

use arrow_array::{Array, RecordBatch, UInt64Array};
use arrow_schema::{DataType, Field, Schema};
use graspforge_schemas::TableSchema;

use crate::engine::{Engine, RunOptions};
use crate::stage::*;
use crate::{PipelineError, Recipe, RecipeFile, StageError, Store};

fn table(name: &'static str) -> TableSchema {
    TableSchema {
        name,
        version: 1,
        doc: "test",
        schema: Arc::new(Schema::new(vec![Field::new("v", DataType::UInt64, false)])),
    }
}

fn numbers_table() -> TableSchema {
    table("numbers")
}
fn sums_table() -> TableSchema {
    table("sums")
}

/// A test stage's facts: only the name, inputs and tables differ.
const fn info(
    name: &'static str,
    inputs: &'static [&'static str],
    tables: &'static [fn() -> TableSchema],
) -> StageInfo {
    StageInfo {
        name,
        version: 1,
        description: "test",
        inputs,
        optional_inputs: &[],
        tables,
        item_unit: None,
    }
}

fn batch(t: &TableSchema, v: Vec<u64>) -> RecordBatch {
    RecordBatch::try_new(t.schema.clone(), vec![Arc::new(UInt64Array::from(v))]).unwrap()
}

crate::params! {
    struct NumParams {
        /// How many shards.
        count: u64 = 0, unit "count";
        /// Each shard's number is its index times this.
        scale: u64 = 0, unit "1";
    }
}

/// `numbers`: shard i holds [i * scale].
struct Numbers;
impl Stage for Numbers {
    type Params = NumParams;
    const INFO: StageInfo = info("numbers", &[], &[numbers_table]);
    /// `count` only decides how many shards exist, so it stays out of the key.
    fn key_params(&self, p: &NumParams) -> serde_json::Value {
        serde_json::json!({ "scale": p.scale })
    }
    fn plan(&self, p: &NumParams, _: &PlanContext) -> Result<Vec<ShardPlan>, StageError> {
        Ok((0..p.count)
            .map(|i| ShardPlan {
                id: i.to_string(),
                fingerprint: None,
                reads: vec![],
                data: serde_json::Value::Null,
            })
            .collect())
    }
    fn run_shard(
        &self,
        p: &NumParams,
        s: &ShardPlan,
        _: &ShardContext,
    ) -> Result<ShardOutput, StageError> {
        let i: u64 = s.id.parse().unwrap();
        let mut out = ShardOutput::default();
        out.tables.insert(
            "numbers".into(),
            vec![batch(&table("numbers"), vec![i * p.scale])],
        );
        if i == 3 {
            out.rejects.push(Reject {
                item: "3".into(),
                file: None,
                field: None,
                reason: "unlucky".into(),
                detail: "three".into(),
            });
        }
        Ok(out)
    }
}

crate::params! {
    struct NoParams {}
}

/// `sums`: one shard per pair of numbers shards, reading both.
struct Sums(&'static [&'static str]);
impl Stage for Sums {
    type Params = NoParams;
    const INFO: StageInfo = info("sums", &["numbers"], &[sums_table]);
    /// Which stages it reads is the test's choice.
    fn info(&self) -> StageInfo {
        info("sums", self.0, &[sums_table])
    }
    fn plan(&self, _: &NoParams, ctx: &PlanContext) -> Result<Vec<ShardPlan>, StageError> {
        let ups = &ctx.upstream["numbers"];
        Ok(ups
            .chunks(2)
            .map(|c| ShardPlan {
                id: c[0].id.clone(),
                fingerprint: None,
                reads: c
                    .iter()
                    .map(|u| ("numbers".to_string(), u.id.clone()))
                    .collect(),
                data: serde_json::Value::Null,
            })
            .collect())
    }
    fn run_shard(
        &self,
        _: &NoParams,
        s: &ShardPlan,
        ctx: &ShardContext,
    ) -> Result<ShardOutput, StageError> {
        let mut total = 0;
        for (st, id) in &s.reads {
            for b in ctx.inputs.read(st, id, "numbers")? {
                let a = b.column(0).as_any().downcast_ref::<UInt64Array>().unwrap();
                total += (0..a.len()).map(|i| a.value(i)).sum::<u64>();
            }
        }
        let mut out = ShardOutput::default();
        out.tables
            .insert("sums".into(), vec![batch(&table("sums"), vec![total])]);
        Ok(out)
    }
}

fn registry() -> Registry {
    let mut r = Registry::new();
    r.register(boxed(Numbers))
        .register(boxed(Sums(&["numbers"])));
    r
}

fn recipe(text: &str, reg: &Registry) -> crate::Result<Recipe> {
    Recipe::resolve(&RecipeFile::parse(text, "t.toml")?, reg)
}

const BOTH: &str = "seed = 1\n[stages.sums]\n[stages.numbers]\ncount = 6\nscale = 10\n";

#[test]
fn downstream_reads_upstream_and_goes_stale_with_it() {
    let reg = registry();
    let engine = Engine::new(Store::memory(), reg.clone());
    let r = recipe(BOTH, &reg).unwrap();
    // Dependency order, whatever the file order.
    assert_eq!(
        r.stages.iter().map(|s| s.name.as_str()).collect::<Vec<_>>(),
        ["numbers", "sums"]
    );
    let rep = engine.run(&r, &RunOptions::default()).unwrap();
    assert_eq!((rep.stages[0].built, rep.stages[1].built), (6, 3));
    assert_eq!(rep.stages[0].rejects_by_reason.get("unlucky"), Some(&1));
    let sums = engine.read_table(&r, "sums", "sums").unwrap();
    let v: Vec<u64> = sums
        .iter()
        .map(|b| {
            b.column(0)
                .as_any()
                .downcast_ref::<UInt64Array>()
                .unwrap()
                .value(0)
        })
        .collect();
    assert_eq!(v, [10, 50, 90]);

    // Fewer numbers: the dropped upstream shards orphan, the last sum's reads change.
    let r5 = recipe(&BOTH.replace("count = 6", "count = 5"), &reg).unwrap();
    let st = engine.status(&r5).unwrap();
    assert_eq!((st.stages[0].committed, st.stages[0].orphaned), (5, 1));
    assert_eq!((st.stages[1].committed, st.stages[1].stale), (2, 1));
    assert!(
        st.stages[1].stale_shards[0].reasons[0].contains("numbers/5 (no longer read)"),
        "{:?}",
        st.stages[1].stale_shards
    );

    // A parameter of the upstream stage: every downstream shard is stale because of it.
    let r2 = recipe(&BOTH.replace("scale = 10", "scale = 3"), &reg).unwrap();
    let st = engine.status(&r2).unwrap();
    assert_eq!(st.stages[0].stale, 6);
    assert!(st.stages[0].stale_shards[0].reasons[0].contains("numbers.scale: 10 → 3"));
    assert_eq!(st.stages[1].stale, 3);
    assert!(
        st.stages[1].stale_shards[0].reasons[0]
            .starts_with("upstream changed: numbers/0, numbers/1")
    );
    let rep = engine.run(&r2, &RunOptions::default()).unwrap();
    assert_eq!((rep.stages[0].built, rep.stages[1].built), (6, 3));

    // --until runs only the stage and what it reads.
    let only = recipe(BOTH, &reg).unwrap().until("numbers", &reg).unwrap();
    assert_eq!(only.stages.len(), 1);
    let cut = crate::recipe::Cut {
        until: "numbers".into(),
        left_out: vec!["sums".into()],
    };
    assert_eq!(only.cut.as_ref(), Some(&cut));
    // A run records the cut with its recipe, and `status` on the recorded recipe reports it.
    engine.run(&only, &RunOptions::default()).unwrap();
    let recorded = engine.recorded_recipe().unwrap().unwrap();
    assert_eq!(recorded.cut.as_ref(), Some(&cut));
    assert_eq!(
        recorded
            .with_sets(&["numbers.scale=3".into()], &reg)
            .unwrap()
            .cut,
        Some(cut.clone())
    );
    assert_eq!(engine.status(&recorded).unwrap().cut, Some(cut));
    // Tagging is idempotent across the cut: the cut recipe and a file of just its stages
    // record the same dataset, and another dataset under the name is still refused.
    engine.tag("numbers", &recorded, false).unwrap();
    let file = recipe("seed = 1\n[stages.numbers]\ncount = 6\nscale = 10\n", &reg).unwrap();
    assert_eq!(file.cut, None);
    engine.tag("numbers", &file, false).unwrap();
    let other = recipe("seed = 2\n[stages.numbers]\ncount = 6\nscale = 10\n", &reg).unwrap();
    assert!(engine.tag("numbers", &other, false).is_err());
    // Cut at its last stage, a recipe leaves nothing out, and a full run records no cut.
    let all = recipe(BOTH, &reg).unwrap().until("sums", &reg).unwrap();
    assert_eq!(all.cut, None);
    engine.run(&all, &RunOptions::default()).unwrap();
    assert_eq!(engine.recorded_recipe().unwrap().unwrap().cut, None);
}

#[test]
fn the_dag_is_validated_before_anything_runs() {
    let reg = registry();
    let e = recipe("seed = 1\n[stages.sums]\n", &reg).err().unwrap();
    assert!(
        matches!(e, PipelineError::Dag(ref m) if m.contains("sums reads numbers")),
        "{e}"
    );

    let mut cyc = Registry::new();
    struct A;
    struct B;
    macro_rules! node {
        ($t:ident, $name:literal, $input:literal) => {
            impl Stage for $t {
                type Params = NoParams;
                const INFO: StageInfo = info($name, &[$input], &[]);
                fn plan(
                    &self,
                    _: &NoParams,
                    _: &PlanContext,
                ) -> Result<Vec<ShardPlan>, StageError> {
                    unreachable!("a cyclic graph never plans")
                }
                fn run_shard(
                    &self,
                    _: &NoParams,
                    _: &ShardPlan,
                    _: &ShardContext,
                ) -> Result<ShardOutput, StageError> {
                    unreachable!()
                }
            }
        };
    }
    node!(A, "a", "b");
    node!(B, "b", "a");
    cyc.register(boxed(A)).register(boxed(B));
    let e = recipe("seed = 1\n[stages.a]\n[stages.b]\n", &cyc)
        .err()
        .unwrap();
    assert!(
        matches!(e, PipelineError::Dag(ref m) if m.contains("cycle")),
        "{e}"
    );
}

/// `numbers` whose shard 1 fails, and with `PANICS` whose shard 4 panics too (with the same
/// keys as `Numbers`, so a fixed build retries the same shards).
struct Flaky<const PANICS: bool>;
impl<const PANICS: bool> Stage for Flaky<PANICS> {
    type Params = NumParams;
    const INFO: StageInfo = info("numbers", &[], &[numbers_table]);
    fn key_params(&self, p: &NumParams) -> serde_json::Value {
        Numbers.key_params(p)
    }
    fn plan(&self, p: &NumParams, c: &PlanContext) -> Result<Vec<ShardPlan>, StageError> {
        Numbers.plan(p, c)
    }
    fn run_shard(
        &self,
        p: &NumParams,
        s: &ShardPlan,
        c: &ShardContext,
    ) -> Result<ShardOutput, StageError> {
        match s.id.as_str() {
            "1" => Err(StageError::new("disk on fire")),
            "4" if PANICS => panic!("bug in shard 4"),
            _ => Numbers.run_shard(p, s, c),
        }
    }
}

/// Workers share failures through `_failed/`: a worker started after another's shard failed
/// (a replacement) stops waiting for it at once instead of waiting out `--wait`; a shard
/// blocked by a timeout is reported too; and the owner withdraws its reports when it tries
/// again, so the retry is waited for and the run completes.
#[test]
fn workers_hear_of_failures_before_their_wait_runs_out() {
    use crate::engine::Worker;
    use std::time::{Duration, Instant};
    let store = Store::memory();
    let mut flaky = Registry::new();
    flaky
        .register(boxed(Flaky::<false>))
        .register(boxed(Sums(&["numbers"])));
    let opts = |w: &str, wait: u64| RunOptions {
        threads: 1,
        worker: Worker::parse(w).unwrap(),
        wait: Duration::from_millis(wait),
        ..RunOptions::default()
    };
    // numbers 0..6: worker 1/2 owns 1, 3, 5 (1 fails); sums over (0,1), (2,3), (4,5): worker
    // 0/2 owns the first and the last, worker 1/2 the middle one, which waits for numbers 2.
    let engine = Engine::new(store.clone(), flaky.clone());
    let rep = engine
        .run(&recipe(BOTH, &flaky).unwrap(), &opts("1/2", 300))
        .unwrap();
    assert_eq!(rep.stages[0].failed.len(), 1);
    assert_eq!((rep.stages[1].built, rep.stages[1].blocked), (0, 1));
    let reports = |store: &Store| -> Vec<String> {
        store
            .list("_failed")
            .unwrap()
            .into_iter()
            .map(|e| e.path)
            .collect()
    };
    assert_eq!(
        reports(&store).len(),
        2,
        "the failure and the timed-out block: {:?}",
        reports(&store)
    );

    let t0 = Instant::now();
    let rep = engine
        .run(&recipe(BOTH, &flaky).unwrap(), &opts("0/2", 60_000))
        .unwrap();
    assert!(
        t0.elapsed() < Duration::from_secs(30),
        "waited out --wait: {:?}",
        t0.elapsed()
    );
    assert_eq!(
        (rep.stages[1].built, rep.stages[1].blocked),
        (1, 1),
        "{:?}",
        rep.stages[1]
    );

    // The owner retries with the fault gone: it withdraws its own reports first (the other
    // worker's stays until that worker tries again), and then both finish.
    let fixed = registry();
    let engine = Engine::new(store.clone(), fixed.clone());
    let r = recipe(BOTH, &fixed).unwrap();
    let rep = engine.run(&r, &opts("1/2", 60_000)).unwrap();
    assert!(!rep.failed(), "{:?}", rep.stages);
    assert_eq!(reports(&store).len(), 1, "{:?}", reports(&store));
    let rep = engine.run(&r, &opts("0/2", 60_000)).unwrap();
    assert!(!rep.failed(), "{:?}", rep.stages);
    assert_eq!(reports(&store), Vec::<String>::new());
    let st = engine.status(&r).unwrap();
    assert!(st.stages.iter().all(|s| s.missing == 0), "{:?}", st.stages);
}

#[test]
fn a_failing_shard_fails_alone_and_blocks_only_its_readers() {
    let mut reg = Registry::new();
    reg.register(boxed(Flaky::<true>))
        .register(boxed(Sums(&["numbers"])));
    let engine = Engine::new(Store::memory(), reg.clone());
    let rep = engine
        .run(&recipe(BOTH, &reg).unwrap(), &RunOptions::default())
        .unwrap();
    assert!(rep.failed());
    assert_eq!(rep.stages[0].built, 4);
    let mut failed: Vec<(&str, &str)> = rep.stages[0]
        .failed
        .iter()
        .map(|f| (f.shard_id.as_str(), f.error.as_str()))
        .collect();
    failed.sort();
    assert_eq!(failed[0], ("1", "disk on fire"));
    assert!(failed[1].1.contains("bug in shard 4"));
    // Sums over (0,1) and (4,5) are blocked; (2,3) ran.
    assert_eq!((rep.stages[1].built, rep.stages[1].blocked), (1, 2));
}
