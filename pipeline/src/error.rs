use std::path::PathBuf;

/// Everything the engine can fail with. Each variant names what it is about: the file, the key
/// path, the stored object.
#[derive(Debug, thiserror::Error)]
pub enum PipelineError {
    /// A recipe (or a `--set`) is malformed, names an unknown stage or parameter, or has a value
    /// of the wrong type. `origin` is the file (or `--set`), `path` the key path.
    #[error("{origin}: {path}: {message}")]
    Recipe {
        origin: String,
        path: String,
        message: String,
    },

    /// A batch did not match its table's declaration (a bug in the code that built it).
    #[error(transparent)]
    Batch(#[from] graspforge_schemas::BatchError),

    /// The stage graph is invalid (cycle, missing input, unknown stage in `--until`).
    #[error("invalid stage graph: {0}")]
    Dag(String),

    /// Reading or writing the store failed.
    #[error("store {path}: {message}")]
    Store { path: String, message: String },

    /// A stored file could not be decoded.
    #[error("{path}: {message}")]
    Corrupt { path: String, message: String },

    /// A stage could not plan or run a shard.
    #[error("stage {stage}, shard {shard}: {message}")]
    Stage {
        stage: String,
        shard: String,
        message: String,
    },

    /// Encoding a table failed.
    #[error("table {table}: {message}")]
    Encode { table: String, message: String },

    /// A local file outside the store.
    #[error("{}: {message}", path.display())]
    File { path: PathBuf, message: String },

    /// A named thing (tag, stage) does not exist or already exists.
    #[error("{0}")]
    Usage(String),
}

pub type Result<T, E = PipelineError> = std::result::Result<T, E>;

impl PipelineError {
    pub fn store(path: impl Into<String>, e: impl std::fmt::Display) -> Self {
        PipelineError::Store {
            path: path.into(),
            message: e.to_string(),
        }
    }

    /// True for errors that come from the user's input (exit code 2), not from running.
    pub fn is_usage(&self) -> bool {
        matches!(
            self,
            PipelineError::Recipe { .. } | PipelineError::Dag(_) | PipelineError::Usage(_)
        )
    }
}

/// The error a stage returns for a whole shard (per-item problems are rejects, not errors).
/// Stages keep their own typed errors and hand them over with `caused_by` (or `?`, for the
/// Arrow and batch errors every stage meets), so the cause's chain survives to the binary.
#[derive(Debug, thiserror::Error)]
pub enum StageError {
    /// A problem the stage describes itself.
    #[error("{0}")]
    Message(String),
    /// A typed error from the stage's machinery or a library, with its source chain.
    #[error(transparent)]
    Cause(Box<dyn std::error::Error + Send + Sync + 'static>),
}

impl From<graspforge_schemas::BatchError> for StageError {
    fn from(e: graspforge_schemas::BatchError) -> Self {
        StageError::caused_by(e)
    }
}

impl From<arrow_schema::ArrowError> for StageError {
    fn from(e: arrow_schema::ArrowError) -> Self {
        StageError::caused_by(e)
    }
}

impl StageError {
    pub fn new(message: impl Into<String>) -> Self {
        StageError::Message(message.into())
    }
    /// Wrap a typed error, keeping it as the source.
    pub fn caused_by(e: impl std::error::Error + Send + Sync + 'static) -> Self {
        StageError::Cause(Box::new(e))
    }
}

/// The message of a caught panic (`std::panic::catch_unwind`'s payload), or "panic".
pub fn panic_message(payload: &(dyn std::any::Any + Send)) -> String {
    payload
        .downcast_ref::<String>()
        .cloned()
        .or_else(|| payload.downcast_ref::<&str>().map(|s| s.to_string()))
        .unwrap_or_else(|| "panic".into())
}
