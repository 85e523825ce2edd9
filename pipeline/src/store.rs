//! The store: a thin synchronous face over `object_store`.
//!
//! The engine is synchronous (rayon workers); `object_store` is async. The local and in-memory
//! stores do their I/O inline when no tokio runtime is running, so a plain `block_on` drives
//! them without a runtime.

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
}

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
        })
    }

    /// A store that lives in memory (tests).
    pub fn memory() -> Self {
        Store {
            inner: Arc::new(InMemory::new()),
            local_root: None,
            description: "memory://".into(),
        }
    }

    /// `memory://` or a local folder path.
    pub fn open(location: &str) -> Result<Self> {
        if location == "memory://" {
            Ok(Self::memory())
        } else {
            Self::local(location)
        }
    }

    /// Open a store that must already exist (for commands that only read or maintain one):
    /// a local path without a `_log` or `_meta` folder is a usage error, and nothing is
    /// created there.
    pub fn open_existing(location: &str) -> Result<Self> {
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

    fn path(p: &str) -> Result<Path> {
        Path::parse(p).map_err(|e| PipelineError::store(p, e))
    }

    /// Write (atomically replacing any object at `p`).
    pub fn put(&self, p: &str, data: Bytes) -> Result<()> {
        let path = Self::path(p)?;
        block_on(self.inner.put(&path, PutPayload::from(data)))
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
        match block_on(self.inner.put_opts(&path, PutPayload::from(data), opts)) {
            Ok(_) => Ok(true),
            Err(object_store::Error::AlreadyExists { .. }) => Ok(false),
            Err(e) => Err(PipelineError::store(p, e)),
        }
    }

    pub fn get(&self, p: &str) -> Result<Bytes> {
        let path = Self::path(p)?;
        block_on(async { self.inner.get(&path).await?.bytes().await })
            .map_err(|e| PipelineError::store(p, e))
    }

    /// Like `get`, but Ok(None) for a missing object.
    pub fn get_opt(&self, p: &str) -> Result<Option<Bytes>> {
        let path = Self::path(p)?;
        match block_on(async { self.inner.get(&path).await?.bytes().await }) {
            Ok(b) => Ok(Some(b)),
            Err(object_store::Error::NotFound { .. }) => Ok(None),
            Err(e) => Err(PipelineError::store(p, e)),
        }
    }

    /// Every object under `prefix`, sorted by path.
    pub fn list(&self, prefix: &str) -> Result<Vec<Entry>> {
        let path = Self::path(prefix)?;
        let mut out: Vec<Entry> = block_on(async {
            let mut s = self.inner.list(Some(&path));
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
        .map_err(|e| PipelineError::store(prefix, e))?;
        out.sort_by(|a, b| a.path.cmp(&b.path));
        Ok(out)
    }

    pub fn delete(&self, p: &str) -> Result<()> {
        let path = Self::path(p)?;
        match block_on(self.inner.delete(&path)) {
            Ok(()) | Err(object_store::Error::NotFound { .. }) => Ok(()),
            Err(e) => Err(PipelineError::store(p, e)),
        }
    }
}
