//! Cluster runs against a real S3 server on loopback: `moto_server` (scripts/test.sh installs
//! it in the project venv and sets GRASPFORGE_MOTO; with GRASPFORGE_REQUIRE_S3=1 a missing
//! server fails the test instead of skipping it).
//!
//! The workers reach the server through a TCP relay the test can cut and restore, which is
//! what a server restart is to a client (refused connections, dropped requests), without
//! losing the bucket: moto keeps its objects in memory, so restarting moto itself would
//! empty the store, where a real S3 server (MinIO, Ceph) keeps them.

mod common;

use std::io::{BufRead, BufReader, Read, Write};
use std::net::{Shutdown, TcpListener, TcpStream};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use common::*;

const DEMO: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/datasets/recipes/demo.toml");
/// The demo as it is, on 3 of its 8 scenes to keep the test short.
const SCENES: &str = "scenes.count=3";
const BUCKET: &str = "graspforge-test";
/// Entries per log checkpoint in the S3 runs.
const CHECKPOINT_EVERY: usize = 5;

fn moto() -> Option<PathBuf> {
    let p = std::env::var_os("GRASPFORGE_MOTO")
        .map(PathBuf::from)
        .filter(|p| p.exists());
    if p.is_none() {
        assert!(
            std::env::var_os("GRASPFORGE_REQUIRE_S3").is_none(),
            "GRASPFORGE_REQUIRE_S3 is set but GRASPFORGE_MOTO names no moto_server"
        );
        eprintln!("skipped: no S3 test server (set GRASPFORGE_MOTO; scripts/test.sh does)");
    }
    p
}

/// A loopback port that was free and that no other test of this binary has been given. The
/// tests run in parallel, and a relay that is cut frees its port for a while before it binds it
/// again, so the OS alone could hand that port to another test's server (whose start would
/// then find the relay listening there, and its server gone).
fn free_port() -> u16 {
    static GIVEN: Mutex<std::collections::BTreeSet<u16>> =
        Mutex::new(std::collections::BTreeSet::new());
    loop {
        let port = TcpListener::bind("127.0.0.1:0")
            .unwrap()
            .local_addr()
            .unwrap()
            .port();
        if GIVEN.lock().unwrap().insert(port) {
            return port;
        }
    }
}

/// Wait until `child` listens on `port`: true, or false if it exited first.
fn listening(child: &mut Child, port: u16) -> bool {
    let t0 = Instant::now();
    while TcpStream::connect(("127.0.0.1", port)).is_err() {
        if child.try_wait().expect("the server's status").is_some() {
            return false;
        }
        assert!(
            t0.elapsed() < Duration::from_secs(60),
            "nothing listens on 127.0.0.1:{port}"
        );
        std::thread::sleep(Duration::from_millis(100));
    }
    true
}

/// One raw HTTP/1.1 request to the server (moto accepts unsigned requests): the status
/// code and the body.
fn http(port: u16, method: &str, path: &str, body: &[u8]) -> (u16, Vec<u8>) {
    let mut s = TcpStream::connect(("127.0.0.1", port)).unwrap();
    write!(
        s,
        "{method} {path} HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nContent-Length: {}\r\nConnection: close\r\n\r\n",
        body.len()
    )
    .unwrap();
    s.write_all(body).unwrap();
    let mut raw = Vec::new();
    s.read_to_end(&mut raw).unwrap();
    let split = raw
        .windows(4)
        .position(|w| w == b"\r\n\r\n")
        .expect("an HTTP response");
    let head = String::from_utf8_lossy(&raw[..split]).to_lowercase();
    assert!(!head.contains("transfer-encoding: chunked"), "{head}");
    let status = head
        .split_whitespace()
        .nth(1)
        .and_then(|c| c.parse().ok())
        .unwrap_or_else(|| panic!("no HTTP status in {head:?}"));
    (status, raw[split + 4..].to_vec())
}

/// A signed client for the test bucket (moto refuses anonymous reads of objects).
struct Bucket {
    rt: tokio::runtime::Runtime,
    s3: object_store::aws::AmazonS3,
}

impl Bucket {
    fn new(port: u16) -> Bucket {
        let s3 = object_store::aws::AmazonS3Builder::new()
            .with_endpoint(format!("http://127.0.0.1:{port}"))
            .with_allow_http(true)
            .with_bucket_name(BUCKET)
            .with_region("us-east-1")
            .with_access_key_id("testing")
            .with_secret_access_key("testing")
            .build()
            .unwrap();
        let rt = tokio::runtime::Builder::new_multi_thread()
            .worker_threads(1)
            .enable_all()
            .build()
            .unwrap();
        Bucket { rt, s3 }
    }

    fn get(&self, key: &str) -> Option<Vec<u8>> {
        use object_store::ObjectStoreExt;
        let path = object_store::path::Path::parse(key).unwrap();
        self.rt.block_on(async {
            match self.s3.get(&path).await {
                Ok(r) => Some(r.bytes().await.unwrap().to_vec()),
                Err(object_store::Error::NotFound { .. }) => None,
                Err(e) => panic!("{key}: {e}"),
            }
        })
    }

    fn put(&self, key: &str, body: &'static [u8]) {
        use object_store::ObjectStoreExt;
        let path = object_store::path::Path::parse(key).unwrap();
        self.rt.block_on(self.s3.put(&path, body.into())).unwrap();
    }

    /// The keys under `prefix`, sorted.
    fn list(&self, prefix: &str) -> Vec<String> {
        use futures::StreamExt;
        let path = object_store::path::Path::parse(prefix).unwrap();
        let mut keys: Vec<String> = self.rt.block_on(async {
            let mut s = object_store::ObjectStore::list(&self.s3, Some(&path));
            let mut v = Vec::new();
            while let Some(m) = s.next().await {
                v.push(m.unwrap().location.to_string());
            }
            v
        });
        keys.sort();
        keys
    }

    /// The commit log under `prefix`, as `local_commits` gives a local store's.
    fn commits(&self, prefix: &str) -> Vec<(String, String, String, Vec<String>)> {
        let mut out = Vec::new();
        for n in 0.. {
            let Some(b) = self.get(&format!("{prefix}/_log/{n:020}.json")) else {
                break;
            };
            out.push(commit_row(&serde_json::from_slice(&b).unwrap()));
        }
        out.sort();
        out
    }
}

/// A commit entry as (stage, shard id, key, files), each file with its checksum, so equal
/// logs of verified stores mean byte-identical datasets.
type Row = (String, String, String, Vec<String>);

fn commit_row(v: &serde_json::Value) -> Row {
    let files = v["files"]
        .as_array()
        .unwrap()
        .iter()
        .map(|f| {
            format!(
                "{} {}",
                f["path"].as_str().unwrap(),
                f["blake3"].as_str().unwrap()
            )
        })
        .collect();
    (
        v["stage"].as_str().unwrap().to_string(),
        v["shard_id"].as_str().unwrap().to_string(),
        v["key"].as_str().unwrap().to_string(),
        files,
    )
}

fn local_commits(store: &Path) -> Vec<(String, String, String, Vec<String>)> {
    let mut out: Vec<_> = std::fs::read_dir(store.join("_log"))
        .unwrap()
        .flatten()
        .map(|e| commit_row(&serde_json::from_slice(&std::fs::read(e.path()).unwrap()).unwrap()))
        .collect();
    out.sort();
    out
}

/// moto_server on a free loopback port, with the test bucket; killed on drop.
struct Server {
    child: Child,
    port: u16,
}

impl Server {
    fn start(bin: &Path) -> Server {
        // A port can still be taken between `free_port` and the server's bind (by a process
        // outside the tests): a server that exits instead of listening is started again on
        // another port.
        for _ in 0..3 {
            let port = free_port();
            let child = Command::new(bin)
                .args(["-H", "127.0.0.1", "-p", &port.to_string()])
                .stdout(Stdio::null())
                .stderr(Stdio::null())
                .spawn()
                .expect("moto_server starts");
            let mut s = Server { child, port };
            if !listening(&mut s.child, port) {
                continue;
            }
            assert_eq!(http(port, "PUT", &format!("/{BUCKET}"), b"").0, 200);
            return s;
        }
        panic!("moto_server did not stay up on three free ports");
    }
}

impl Drop for Server {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// A TCP relay from its own port to the server's, which `cut` takes down (the port refuses
/// connections and every open one is reset) and `restore` brings back on the same port.
struct Relay {
    port: u16,
    to: u16,
    up: Arc<AtomicBool>,
    conns: Arc<Mutex<Vec<TcpStream>>>,
    accept: Option<std::thread::JoinHandle<()>>,
}

impl Relay {
    fn new(to: u16) -> Relay {
        let mut r = Relay {
            port: free_port(),
            to,
            up: Arc::new(AtomicBool::new(false)),
            conns: Arc::new(Mutex::new(Vec::new())),
            accept: None,
        };
        r.restore();
        r
    }

    fn restore(&mut self) {
        let listener = TcpListener::bind(("127.0.0.1", self.port)).expect("relay port free");
        listener.set_nonblocking(true).unwrap();
        self.up.store(true, Ordering::SeqCst);
        let (up, conns, to) = (self.up.clone(), self.conns.clone(), self.to);
        self.accept = Some(std::thread::spawn(move || {
            while up.load(Ordering::SeqCst) {
                match listener.accept() {
                    Ok((client, _)) => {
                        client.set_nonblocking(false).unwrap();
                        let Ok(server) = TcpStream::connect(("127.0.0.1", to)) else {
                            continue;
                        };
                        let mut l = conns.lock().unwrap();
                        l.push(client.try_clone().unwrap());
                        l.push(server.try_clone().unwrap());
                        pipe(client.try_clone().unwrap(), server.try_clone().unwrap());
                        pipe(server, client);
                    }
                    Err(_) => std::thread::sleep(Duration::from_millis(5)),
                }
            }
        }));
    }

    fn cut(&mut self) {
        self.up.store(false, Ordering::SeqCst);
        if let Some(h) = self.accept.take() {
            h.join().unwrap();
        }
        for c in self.conns.lock().unwrap().drain(..) {
            let _ = c.shutdown(Shutdown::Both);
        }
    }
}

impl Drop for Relay {
    fn drop(&mut self) {
        self.cut();
    }
}

fn pipe(mut from: TcpStream, mut to: TcpStream) {
    std::thread::spawn(move || {
        let mut buf = [0u8; 65536];
        loop {
            match from.read(&mut buf) {
                Ok(0) | Err(_) => break,
                Ok(n) => {
                    if to.write_all(&buf[..n]).is_err() {
                        break;
                    }
                }
            }
        }
        let _ = to.shutdown(Shutdown::Write);
    });
}

/// `graspforge ARGS` in `dir`, pointed at the S3 server on `port`.
fn gf_s3(dir: &Path, port: u16, args: &[&str]) -> Command {
    let mut c = bin();
    c.current_dir(dir)
        .args(args)
        .env("AWS_ACCESS_KEY_ID", "testing")
        .env("AWS_SECRET_ACCESS_KEY", "testing")
        .env("AWS_REGION", "us-east-1")
        .env("AWS_ENDPOINT", format!("http://127.0.0.1:{port}"))
        .env("AWS_ALLOW_HTTP", "true")
        // Small checkpoint blocks, so the workers, gc and every reader write and read log
        // checkpoints on the bucket (the demo commits a few dozen entries).
        .env("GRASPFORGE_CHECKPOINT_EVERY", CHECKPOINT_EVERY.to_string())
        .env_remove("GRASPFORGE_PAUSE_AT");
    c
}

fn output(c: &mut Command) -> Output {
    c.output().expect("graspforge runs")
}

fn worker(dir: &Path, port: u16, store: &str, i: usize) -> Command {
    worker_of(dir, port, store, DEMO, &["--set", SCENES], i, 4)
}

/// Worker `i` of `n` running `recipe` (with `extra` arguments) on `store`.
fn worker_of(
    dir: &Path,
    port: u16,
    store: &str,
    recipe: &str,
    extra: &[&str],
    i: usize,
    n: usize,
) -> Command {
    let w = format!("{i}/{n}");
    let mut args = vec!["run", recipe, "--store", store];
    args.extend_from_slice(extra);
    args.extend([
        "--worker",
        &w,
        "--threads",
        "1",
        "--wait",
        "600",
        "--quiet",
        "--json",
    ]);
    let mut c = gf_s3(dir, port, &args);
    c.stdout(Stdio::piped()).stderr(Stdio::piped());
    c
}

/// Wait for every worker: each must succeed with nothing failed or blocked. The first to
/// fail is reported at once and the others are killed (no test waits on a worker that waits
/// for a failed one). Returns the shards they built, summed.
fn finish(kids: Vec<Child>) -> u64 {
    let mut kids: Vec<(
        usize,
        Child,
        std::thread::JoinHandle<Vec<u8>>,
        std::thread::JoinHandle<Vec<u8>>,
    )> = kids
        .into_iter()
        .enumerate()
        .map(|(i, mut k)| {
            let mut out = k.stdout.take().unwrap();
            let mut err = k.stderr.take().unwrap();
            let o = std::thread::spawn(move || {
                let mut v = Vec::new();
                out.read_to_end(&mut v).unwrap();
                v
            });
            let e = std::thread::spawn(move || {
                let mut v = Vec::new();
                err.read_to_end(&mut v).unwrap();
                v
            });
            (i, k, o, e)
        })
        .collect();
    let mut built = 0;
    while !kids.is_empty() {
        let Some(pos) = kids
            .iter_mut()
            .position(|(_, k, _, _)| k.try_wait().unwrap().is_some())
        else {
            std::thread::sleep(Duration::from_millis(100));
            continue;
        };
        let (i, mut k, o, e) = kids.remove(pos);
        let status = k.wait().unwrap();
        let (stdout, stderr) = (o.join().unwrap(), e.join().unwrap());
        let report = String::from_utf8_lossy(&stdout).to_string();
        if !status.success() {
            for (_, k, _, _) in kids.iter_mut() {
                let _ = k.kill();
            }
            panic!(
                "worker #{i} failed ({status}):\n{report}\n{}",
                String::from_utf8_lossy(&stderr)
            );
        }
        let rep: serde_json::Value = serde_json::from_str(&report).unwrap();
        for s in rep["stages"].as_array().unwrap() {
            assert_eq!(s["failed"].as_array().unwrap().len(), 0, "{s}");
            assert_eq!(s["blocked"], 0, "{s}");
            built += s["built"].as_u64().unwrap();
        }
    }
    built
}

fn verify_ok(d: &Path, port: u16, store: &str) {
    let o = output(&mut gf_s3(d, port, &["verify", "--store", store]));
    assert_eq!(code(&o), 0, "{}", text(&o));
}

/// The demo run by 4 concurrent workers on S3, with gc running beside them, commits every
/// shard exactly once, passes verify and is byte-identical to a single local process. Then the faults: a worker killed
/// mid-shard (files written, not committed) and a replacement started, and the server
/// unreachable for a while mid-run; the workers retry and the result is the same. Last, a
/// shard file corrupted in the bucket, which verify names.
#[test]
fn four_workers_on_s3_match_a_local_run_and_survive_faults() {
    let Some(bin) = moto() else { return };
    let server = Server::start(&bin);
    let mut relay = Relay::new(server.port);
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();

    let o = gf(
        d,
        &["run", DEMO, "--store", "local", "--set", SCENES, "--quiet"],
    );
    assert_eq!(code(&o), 0, "{}", text(&o));
    let local = local_commits(&d.join("local"));
    assert!(local.len() > 20, "{} commits", local.len());

    // 4 workers started together.
    let store = format!("s3://{BUCKET}/clean");
    let kids = (0..4)
        .map(|i| worker(d, relay.port, &store, i).spawn().unwrap())
        .collect();
    // gc at its default grace, over and over while the workers write: it must remove
    // nothing they have written and not yet committed (the checks below would fail).
    let stop = Arc::new(AtomicBool::new(false));
    let gcs = {
        let (stop, d, port, store) = (stop.clone(), d.to_path_buf(), relay.port, store.clone());
        std::thread::spawn(move || {
            let mut runs = 0;
            while !stop.load(Ordering::SeqCst) {
                let o = output(&mut gf_s3(&d, port, &["gc", "--store", &store, "--json"]));
                // Before the first worker has written, there is no store to collect yet.
                if code(&o) == 0 {
                    let g = json(&o);
                    assert_eq!(g["removed"].as_array().unwrap().len(), 0, "{g}");
                    runs += 1;
                }
                std::thread::sleep(Duration::from_millis(500));
            }
            runs
        })
    };
    let built = finish(kids);
    stop.store(true, Ordering::SeqCst);
    let gc_runs = gcs.join().unwrap();
    assert!(gc_runs >= 3, "gc ran {gc_runs} times beside the workers");
    assert_eq!(
        built as usize,
        local.len(),
        "the workers' commits add up to the plan"
    );
    verify_ok(d, relay.port, &store);
    let bucket = Bucket::new(server.port);
    let got = bucket.commits("clean");
    assert_eq!(got.len(), local.len(), "every shard committed exactly once");
    // Every whole block of the log has its checkpoint (written by the worker that committed
    // its last entry, or by gc), and verify checked each against the entries.
    let blocks = bucket.list("clean/_checkpoints");
    assert_eq!(blocks.len(), local.len() / CHECKPOINT_EVERY, "{blocks:?}");
    let v = json(&output(&mut gf_s3(
        d,
        relay.port,
        &["verify", "--store", &store, "--json"],
    )));
    assert_eq!(
        v["checkpointed_entries"],
        (blocks.len() * CHECKPOINT_EVERY) as u64,
        "{v}"
    );
    assert!(
        got == local,
        "the 4-worker S3 dataset differs from the local run's"
    );

    // Faults: worker 1 is killed after writing its second shard's files, before the commit;
    // the server is cut off for 4 s while the others run; a replacement worker 1 finishes.
    let store = format!("s3://{BUCKET}/faults");
    let mut kids: Vec<Child> = [0, 2, 3]
        .iter()
        .map(|&i| worker(d, relay.port, &store, i).spawn().unwrap())
        .collect();
    let mut doomed = worker(d, relay.port, &store, 1)
        .env("GRASPFORGE_PAUSE_AT", "after-files:2")
        .spawn()
        .unwrap();
    let mut lines = BufReader::new(doomed.stderr.take().unwrap()).lines();
    loop {
        match lines.next() {
            Some(Ok(l)) if l.contains("paused at") => break,
            Some(_) => continue,
            None => panic!("worker 1 ended before its pause point"),
        }
    }
    doomed.kill().unwrap();
    doomed.wait().unwrap();
    relay.cut();
    std::thread::sleep(Duration::from_secs(4));
    relay.restore();
    kids.push(worker(d, relay.port, &store, 1).spawn().unwrap());
    finish(kids);
    verify_ok(d, relay.port, &store);
    let got = bucket.commits("faults");
    assert_eq!(got.len(), local.len(), "every shard committed exactly once");
    assert!(
        got == local,
        "the faulted run's dataset differs from the local run's"
    );

    // The other commands on an S3 store, each against the local run where there is an
    // answer to compare: status, tag, gc (then verify),
    // audit, diff (two S3 stores with identical labels), export.
    let clean = format!("s3://{BUCKET}/clean");
    let faults = format!("s3://{BUCKET}/faults");
    let run_ok = |args: &[&str]| {
        let o = output(&mut gf_s3(d, relay.port, args));
        assert_eq!(code(&o), 0, "{args:?}: {}", text(&o));
        o
    };
    let st = json(&run_ok(&[
        "status", DEMO, "--store", &clean, "--set", SCENES, "--json",
    ]));
    for s in st["stages"].as_array().unwrap() {
        assert_eq!(s["committed"], s["planned"], "{s}");
    }
    run_ok(&["tag", "v1", "--store", &clean]);
    let tags = text(&run_ok(&["tag", "--list", "--store", &clean]));
    assert!(tags.contains("v1"), "{tags}");
    // gc with no grace on a finished store: it may remove only unreferenced files, so
    // verify still passes after it.
    json(&run_ok(&[
        "gc", "--store", &clean, "--grace", "0", "--json",
    ]));
    verify_ok(d, relay.port, &clean);
    let audit = |store: &str| {
        let mut a = json(&run_ok(&[
            "audit",
            "--store",
            store,
            "--robustness",
            "0",
            "--json",
        ]));
        a.as_object_mut().unwrap().remove("store");
        // Time spent is not content (and no metric holds any).
        for s in a["stages"].as_array_mut().unwrap() {
            s.as_object_mut().unwrap().remove("shard_seconds");
        }
        a
    };
    assert_eq!(
        audit(&clean),
        audit("local"),
        "audit of S3 and local differ"
    );
    let diff = json(&run_ok(&[
        "diff", &clean, &faults, "--store", &clean, "--json",
    ]));
    assert_eq!(diff["trials_changed"], 0, "{diff}");
    assert_eq!(diff["trials_added"], 0, "{diff}");
    assert!(diff["trials_unchanged"].as_u64().unwrap() > 100, "{diff}");
    for s in diff["stages"].as_array().unwrap() {
        assert_eq!(
            (&s["added"], &s["removed"], &s["changed"]),
            (&0.into(), &0.into(), &0.into()),
            "{s}"
        );
    }
    for (store, out) in [(clean.as_str(), "x-s3"), ("local", "x-local")] {
        run_ok(&[
            "export",
            "--training",
            out,
            "--store",
            store,
            "--points",
            "2000",
        ]);
    }
    let (s3_export, local_export) = (
        files_under(&d.join("x-s3")),
        files_under(&d.join("x-local")),
    );
    assert!(!local_export.is_empty(), "the export wrote nothing");
    assert!(
        s3_export == local_export,
        "export from S3 and from the local store differ"
    );

    // A shard file corrupted in the bucket: verify fails and names it.
    let victim = local
        .iter()
        .find(|c| c.0 == "centres")
        .and_then(|c| c.3.first())
        .and_then(|f| f.split_whitespace().next())
        .unwrap()
        .to_string();
    bucket.put(&format!("clean/{victim}"), b"not parquet");
    let o = output(&mut gf_s3(
        d,
        relay.port,
        &["verify", "--store", &format!("s3://{BUCKET}/clean")],
    ));
    assert_eq!(code(&o), 1, "{}", text(&o));
    assert!(
        text(&o).contains(&victim),
        "verify must name {victim}: {}",
        text(&o)
    );
}

/// Training and evaluation on S3: 2 workers run a recipe through `train`, `evaluate` and
/// `eval_summary` on the bucket (one of them waits at the train barrier for the other's
/// labels) and commit the same bytes as a local run; the commands that read a model or an
/// evaluation back (`train-report`, `eval-report`, `infer --model s3://...`) answer as they
/// do on the local store.
#[test]
fn train_and_evaluate_on_s3_match_a_local_run() {
    let Some(bin) = moto() else { return };
    let server = Server::start(&bin);
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let r = write(d, "eval.toml", EVAL_RECIPE);
    let r = r.to_str().unwrap();
    let o = gf(d, &["run", r, "--store", "local", "--quiet"]);
    assert_eq!(code(&o), 0, "{}", text(&o));
    let local = local_commits(&d.join("local"));
    for stage in ["train", "evaluate", "eval_summary"] {
        assert!(local.iter().any(|c| c.0 == stage), "no {stage} commit");
    }

    let store = format!("s3://{BUCKET}/eval");
    let kids = (0..2)
        .map(|i| {
            worker_of(d, server.port, &store, r, &[], i, 2)
                .spawn()
                .unwrap()
        })
        .collect();
    finish(kids);
    verify_ok(d, server.port, &store);
    let got = Bucket::new(server.port).commits("eval");
    let only = |a: &[Row], b: &[Row]| -> Vec<String> {
        a.iter()
            .filter(|r| !b.contains(r))
            .map(|r| format!("{}/{} {:?}", r.0, r.1, r.3))
            .collect()
    };
    assert!(
        got == local,
        "the S3 run's train and evaluate commits differ from the local run's:\n\
         only on S3: {:#?}\nonly local: {:#?}",
        only(&got, &local),
        only(&local, &got)
    );

    let ask = |args: &[&str]| {
        let o = output(&mut gf_s3(d, server.port, args));
        assert_eq!(code(&o), 0, "{args:?}: {}", text(&o));
        let mut j = json(&o);
        if let Some(m) = j.as_object_mut() {
            m.remove("store");
        }
        // Wall times (the train commit's provenance) differ run to run.
        for e in j["epochs"].as_array_mut().into_iter().flatten() {
            let e = e.as_object_mut().unwrap();
            e.remove("seconds");
            e.remove("train_examples_per_second");
        }
        j
    };
    for report in ["train-report", "eval-report"] {
        let (a, b) = (
            ask(&[report, "--store", &store, "--json"]),
            ask(&[report, "--store", "local", "--json"]),
        );
        assert_eq!(a, b, "{report} of S3 and local differ");
    }
    let scene = {
        let b = &read_batches(&d.join("local"), "evaluate", "evaluation_clouds")[0];
        let c = b.column_by_name("scene_id").unwrap();
        let s = arrow_array::cast::AsArray::as_string::<i32>(c)
            .value(0)
            .to_string();
        if s.starts_with("clutter") {
            "0000".to_string()
        } else {
            s
        }
    };
    for (model, out) in [
        (store.as_str(), "g-s3.parquet"),
        ("local", "g-local.parquet"),
    ] {
        ask(&[
            "infer",
            "--model",
            model,
            "--scene",
            &scene,
            "--out",
            out,
            "--min-score",
            "0",
            "--json",
        ]);
    }
    let (a, b) = (
        std::fs::read(d.join("g-s3.parquet")).unwrap(),
        std::fs::read(d.join("g-local.parquet")).unwrap(),
    );
    assert!(
        !a.is_empty() && a == b,
        "infer from the S3 model and the local one differ"
    );
}
