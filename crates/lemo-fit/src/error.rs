use std::path::{Path, PathBuf};

/// Errors of the fitting crate.
#[derive(Debug, thiserror::Error)]
pub enum FitError {
    #[error("{what} is not finite ({value})")]
    NonFinite { what: String, value: f64 },
    #[error("configuration field `{field}`: {message}")]
    Config { field: String, message: String },
    #[error("{path}: {message}")]
    ConfigFile { path: PathBuf, message: String },
    /// Fitting inputs that do not fit together (a recording, a body model, prior weights).
    #[error("{path}: {message}")]
    Input { path: PathBuf, message: String },
    /// A result folder written by another configuration or recording (`--resume`).
    #[error("{path}: {message}")]
    Resume { path: PathBuf, message: String },
    #[error(transparent)]
    Body(#[from] lemo_body::BodyError),
    #[error(transparent)]
    Scene(#[from] lemo_scene::SceneError),
    #[error(transparent)]
    Prior(#[from] lemo_prior::PriorError),
    #[error(transparent)]
    Motion(#[from] lemo_motion::MotionError),
    #[error(transparent)]
    Io(#[from] lemo_io::IoError),
    #[error(transparent)]
    Eval(#[from] lemo_eval::EvalError),
    /// The visibility z-buffer (a body with non-finite vertices, a bad camera).
    #[error("rendering: {0}")]
    Render(#[from] lemo_render::RenderError),
    /// A result file could not be serialised.
    #[error("{path}: {message}")]
    Json { path: PathBuf, message: String },
    #[error("libtorch: {0}")]
    Tch(#[from] tch::TchError),
}

impl FitError {
    /// Attaches the configuration file to a field error.
    pub fn in_file(self, path: &Path) -> FitError {
        match self {
            FitError::Config { field, message } => FitError::ConfigFile {
                path: path.to_path_buf(),
                message: format!("field `{field}`: {message}"),
            },
            other => other,
        }
    }
}

pub(crate) fn input_err(path: &Path, message: impl Into<String>) -> FitError {
    FitError::Input {
        path: path.to_path_buf(),
        message: message.into(),
    }
}

pub type Result<T, E = FitError> = std::result::Result<T, E>;
