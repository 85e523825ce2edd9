//! The store: a thin synchronous face over `object_store`.
//!
//! The engine is synchronous (rayon workers); `object_store` is async. The local and in-memory
//! stores do their I/O inline when no tokio runtime is running, so a plain `block_on` drives
//! them without a runtime. An `s3://` store's HTTP client needs one: it gets a small tokio
//! runtime of its own, and each call blocks its (rayon) thread on it.
//!
//! Locations: a folder path, `memory://`, or `s3://bucket/prefix` (feature `s3`, on by
//! default). An S3 store takes its credentials, region and endpoint from the standard AWS
//! environment variables (`AWS_ACCESS_KEY_ID`, `AWS_SECRET_ACCESS_KEY`, `AWS_SESSION_TOKEN`,
//! `AWS_REGION`, `AWS_ENDPOINT` for MinIO, Ceph or R2, `AWS_ALLOW_HTTP=true` for a plain-http
//! endpoint), so the same recipe runs against any S3-compatible server. Commits are
//! conditional puts (`If-None-Match: *`); opening an S3 store checks that the server honours
//! them (`check_conditional_put`) and refuses one that does not, since a server that
//! overwrites would let two writers both "win" the same log entry.

use std::future::Future;
use std::path::{Path as FsPath, PathBuf};
use std::sync::Arc;

use bytes::Bytes;
use futures::StreamExt;
use futures::executor::block_on;
use object_store::local::LocalFileSystem;
use object_store::memory::InMemory;
use object_store::path::Path;
use object_store::{ObjectStore, ObjectStoreExt, PutMode, PutOptions, PutPayload};

use crate::error::{PipelineError, Result};

const LOG_DIR: &str = "_log";
const META_DIR: &str = "_meta";

/// A listed object.
#[derive(Debug, Clone)]
pub struct Entry {
    pub path: String,
    pub size: u64,
    /// Seconds since the Unix epoch of the last modification.
    pub modified_unix: i64,
}

#[derive(Clone)]
pub struct Store {
    inner: Arc<dyn ObjectStore>,
    /// Root folder for a local store (for gc's sweep of interrupted uploads), None in memory.
    local_root: Option<PathBuf>,
    description: String,
    /// The runtime an object-store client needs (S3); None for local and in-memory stores.
    #[cfg(feature = "s3")]
    runtime: Option<Arc<tokio::runtime::Runtime>>,
}

/// How many reads `get_many` keeps in flight (against an object store; a local store reads
/// inline, one after another).
pub const READ_CONCURRENCY: usize = 64;

/// Retries of a failed S3 request (connection refused, timeouts, 5xx), each after a random
/// pause growing from 250 ms towards 15 s, until `S3_RETRY_TIMEOUT` has passed in all: a
/// server that restarts or a network that drops for a few minutes costs a pause, not the
/// shard. Override with `GRASPFORGE_S3_RETRIES` and `GRASPFORGE_S3_RETRY_TIMEOUT` (seconds).
#[cfg(feature = "s3")]
pub const S3_RETRIES: usize = 40;
#[cfg(feature = "s3")]
pub const S3_RETRY_TIMEOUT: std::time::Duration = std::time::Duration::from_secs(300);

/// Extra attempts, by this layer, at an S3 request that failed fast in transport. object_store
/// retries most transport failures itself, but gives up at once on some (a pooled connection
/// the server or a proxy dropped: "error sending request"), which would fail the shard on the
/// first blip. A failure that came back within `FAST_FAILURE` (so object_store did not spend
/// its retries on it) is tried again after 0.5, 1, 2, 4 and 8 s; one that exhausted
/// object_store's retries is not.
pub const TRANSPORT_RETRIES: u32 = 5;
const FAST_FAILURE: std::time::Duration = std::time::Duration::from_secs(5);

impl std::fmt::Debug for Store {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.description)
    }
}

impl Store {
    /// A store in a local folder (created if missing). Writes are fsynced, so a committed
    /// entry survives a power cut, not only a killed process.
    pub fn local(dir: impl AsRef<FsPath>) -> Result<Self> {
        let dir = dir.as_ref();
        std::fs::create_dir_all(dir)
            .map_err(|e| PipelineError::store(dir.display().to_string(), e))?;
        let root = dir
            .canonicalize()
            .map_err(|e| PipelineError::store(dir.display().to_string(), e))?;
        let fs = LocalFileSystem::new_with_prefix(&root)
            .map_err(|e| PipelineError::store(root.display().to_string(), e))?
            .with_fsync(true);
        Ok(Store {
            inner: Arc::new(fs),
            description: root.display().to_string(),
            local_root: Some(root),
            #[cfg(feature = "s3")]
            runtime: None,
        })
    }

    /// A store that lives in memory (tests).
    pub fn memory() -> Self {
        Store {
            inner: Arc::new(InMemory::new()),
            local_root: None,
            description: "memory://".into(),
            #[cfg(feature = "s3")]
            runtime: None,
        }
    }

    /// An S3 store at `s3://bucket/prefix` (prefix optional), configured from the AWS
    /// environment variables (module docs). Fails, naming the variable or the server's
    /// answer, when the bucket cannot be reached or does not honour conditional puts.
    #[cfg(feature = "s3")]
    pub fn s3(url: &str) -> Result<Self> {
        use object_store::aws::AmazonS3Builder;
        use object_store::prefix::PrefixStore;
        use object_store::{BackoffConfig, RetryConfig};
        let rest = url
            .strip_prefix("s3://")
            .ok_or_else(|| PipelineError::Usage(format!("{url}: not an s3:// URL")))?;
        let (bucket, prefix) = rest.split_once('/').unwrap_or((rest, ""));
        let prefix = prefix.trim_matches('/');
        if bucket.is_empty() {
            return Err(PipelineError::Usage(format!(
                "{url}: no bucket (expected s3://bucket/prefix)"
            )));
        }
        let env = |name: &str, default: u64| -> Result<u64> {
            match std::env::var(name) {
                Ok(v) => v.trim().parse().map_err(|_| {
                    PipelineError::Usage(format!("{name}={v}: expected a whole number"))
                }),
                Err(_) => Ok(default),
            }
        };
        let retry = RetryConfig {
            max_retries: env("GRASPFORGE_S3_RETRIES", S3_RETRIES as u64)? as usize,
            retry_timeout: std::time::Duration::from_secs(env(
                "GRASPFORGE_S3_RETRY_TIMEOUT",
                S3_RETRY_TIMEOUT.as_secs(),
            )?),
            backoff: BackoffConfig {
                init_backoff: std::time::Duration::from_millis(250),
                max_backoff: std::time::Duration::from_secs(15),
                base: 2.0,
            },
        };
        let s3 = AmazonS3Builder::from_env()
            .with_bucket_name(bucket)
            .with_retry(retry)
            .build()
            .map_err(|e| PipelineError::store(url, e))?;
        let inner: Arc<dyn ObjectStore> = if prefix.is_empty() {
            Arc::new(s3)
        } else {
            Arc::new(PrefixStore::new(s3, prefix))
        };
        let runtime = tokio::runtime::Builder::new_multi_thread()
            .worker_threads(2)
            .thread_name("graspforge-s3")
            .enable_all()
            .build()
            .map_err(|e| PipelineError::store(url, format!("cannot start the I/O runtime: {e}")))?;
        let store = Store {
            inner,
            local_root: None,
            description: format!("s3://{bucket}/{prefix}"),
            runtime: Some(Arc::new(runtime)),
        };
        store.check_conditional_put()?;
        Ok(store)
    }

    /// Create one probe object twice with `PutMode::Create` and delete it: the second create
    /// must fail as "already exists". A server that overwrites instead (no `If-None-Match`
    /// support) cannot hold a commit log shared by several writers, so it is refused here,
    /// before anything is written.
    pub fn check_conditional_put(&self) -> Result<()> {
        let nanos = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map_or(0, |d| d.as_nanos());
        let probe = format!("_meta/probe/{}-{nanos}", std::process::id());
        let first = self.put_if_absent(&probe, Bytes::from_static(b"1"))?;
        let second = self.put_if_absent(&probe, Bytes::from_static(b"2"))?;
        self.delete(&probe)?;
        if first && !second {
            Ok(())
        } else {
            Err(PipelineError::store(
                format!("{}/{probe}", self.description),
                "the server does not honour conditional puts (If-None-Match: *): a second \
                 create-only put of the same object succeeded, so concurrent writers could \
                 overwrite each other's commits; use a server that supports them (docs/cluster.md)",
            ))
        }
    }

    /// `memory://`, `s3://bucket/prefix`, or a local folder path.
    pub fn open(location: &str) -> Result<Self> {
        if location == "memory://" {
            Ok(Self::memory())
        } else if location.starts_with("s3://") {
            #[cfg(feature = "s3")]
            return Self::s3(location);
            #[cfg(not(feature = "s3"))]
            return Err(PipelineError::Usage(format!(
                "{location}: this graspforge was built without the `s3` feature"
            )));
        } else if let Some((scheme, _)) = location.split_once("://") {
            Err(PipelineError::Usage(format!(
                "{location}: unknown store scheme {scheme}:// (a folder path, s3://bucket/prefix or memory://)"
            )))
        } else {
            Self::local(location)
        }
    }

    /// Open a store that must already exist (for commands that only read or maintain one):
    /// a location without a `_log` or `_meta` folder is a usage error, and nothing is
    /// created there.
    pub fn open_existing(location: &str) -> Result<Self> {
        if location.starts_with("s3://") {
            let store = Self::open(location)?;
            if !store.any_under(LOG_DIR)? && !store.any_under(META_DIR)? {
                return Err(PipelineError::Usage(format!(
                    "{location}: not a graspforge store (nothing under _log/ or _meta/); a store is made by `graspforge run`"
                )));
            }
            return Ok(store);
        }
        if location != "memory://" {
            let dir = FsPath::new(location);
            if !dir.join("_log").is_dir() && !dir.join("_meta").is_dir() {
                return Err(PipelineError::Usage(format!(
                    "{location}: not a graspforge store (no _log or _meta folder); a store is made by `graspforge run`"
                )));
            }
        }
        Self::open(location)
    }

    pub fn description(&self) -> &str {
        &self.description
    }

    pub fn local_root(&self) -> Option<&FsPath> {
        self.local_root.as_deref()
    }

    /// Whether any object lies under `prefix` (one listing request, not a full listing).
    fn any_under(&self, prefix: &str) -> Result<bool> {
        let path = Self::path(prefix)?;
        self.block_on(async {
            let mut s = self.inner.list(Some(&path));
            match s.next().await {
                Some(Ok(_)) => Ok(true),
                Some(Err(e)) => Err(e),
                None => Ok(false),
            }
        })
        .map_err(|e| PipelineError::store(prefix, e))
    }

    /// Drive `f` to completion on this thread: on the store's runtime where it has one.
    fn block_on<F: Future>(&self, f: F) -> F::Output {
        #[cfg(feature = "s3")]
        if let Some(rt) = &self.runtime {
            return rt.block_on(f);
        }
        block_on(f)
    }

    /// Whether requests go over the network (an S3 store), where `again` retries.
    fn remote(&self) -> bool {
        #[cfg(feature = "s3")]
        return self.runtime.is_some();
        #[cfg(not(feature = "s3"))]
        false
    }

    /// Run `op` (one request), trying it again after a fast transport failure on a remote
    /// store (`TRANSPORT_RETRIES`). Answers such as not-found or already-exists are results,
    /// not failures, and come back at once.
    fn again<T>(&self, mut op: impl FnMut() -> object_store::Result<T>) -> object_store::Result<T> {
        let mut pause = std::time::Duration::from_millis(500);
        let mut tries = 0;
        loop {
            let t0 = std::time::Instant::now();
            match op() {
                Err(object_store::Error::Generic { .. })
                    if self.remote()
                        && tries < TRANSPORT_RETRIES
                        && t0.elapsed() < FAST_FAILURE =>
                {
                    std::thread::sleep(pause);
                    pause *= 2;
                    tries += 1;
                }
                r => return r,
            }
        }
    }

    fn path(p: &str) -> Result<Path> {
        Path::parse(p).map_err(|e| PipelineError::store(p, e))
    }

    /// Write (atomically replacing any object at `p`).
    pub fn put(&self, p: &str, data: Bytes) -> Result<()> {
        let path = Self::path(p)?;
        self.again(|| self.block_on(self.inner.put(&path, PutPayload::from(data.clone()))))
            .map_err(|e| PipelineError::store(p, e))?;
        Ok(())
    }

    /// Create `p` only if absent. Ok(true) if this call created it, Ok(false) if it existed.
    pub fn put_if_absent(&self, p: &str, data: Bytes) -> Result<bool> {
        let path = Self::path(p)?;
        let opts = PutOptions {
            mode: PutMode::Create,
            ..Default::default()
        };
        let mut attempts = 0;
        match self.again(|| {
            attempts += 1;
            self.block_on(
                self.inner
                    .put_opts(&path, PutPayload::from(data.clone()), opts.clone()),
            )
        }) {
            Ok(_) => Ok(true),
            // A create retried by `again` whose failed-looking first attempt did reach the
            // server finds that attempt: the object holds exactly these bytes, so this call
            // created it.
            Err(object_store::Error::AlreadyExists { .. })
                if attempts > 1 && self.get_opt(p)?.as_deref() == Some(&data[..]) =>
            {
                Ok(true)
            }
            Err(object_store::Error::AlreadyExists { .. }) => Ok(false),
            Err(e) => Err(PipelineError::store(p, e)),
        }
    }

    pub fn get(&self, p: &str) -> Result<Bytes> {
        let path = Self::path(p)?;
        self.again(|| self.block_on(async { self.inner.get(&path).await?.bytes().await }))
            .map_err(|e| PipelineError::store(p, e))
    }

    /// Like `get`, but Ok(None) for a missing object.
    pub fn get_opt(&self, p: &str) -> Result<Option<Bytes>> {
        let path = Self::path(p)?;
        match self.again(|| self.block_on(async { self.inner.get(&path).await?.bytes().await })) {
            Ok(b) => Ok(Some(b)),
            Err(object_store::Error::NotFound { .. }) => Ok(None),
            Err(e) => Err(PipelineError::store(p, e)),
        }
    }

    /// `get_opt` of every path, in order, with up to `READ_CONCURRENCY` requests in flight.
    pub fn get_many(&self, paths: &[String]) -> Result<Vec<Option<Bytes>>> {
        let parsed = paths
            .iter()
            .map(|p| Self::path(p))
            .collect::<Result<Vec<_>>>()?;
        self.block_on(async {
            futures::stream::iter(parsed.iter())
                .map(|path| async move {
                    match async { self.inner.get(path).await?.bytes().await }.await {
                        Ok(b) => Ok(Some(b)),
                        Err(object_store::Error::NotFound { .. }) => Ok(None),
                        Err(e) => Err(e),
                    }
                })
                .buffered(READ_CONCURRENCY)
                .collect::<Vec<_>>()
                .await
        })
        .into_iter()
        .zip(paths)
        .map(|(r, p)| match r {
            Ok(b) => Ok(b),
            // One at a time, with `again`'s retries, after the batch.
            Err(object_store::Error::Generic { .. }) if self.remote() => self.get_opt(p),
            Err(e) => Err(PipelineError::store(p.as_str(), e)),
        })
        .collect()
    }

    /// Every object under `prefix`, sorted by path.
    pub fn list(&self, prefix: &str) -> Result<Vec<Entry>> {
        let path = Self::path(prefix)?;
        self.collect(prefix, || self.inner.list(Some(&path)))
    }

    /// The objects under `prefix` whose path sorts after `offset`, sorted by path: one
    /// request per 1,000 objects listed on S3 (`start-after`), not a listing of the whole
    /// prefix.
    pub fn list_after(&self, prefix: &str, offset: &str) -> Result<Vec<Entry>> {
        let path = Self::path(prefix)?;
        let offset = Self::path(offset)?;
        self.collect(prefix, || self.inner.list_with_offset(Some(&path), &offset))
    }

    /// Drain a listing into entries sorted by path.
    fn collect(
        &self,
        prefix: &str,
        listing: impl Fn() -> futures::stream::BoxStream<
            'static,
            object_store::Result<object_store::ObjectMeta>,
        >,
    ) -> Result<Vec<Entry>> {
        let mut out: Vec<Entry> = self
            .again(|| {
                self.block_on(async {
                    let mut s = listing();
                    let mut v = Vec::new();
                    while let Some(m) = s.next().await {
                        let m = m?;
                        v.push(Entry {
                            path: m.location.to_string(),
                            size: m.size,
                            modified_unix: m.last_modified.timestamp(),
                        });
                    }
                    Ok::<_, object_store::Error>(v)
                })
            })
            .map_err(|e| PipelineError::store(prefix, e))?;
        out.sort_by(|a, b| a.path.cmp(&b.path));
        Ok(out)
    }

    pub fn delete(&self, p: &str) -> Result<()> {
        let path = Self::path(p)?;
        match self.again(|| self.block_on(self.inner.delete(&path))) {
            Ok(()) | Err(object_store::Error::NotFound { .. }) => Ok(()),
            Err(e) => Err(PipelineError::store(p, e)),
        }
    }
}
