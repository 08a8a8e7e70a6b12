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
}

impl FitError {
    /// Attaches the configuration file to a field error.
    pub fn in_file(self, path: &Path) -> FitError {
        match self {
            FitError::Config { field, message } => FitError::ConfigFile { path: path.to_path_buf(), message: format!("field `{field}`: {message}") },
            other => other,
        }
    }
}

pub type Result<T, E = FitError> = std::result::Result<T, E>;
