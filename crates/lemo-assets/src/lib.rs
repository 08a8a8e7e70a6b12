//! Asset tools of the project, kept out of the libraries' dependencies: how the open marker,
//! foot and contact vertex sets of the Anny body ([`anny`]) and the shipped motion clips
//! (`make_fixtures`) were made. Nothing at run time needs this crate; it documents and
//! reproduces `fixtures/anny/` and `fixtures/motion/`.
//!
//! ```
//! use lemo_assets::anny::{MeshBody, marker_defs, place_markers};
//! let npz = concat!(env!("CARGO_MANIFEST_DIR"), "/../../fixtures/anny/anny_smplx55_tpose.npz");
//! let body = MeshBody::from_smplx_npz(npz.as_ref())?;
//! let markers = place_markers(&body, &marker_defs())?;
//! assert_eq!(markers.len(), 81);
//! # Ok::<(), lemo_assets::AssetError>(())
//! ```

use std::path::PathBuf;

pub mod anny;

/// Errors of the asset tools; each names the file or the asset.
#[derive(Debug, thiserror::Error)]
pub enum AssetError {
    #[error(transparent)]
    Io(#[from] lemo_io::IoError),
    #[error("{path}: cannot read: {source}")]
    Read {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{path}: key `{key}`: {message}")]
    BadValue {
        path: PathBuf,
        key: String,
        message: String,
    },
    #[error("{path}: JSON: {message}")]
    Json { path: PathBuf, message: String },
    #[error("{what}: {message}")]
    Invalid { what: String, message: String },
}

pub type Result<T, E = AssetError> = std::result::Result<T, E>;

pub(crate) fn invalid(what: impl Into<String>, message: impl Into<String>) -> AssetError {
    AssetError::Invalid {
        what: what.into(),
        message: message.into(),
    }
}
