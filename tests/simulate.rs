//! `simulate` through the real binary: labels identical at 1 and 2 threads, `replay`
//! reproduces a stored trial, and a box wider than the gripper never reaches simulation.

mod common;
use arrow_array::Array;
use arrow_array::cast::AsArray;
use arrow_array::types::{UInt8Type, UInt32Type};
use common::*;

const CHAIN: &str = "seed = 5\n[stages.objects]\nbuiltin_count = 8\n\
    [stages.scenes]\ncount = 2\nmin_objects = 4\nmax_objects = 5\n\
    [stages.clouds]\nsv_views = 0\nresolution_scale = 0.2\n[stages.centres]\nper_object = 10\n\
    [stages.candidates]\n[stages.collision]\nobject_cap = 0\n\
    [stages.simulate]\nmax_trials_per_object = 3\n[stages.scores]\n";

fn s_metric(st: &serde_json::Value, stage: &str, metric: &str) -> f64 {
    stage_status(st, stage)["metrics"][metric]
        .as_f64()
        .unwrap_or(0.0)
}

struct Trial {
    scene: String,
    key: String,
    tug: String,
    tug_steps: u32,
    /// Null for an unstable trial.
    tug_score: Option<u8>,
    /// None where `released` was not run.
    released: Option<String>,
    released_score: Option<u8>,
}

fn trials(store: &std::path::Path) -> Vec<Trial> {
    let mut out = Vec::new();
    for b in read_batches(store, "simulate", "simulations") {
        let s = |n: &str| b.column_by_name(n).unwrap().as_string::<i32>().clone();
        let u32s = |n: &str| {
            b.column_by_name(n)
                .unwrap()
                .as_primitive::<UInt32Type>()
                .clone()
        };
        let u8s = |n: &str| {
            b.column_by_name(n)
                .unwrap()
                .as_primitive::<UInt8Type>()
                .clone()
        };
        let (scene, tug, rel) = (s("scene_id"), s("tug_outcome"), s("released_outcome"));
        let steps = u32s("tug_steps");
        let (ts, rs) = (u8s("tug_score"), u8s("released_score"));
        for i in 0..b.num_rows() {
            // Every trial has an outcome; the score is unknown exactly when it was unstable.
            assert!(!tug.is_null(i), "tug labelled");
            assert_eq!(ts.is_null(i), tug.value(i) == "unstable", "row {i}");
            let released = (!rel.is_null(i)).then(|| rel.value(i).to_string());
            assert_eq!(
                rs.is_null(i),
                released.as_deref().is_none_or(|o| o == "unstable"),
                "row {i}"
            );
            out.push(Trial {
                scene: scene.value(i).to_string(),
                key: key_of(&b, i),
                tug: tug.value(i).to_string(),
                tug_steps: steps.value(i),
                tug_score: (!ts.is_null(i)).then(|| ts.value(i)),
                released,
                released_score: (!rs.is_null(i)).then(|| rs.value(i)),
            });
        }
    }
    out
}

#[test]
fn labels_are_identical_at_1_and_2_threads_and_replay_reproduces_a_trial() {
    let dir = tempfile::tempdir().unwrap();
    let r = write(dir.path(), "chain.toml", CHAIN);
    // `b` also runs without the speed probe: the probe must not reach the labels either.
    for (store, threads, probe) in [("a", "1", "true"), ("b", "2", "false")] {
        let o = gf(
            dir.path(),
            &[
                "run",
                r.to_str().unwrap(),
                "--store",
                store,
                "--threads",
                threads,
                "--set",
                &format!("simulate.speed_probe={probe}"),
                "--quiet",
            ],
        );
        assert_eq!(code(&o), 0, "{}", text(&o));
    }
    let (a, b) = (dir.path().join("a"), dir.path().join("b"));
    let sim = |s: &std::path::Path| {
        stage_files(s)
            .into_iter()
            .filter(|(p, _)| p.starts_with("stages/simulate/"))
            .collect::<Vec<_>>()
    };
    assert!(!sim(&a).is_empty());
    assert_eq!(
        sim(&a),
        sim(&b),
        "simulate's bytes differ between 1 and 2 threads"
    );
    the_speed_probe_reaches_only_the_provenance(dir.path(), &r);

    let t = trials(&a);
    assert!(t.len() >= 10, "only {} trials", t.len());
    let successes = t.iter().filter(|t| t.tug_score == Some(1)).count();
    assert!(
        successes > 0 && successes < t.len(),
        "{successes} of {}",
        t.len()
    );
    assert!(
        t.iter()
            .all(|t| (t.tug == "success") == (t.tug_score == Some(1)))
    );
    assert!(t.iter().all(|t| t.released.is_some()));
    assert!(t.iter().any(|t| t.released_score == Some(1)));
    // `status` counts every trial.
    let st = json(&gf(dir.path(), &["status", "--store", "a", "--json"]));
    assert_eq!(s_metric(&st, "simulate", "trials") as usize, t.len());

    // The scores add up: per scene, the centres' `successes` sum to its tug successes, and
    // each centre's GCS is exactly its successes where every candidate was decided, and an
    // estimate at least that large where some passed but were not simulated; every candidate
    // has an IGS row, null exactly for those that passed but were not simulated.
    let mut successes: std::collections::BTreeMap<String, f64> = Default::default();
    for t in &t {
        *successes.entry(t.scene.clone()).or_default() += t.tug_score.unwrap_or(0) as f64;
    }
    let mut counted: std::collections::BTreeMap<String, f64> = Default::default();
    let (mut exact, mut estimated) = (0, 0);
    for b in read_batches(&a, "scores", "centre_scores") {
        let scene = b
            .column_by_name("scene_id")
            .unwrap()
            .as_string::<i32>()
            .clone();
        let u = |n: &str| {
            b.column_by_name(n)
                .unwrap()
                .as_primitive::<UInt32Type>()
                .clone()
        };
        let (ok, passed, simulated) = (u("successes"), u("passed"), u("simulated"));
        let g = b
            .column_by_name("gcs")
            .unwrap()
            .as_primitive::<arrow_array::types::Float64Type>()
            .clone();
        for i in 0..b.num_rows() {
            *counted.entry(scene.value(i).to_string()).or_default() += ok.value(i) as f64;
            if passed.value(i) == simulated.value(i) {
                assert_eq!(
                    g.value(i),
                    ok.value(i) as f64,
                    "centre {i}: every candidate decided"
                );
                exact += 1;
            } else if !g.is_null(i) {
                assert!(g.value(i) >= ok.value(i) as f64);
                estimated += 1;
            }
        }
    }
    assert_eq!(counted, successes);
    assert!(
        exact > 0 && estimated > 0,
        "{exact} exact, {estimated} estimated"
    );
    let stage_rows = |st: &str, table: &str| -> usize {
        read_batches(&a, st, table)
            .iter()
            .map(|b| b.num_rows())
            .sum()
    };
    assert_eq!(
        stage_rows("scores", "grasp_scores"),
        stage_rows("candidates", "candidates")
    );
    let passed = s_metric(&st, "collision", "candidates.pass");
    let nulls: usize = read_batches(&a, "scores", "grasp_scores")
        .iter()
        .map(|b| b.column_by_name("igs").unwrap().null_count())
        .sum();
    let decided = t.iter().filter(|t| t.tug_score.is_some()).count();
    assert_eq!(nulls, passed as usize - decided);

    // The audit's statistics add up to the same trials.
    let au = json(&gf(dir.path(), &["audit", "--store", "a", "--json"]));
    assert_eq!(au["trials"].as_u64().unwrap() as usize, decided);
    let total: f64 = successes.values().sum();
    assert_eq!(au["successes"].as_u64().unwrap() as f64, total);
    for group in ["per_object", "per_level", "per_scene"] {
        let sum: u64 = au[group]
            .as_array()
            .unwrap()
            .iter()
            .map(|r| r["trials"].as_u64().unwrap())
            .sum();
        assert_eq!(sum as usize, decided, "{group}");
    }
    let tug: u64 = au["outcomes"]["tug"]
        .as_object()
        .unwrap()
        .values()
        .map(|v| v.as_u64().unwrap())
        .sum();
    assert_eq!(tug as usize, t.len());
    assert!(
        au["classes_with_success"].as_u64().unwrap() <= au["classes_simulated"].as_u64().unwrap()
    );
    let o = gf(dir.path(), &["audit", "--store", "a"]);
    assert!(
        text(&o).contains("success per difficulty level"),
        "{}",
        text(&o)
    );

    // Label robustness: every stored trial (fewer than the 200 sampled by default) re-run from
    // a perturbed pose, counted per object; seeded, so a second audit gives the same counts.
    let rob = au["robustness"].as_array().unwrap();
    let sampled: u64 = rob.iter().map(|r| r["sampled"].as_u64().unwrap()).sum();
    assert_eq!(sampled as usize, t.len().min(200));
    assert!(rob.iter().all(|r| {
        let n = |k: &str| r[k].as_u64().unwrap();
        n("flipped") + n("unknown") <= n("sampled")
    }));
    let again = json(&gf(
        dir.path(),
        &["audit", "--store", "a", "--json", "--flip-threshold=-1"],
    ));
    assert_eq!(&again["robustness"], &au["robustness"]);
    // Every object with 3 or more decided samples (both re-runs decided) is above a threshold
    // of -1, so each is flagged.
    let flagged = again["anomalies"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|a| a.as_str().unwrap().contains("labels flip"))
        .count();
    let eligible = rob
        .iter()
        .filter(|r| r["sampled"].as_u64().unwrap() - r["unknown"].as_u64().unwrap() >= 3)
        .count();
    assert!(eligible > 0);
    assert_eq!(flagged, eligible, "{again}");

    // Replaying a stored success gives the same outcome in the same number of steps.
    let one = t.iter().find(|t| t.tug_score == Some(1)).unwrap();
    let o = gf(
        dir.path(),
        &[
            "replay", &one.scene, &one.key, "--store", "a", "--out", "frames", "--width", "48",
            "--height", "36", "--every", "40",
        ],
    );
    assert_eq!(code(&o), 0, "{}", text(&o));
    assert!(
        text(&o).contains(&format!("success after {} steps", one.tug_steps)),
        "{}",
        text(&o)
    );
    let frames = std::fs::read_dir(dir.path().join("frames"))
        .unwrap()
        .count();
    assert!(frames >= 3, "{frames} files");
    let strip = std::fs::read(dir.path().join("frames/filmstrip.png")).unwrap();
    assert_eq!(&strip[1..4], b"PNG");
    // A candidate that was never simulated is refused with a reason.
    let o = gf(
        dir.path(),
        &[
            "replay",
            &one.scene,
            "999:0:0:0:0",
            "--store",
            "a",
            "--out",
            "x",
        ],
    );
    assert_ne!(code(&o), 0);
    assert!(text(&o).contains("did not pass collision"), "{}", text(&o));
    // Last: it commits to `a` under a changed recipe.
    a_stale_stage_is_timed_and_named_as_stale(dir.path());
}

/// A trial the integrator lost (a body past `explode_speed`) is `unstable`, and unknown: its
/// score is null, not a failure, and `scores` leaves its IGS null and estimates its centre's
/// sums from the decided trials, as for a candidate that was never simulated.
#[test]
fn an_unstable_trial_is_unknown_not_a_failure() {
    let dir = tempfile::tempdir().unwrap();
    // Slow enough that some trials trip it (5 of these 20: a finger or a lifted body past
    // 0.5 m/s), fast enough that most are decided.
    let body = CHAIN.replace(
        "max_trials_per_object = 3\n",
        "max_trials_per_object = 3\nexplode_speed = 0.5\n",
    );
    assert_ne!(body, CHAIN);
    run_chain(dir.path(), &body);
    let s = dir.path().join("s");
    // `trials` checks that a score is null exactly where the trial was unstable.
    let t = trials(&s);
    let unstable = t.iter().filter(|t| t.tug == "unstable").count();
    let decided = t.len() - unstable;
    assert!(
        unstable > 0 && decided > 0,
        "{unstable} unstable of {}",
        t.len()
    );
    let st = json(&gf(dir.path(), &["status", "--store", "s", "--json"]));
    let passed = s_metric(&st, "collision", "candidates.pass") as usize;
    let (mut igs_null, mut igs_zero, mut simulated) = (0, 0, 0u64);
    for b in read_batches(&s, "scores", "grasp_scores") {
        let igs = b.column_by_name("igs").unwrap().as_primitive::<UInt8Type>();
        igs_null += igs.null_count();
        igs_zero += (0..igs.len())
            .filter(|&i| igs.is_valid(i) && igs.value(i) == 0)
            .count();
    }
    for b in read_batches(&s, "scores", "centre_scores") {
        let u = b
            .column_by_name("simulated")
            .unwrap()
            .as_primitive::<UInt32Type>();
        simulated += (0..u.len()).map(|i| u.value(i) as u64).sum::<u64>();
    }
    // Unknown: every passing candidate without a decided trial, the unstable ones included.
    assert_eq!(igs_null, passed - decided);
    // Not failures: the zeros are the candidates that failed collision and the decided
    // failures, none of the unstable ones.
    let failed_trials = t.iter().filter(|t| t.tug_score == Some(0)).count();
    let candidates: usize = read_batches(&s, "candidates", "candidates")
        .iter()
        .map(|b| b.num_rows())
        .sum();
    assert_eq!(igs_zero, candidates - passed + failed_trials);
    assert_eq!(simulated as usize, decided);
    // The audit's label robustness re-runs every trial from its own pose and a moved one: a
    // pair with an unstable re-run is unknown, never a flip. The re-run from the stored pose
    // repeats the stored trial, so every unstable one is unknown.
    let au = json(&gf(dir.path(), &["audit", "--store", "s", "--json"]));
    let rob = au["robustness"].as_array().unwrap();
    let sum = |k: &str| rob.iter().map(|r| r[k].as_u64().unwrap()).sum::<u64>();
    let (sampled, flipped, unknown) = (sum("sampled"), sum("flipped"), sum("unknown"));
    assert_eq!(sampled as usize, t.len());
    assert!(
        unknown as usize >= unstable,
        "{unknown} unknown, {unstable} unstable"
    );
    assert!(flipped + unknown <= sampled);
    // The text report says so, over the decided pairs.
    let o = text(&gf(dir.path(), &["audit", "--store", "s"]));
    let want = format!(
        "label robustness: {flipped} of {} sampled trials change label",
        sampled - unknown
    );
    assert!(o.contains(&want), "{want:?} not in {o}");
    let want = format!("; {unknown} more unknown (a re-run was unstable)");
    assert!(o.contains(&want), "{want:?} not in {o}");
}

/// Every `simulate` commit entry of `store`, as JSON.
fn simulate_entries(store: &std::path::Path) -> Vec<serde_json::Value> {
    log_entries(store)
        .into_iter()
        .filter(|v| v["stage"] == "simulate")
        .collect()
}

/// Store `a` of `recipe` timed the speed probe and `b` did not, with the same simulate bytes
/// (checked before): `a`'s commits carry the probe's figure and `b`'s none, the probe is not
/// part of the key (`b` is not stale under the default, which times it), and `timing-report`
/// reads the run's speed from `a` alone and scales the projection by the ratio of probes.
fn the_speed_probe_reaches_only_the_provenance(dir: &std::path::Path, recipe: &std::path::Path) {
    const KEY: &str = "probe_ms_per_trial";
    let probe = |e: &serde_json::Value| e["provenance"]["timings"][KEY].as_f64();
    let with: Vec<_> = simulate_entries(&dir.join("a"))
        .into_iter()
        .filter(|e| e["metrics"]["trials"].as_f64() > Some(0.0))
        .collect();
    assert!(!with.is_empty());
    for e in &with {
        let ms = probe(e).unwrap_or_else(|| panic!("no probe in {e}"));
        assert!(ms > 0.0 && ms < 60_000.0, "{ms} ms a probe trial");
    }
    assert!(
        simulate_entries(&dir.join("b"))
            .iter()
            .all(|e| probe(e).is_none())
    );
    let st = json(&gf(
        dir,
        &["status", recipe.to_str().unwrap(), "--store", "b", "--json"],
    ));
    let sim = stage_status(&st, "simulate");
    assert_eq!(sim["stale"], 0, "{sim}");
    assert_eq!(sim["committed"], sim["planned"], "{sim}");

    let report = |store: &str, extra: &[&str]| {
        let mut args = vec!["timing-report", "--store", store, "--json"];
        args.extend_from_slice(extra);
        let o = gf(dir, &args);
        assert_eq!(code(&o), 0, "{}", text(&o));
        json(&o)
    };
    assert!(report("b", &[])["speed"].is_null());
    let plain = report("a", &[]);
    let speed = &plain["speed"];
    let ms = speed["ms_per_trial"].as_f64().unwrap();
    assert_eq!(speed["shards"].as_u64().unwrap() as usize, with.len());
    assert_eq!(
        speed["of_shards"].as_u64().unwrap() as usize,
        plain["scenes"].as_array().unwrap().len()
    );
    assert!(speed["min_ms"].as_f64().unwrap() <= ms && ms <= speed["max_ms"].as_f64().unwrap());
    // At twice the run's probe, every figure of the projection doubles; a goal of twice the
    // projection's hours is met up to twice the run's probe.
    let hours = plain["projection"]["hours"].as_f64().unwrap();
    let slow = report(
        "a",
        &[
            &format!("--probe-ms={}", 2.0 * ms),
            &format!("--goal-hours={}", 2.0 * hours),
        ],
    );
    let close = |x: f64, y: f64| (x - y).abs() <= 1e-9 * y.abs().max(1.0);
    for f in ["hours", "hours_lo", "hours_hi"] {
        let at = slow["at_speed"][f].as_f64().unwrap();
        assert!(
            close(at, 2.0 * plain["projection"][f].as_f64().unwrap()),
            "{f}: {slow}"
        );
    }
    assert!(
        close(slow["goal"]["probe_ms_max"].as_f64().unwrap(), 2.0 * ms),
        "{slow}"
    );
    assert!(slow["goal"]["probe_ms_max_range"].as_f64().unwrap() <= 2.0 * ms);
    let o = gf(dir, &["timing-report", "--store", "a", "--probe-ms=0"]);
    assert_ne!(code(&o), 0);
    assert!(
        text(&o).contains("--probe-ms must be a positive number"),
        "{}",
        text(&o)
    );
}

/// After a change that makes `simulate` stale (here a parameter; a code version bump reads
/// the same), `timing-report` still times it, from its stale shards, and says so: the
/// projection keeps the stage's time instead of dropping it, and a stage never run is named
/// as left out.
fn a_stale_stage_is_timed_and_named_as_stale(dir: &std::path::Path) {
    let report = |recipe: Option<&str>| {
        let mut args = vec!["timing-report", "--store", "a"];
        if let Some(r) = recipe {
            args.extend(["--recipe", r]);
        }
        let o = gf(dir, &args);
        assert_eq!(code(&o), 0, "{}", text(&o));
        let mut json_args = args.clone();
        json_args.push("--json");
        (text(&o), json(&gf(dir, &json_args)))
    };
    // Scene 0000 alone run under `recipe` (up to `until`), into `a`.
    let rerun_first_scene = |recipe: &str, until: &str| {
        let o = gf(
            dir,
            &[
                "run",
                recipe,
                "--store",
                "a",
                "--set",
                "scenes.count=1",
                "--until",
                until,
                "--quiet",
            ],
        );
        assert_eq!(code(&o), 0, "{}", text(&o));
    };
    let (_, plain) = report(None);
    // `timing-report`'s entry for stage `s` (a `status` report's shape).
    let stage = |r: &serde_json::Value, s: &str| stage_status(r, s).clone();
    for t in plain["stages"].as_array().unwrap() {
        assert_eq!(t["stale"], 0, "{t}");
    }
    assert_eq!(plain["unmeasured"], serde_json::json!([]));

    let changed = CHAIN.replace("max_trials_per_object = 3", "max_trials_per_object = 2");
    assert_ne!(changed, CHAIN);
    write(dir, "changed.toml", &changed);
    let (txt, rep) = report(Some("changed.toml"));
    for s in ["simulate", "scores"] {
        let t = stage(&rep, s);
        assert!(t["stale"].as_u64().unwrap() > 0, "{t}");
        assert_eq!(t["stale"], t["shards"], "{t}");
        assert_eq!(t["shards"], t["planned"], "{t}");
        assert_eq!(t["seconds"], stage(&plain, s)["seconds"], "{t}");
    }
    assert_eq!(
        stage(&rep, "simulate")["stale_why"],
        serde_json::json!(["parameter changed: simulate.max_trials_per_object: 3 → 2"])
    );
    assert_eq!(
        stage(&rep, "scores")["stale_why"],
        serde_json::json!(["upstream changed: simulate"])
    );
    assert_eq!(stage(&rep, "collision")["stale"], 0);
    // The same shards' times, so the same projection.
    assert_eq!(rep["projection"], plain["projection"], "{txt}");
    assert!(
        txt.contains("| simulate | 2 stale |")
            && txt.contains("simulate: no shard committed under the current recipe and build")
            && txt.contains("(parameter changed: simulate.max_trials_per_object: 3 → 2)")
            && txt.contains("labelled trials/s per worker (from simulate's stale shards)"),
        "{txt}"
    );

    // Scene 0000 rebuilt under the changed recipe: simulate is timed from its one current
    // shard alone, and the stale one is counted as left out.
    rerun_first_scene("changed.toml", "scores");
    let (txt, rep) = report(Some("changed.toml"));
    let sim = stage(&rep, "simulate");
    assert_eq!(
        (
            &sim["shards"],
            &sim["stale"],
            &sim["stale_unused"],
            &sim["planned"]
        ),
        (&1.into(), &0.into(), &1.into(), &2.into()),
        "{sim}"
    );
    assert_eq!(rep["scenes"].as_array().unwrap().len(), 1, "{txt}");
    assert!(sim["per_scene"].as_bool().unwrap(), "{sim}");
    assert!(
        txt.contains("| simulate | 1 (and 1 stale, not counted) |"),
        "{txt}"
    );

    // Scene 0000 alone rebuilt under a changed scenes parameter, and nothing after it:
    // every later stage is timed from its stale shards of both scenes, and is still a
    // per-scene stage (its shard ids are the planned scenes', not only the current ones).
    let rescened = changed.replace("min_objects = 4", "min_objects = 3");
    assert_ne!(rescened, changed);
    write(dir, "rescened.toml", &rescened);
    rerun_first_scene("rescened.toml", "scenes");
    let (txt, rep) = report(Some("rescened.toml"));
    assert_eq!(stage(&rep, "scenes")["stale_unused"], 1, "{txt}");
    let after_scenes = rep["stages"]
        .as_array()
        .unwrap()
        .iter()
        .skip_while(|t| t["stage"] != "scenes")
        .skip(1)
        .collect::<Vec<_>>();
    assert_eq!(after_scenes.len(), 6, "{txt}");
    for t in after_scenes {
        assert_eq!(
            (&t["stale"], &t["per_scene"]),
            (&2.into(), &true.into()),
            "{t}"
        );
    }
    assert_eq!(stage(&rep, "objects")["per_scene"], false);

    // That last run was cut at scenes and recorded its recipe so: without --recipe, the
    // report, `status` and `tag` name the stages the recorded recipe leaves out.
    let later: Vec<&str> = rep["stages"]
        .as_array()
        .unwrap()
        .iter()
        .map(|t| t["stage"].as_str().unwrap())
        .skip_while(|s| *s != "scenes")
        .skip(1)
        .collect();
    let (txt, cut) = report(None);
    assert_eq!(
        cut["cut"],
        serde_json::json!({"until": "scenes", "left_out": later}),
        "{txt}"
    );
    let hint = "(pass the recipe file for the whole recipe)";
    let line = format!(
        "the recipe was cut by --until scenes: {} are not in it",
        later.join(", ")
    );
    assert!(txt.contains(&format!("{line} {hint}")), "{txt}");
    let o = gf(dir, &["status", "--store", "a"]);
    assert!(text(&o).contains(&format!("{line} {hint}")), "{}", text(&o));
    // A `--set` on a stage the cut left out brings that stage back into the recipe.
    let o = gf(
        dir,
        &[
            "status",
            "--store",
            "a",
            "--set",
            "clouds.sv_views=0",
            "--json",
        ],
    );
    assert_eq!(code(&o), 0, "{}", text(&o));
    let back = json(&o);
    assert!(
        back["stages"]
            .as_array()
            .unwrap()
            .iter()
            .any(|s| s["stage"] == "clouds"),
        "{back}"
    );
    let rest: Vec<&str> = later.iter().copied().filter(|s| *s != "clouds").collect();
    assert_eq!(back["cut"]["left_out"], serde_json::json!(rest), "{back}");
    let o = gf(dir, &["tag", "cut", "--store", "a"]);
    assert!(text(&o).contains(&line), "{}", text(&o));
    let o = gf(dir, &["tag", "--list", "--store", "a"]);
    assert!(
        text(&o).contains("(of a recipe cut by --until scenes)"),
        "{}",
        text(&o)
    );
    // `diff` of the tag against the store itself: both sides are the cut recipe, said so.
    let o = gf(dir, &["diff", "cut", "a", "--store", "a"]);
    assert_eq!(code(&o), 0, "{}", text(&o));
    assert!(!text(&o).contains(hint), "{}", text(&o));
    for side in ["A", "B"] {
        assert!(
            text(&o).contains(&format!("{side}: {line}")),
            "{}",
            text(&o)
        );
    }
    assert!(plain.get("cut").is_none(), "{plain}");

    // A stage the run never had: named, and left out of the projection.
    write(dir, "plus.toml", &format!("{CHAIN}[stages.splits]\n"));
    let (txt, rep) = report(Some("plus.toml"));
    assert_eq!(rep["unmeasured"], serde_json::json!(["splits"]), "{txt}");
    assert!(
        txt.contains("not measured (never committed): splits; the projection leaves it out"),
        "{txt}"
    );
}

/// What happened to one box alone on the table (from a folder set).
struct BoxRun {
    /// Candidates approaching the top face's centre from straight above (within 1.5 cm, V
    /// within 11° of vertical), and how many of them passed collision.
    central: usize,
    central_passed: usize,
    passed: usize,
    simulated: usize,
}

fn single_box(half: f64) -> BoxRun {
    let dir = tempfile::tempdir().unwrap();
    let objs = dir.path().join("objs");
    std::fs::create_dir(&objs).unwrap();
    std::fs::write(objs.join("box.stl"), box_stl([half; 3], [0.0; 3])).unwrap();
    run_chain(
        dir.path(),
        &format!(
            "seed = 3\n[stages.objects]\nsource = {:?}\n[stages.scenes]\ncount = 1\nmin_objects = 1\nmax_objects = 1\n\
             [stages.clouds]\nsv_views = 0\nresolution_scale = 0.2\n[stages.centres]\nper_object = 40\n\
             [stages.candidates]\n[stages.collision]\nobject_cap = 0\n[stages.simulate]\nprocedures = [\"tug\"]\n",
            objs.display().to_string()
        ),
    );
    let store = dir.path().join("s");
    use arrow_array::types::Float64Type;
    let placed = &read_batches(&store, "scenes", "scene_objects")[0];
    let at = placed
        .column_by_name("position")
        .unwrap()
        .as_fixed_size_list()
        .value(0);
    let at = at.as_primitive::<Float64Type>();
    let (bx, by) = (at.value(0) as f32, at.value(1) as f32);
    let mut central = std::collections::HashSet::new();
    for b in read_batches(&store, "candidates", "candidates") {
        let f3 = |n: &str, i: usize| {
            let v = b.column_by_name(n).unwrap().as_fixed_size_list().value(i);
            let v = v.as_primitive::<arrow_array::types::Float32Type>();
            [v.value(0), v.value(1), v.value(2)]
        };
        for i in 0..b.num_rows() {
            let (v, p) = (f3("approach", i), f3("position", i));
            if v[2] > 0.98 && ((p[0] - bx).powi(2) + (p[1] - by).powi(2)).sqrt() < 0.015 {
                central.insert(key_of(&b, i));
            }
        }
    }
    let (mut passed, mut central_passed) = (0, 0);
    for b in read_batches(&store, "collision", "collisions") {
        let pass = b.column_by_name("pass").unwrap().as_boolean().clone();
        for i in 0..b.num_rows() {
            if pass.value(i) {
                passed += 1;
                central_passed += central.contains(&key_of(&b, i)) as usize;
            }
        }
    }
    BoxRun {
        central: central.len(),
        central_passed,
        passed,
        simulated: trials(&store).len(),
    }
}

#[test]
fn a_box_wider_than_the_opening_never_reaches_simulation_from_above() {
    // 12 cm on every side, wider than Fetch's 7.83 cm opening whichever way it closes: every
    // grasp across its top face fails collision (a finger lands on the box). Candidates that
    // straddle an edge or a corner are geometrically free and may pass; only those are
    // simulated.
    let wide = single_box(0.06);
    assert!(wide.central > 0);
    assert_eq!(wide.central_passed, 0);
    assert_eq!(wide.simulated, wide.passed);
    // The control: across a 5 cm box's top face, grasps pass and are simulated.
    let small = single_box(0.025);
    assert!(small.central_passed > 0, "{} central", small.central);
    assert_eq!(small.simulated, small.passed);
}

/// `audit --html` writes a report whose every plot decodes in a headless browser (the page
/// marks how many of its plots loaded), the label-robustness plot among them.
#[test]
fn the_html_audit_report_renders_every_plot_in_a_browser() {
    let Some(browser) = chromium() else { return };
    let dir = tempfile::tempdir().unwrap();
    run_chain(dir.path(), CHAIN);
    let o = gf(
        dir.path(),
        &[
            "audit",
            "--store",
            "s",
            "--html",
            "report",
            "--robustness",
            "20",
        ],
    );
    assert_eq!(code(&o), 0, "{}", text(&o));
    let page = dir.path().join("report/index.html");
    assert!(
        std::fs::read_to_string(&page)
            .unwrap()
            .contains("flips.png")
    );
    let o = std::process::Command::new(browser)
        .args([
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
            "--virtual-time-budget=5000",
            "--dump-dom",
            &format!("file://{}", page.display()),
        ])
        .output()
        .unwrap();
    let dom = String::from_utf8_lossy(&o.stdout);
    let attr = |name: &str| {
        dom.split(&format!("{name}=\""))
            .nth(1)
            .and_then(|r| r.split('"').next())
            .and_then(|v| v.parse::<u32>().ok())
    };
    let (loaded, plots) = (attr("data-plots-loaded"), attr("data-plots"));
    assert!(
        plots.is_some_and(|n| n >= 9),
        "{plots:?} plots in {dom:.300}"
    );
    assert_eq!(loaded, plots, "not every plot decoded");
}
