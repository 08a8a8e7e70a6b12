use std::path::PathBuf;

/// Errors of the body-model crate.
#[derive(Debug, thiserror::Error)]
pub enum BodyError {
    #[error(transparent)]
    Io(#[from] lemo_io::IoError),
    #[error(
        "{path}: SMPL-X .pkl files are not read directly; convert it once with \
         `cargo xtask convert-model {path} OUT.npz` and load the .npz"
    )]
    PickleModel { path: PathBuf },
    #[error("{path}: unsupported model file extension (expected .npz)")]
    UnsupportedExtension { path: PathBuf },
    #[error("{path}: key `{key}`: {message}")]
    InvalidModel {
        path: PathBuf,
        key: String,
        message: String,
    },
    #[error("parameter `{name}` has shape {found:?}, expected {expected}")]
    ParamShape {
        name: String,
        expected: String,
        found: Vec<i64>,
    },
    #[error("parameter `{name}` holds NaN or infinite values")]
    ParamNonFinite { name: String },
    #[error("parameters have inconsistent batch sizes: {details}")]
    BatchMismatch { details: String },
    #[error(
        "{path}: marker `{marker}` has vertex id {id}, but the model has {num_vertices} vertices"
    )]
    MarkerOutOfRange {
        path: PathBuf,
        marker: String,
        id: i64,
        num_vertices: usize,
    },
    #[error("{path}: {message}")]
    MarkerFormat { path: PathBuf, message: String },
    #[error("{what}: {message}")]
    Config { what: String, message: String },
}

pub type Result<T, E = BodyError> = std::result::Result<T, E>;
