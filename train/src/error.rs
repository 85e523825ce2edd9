use thiserror::Error;

#[derive(Debug, Error)]
pub enum TrainError {
    /// A scene's data cannot make a training example (named scene and what is missing).
    #[error("scene {scene}: {message}")]
    Example { scene: String, message: String },
    /// A configuration that cannot build a network.
    #[error("network config: {0}")]
    Config(String),
    /// A checkpoint that does not fit the network.
    #[error("checkpoint: {0}")]
    Checkpoint(String),
}
