use thiserror::Error;

#[derive(Debug, Error)]
pub enum EvalError {
    /// A cloud file that cannot be used: the file, and the field or element at fault.
    #[error("{file}: {message}")]
    Input { file: String, message: String },
    /// The trained model does not load or fit.
    #[error(transparent)]
    Model(#[from] graspforge_train::TrainError),
    /// A gripper that the point-cloud check cannot use.
    #[error("gripper {gripper}: {message}")]
    Gripper { gripper: String, message: String },
}

impl EvalError {
    pub fn input(file: &str, message: impl Into<String>) -> Self {
        EvalError::Input {
            file: file.to_string(),
            message: message.into(),
        }
    }
}
