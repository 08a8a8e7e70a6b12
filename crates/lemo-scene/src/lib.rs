//! Scenes and scene–body interaction for LEMO.
//!
//! * [`sdf`]: the PROX signed-distance grid (`<scene>.json` + `<scene>_sdf.npy`), a pure-Rust
//!   trilinear sampler and a differentiable tch sampler with the convention of torch
//!   `grid_sample(align_corners=True, padding_mode="border")`.
//! * [`mesh`]: triangle meshes, PLY (ascii / binary) and OBJ readers and writers, manifold checks.
//! * [`bvh`]: a bounding-volume hierarchy for closest-point queries and ray casts.
//! * [`mesh_sdf`]: an exact signed-distance grid from a triangle mesh (multithreaded).
//! * [`scenes`]: synthetic scenes (floor, boxes, chair, sofa) as meshes and grids.
//! * [`losses`]: scene penetration, PROX contact, LEMO friction, contact-aware foot term and the
//!   heuristic foot baseline (appendix Eq. 14), all differentiable.
//! * [`prox`]: PROX recordings: camera, cam2world, OpenPose keypoints, the SMPL-X → OpenPose joint
//!   mapping, per-frame fits, and a reader of the recording layout.
//!
//! Conventions: the world frame is z-up, metres. SDF values are negative inside geometry.//!
//! ```
//! use lemo_scene::scenes::{Layout, SyntheticScene};
//! let scene = SyntheticScene::build("counter", &Layout::default())?;
//! let grid = scene.sdf_grid(48, 0.5)?;
//! // negative inside geometry (the counter stands 1.6 m in front of the area), positive outside
//! assert!(grid.sample([0.0, 0.0, 1.5]) > 0.0);
//! assert!(grid.sample([0.0, -1.6, 0.2]) < 0.0);
//! # Ok::<(), lemo_scene::SceneError>(())
//! ```

use std::path::PathBuf;

pub mod bvh;
pub mod kdtree;
pub mod losses;
pub mod mesh;
pub mod mesh_sdf;
pub mod prox;
pub mod scenes;
pub mod sdf;
pub mod segments;

pub use mesh::{MeshReport, TriMesh};
pub use sdf::{SdfGrid, SdfTensor};

/// Errors of this crate. Variants name the file (and line, key or field) involved.
#[derive(Debug, thiserror::Error)]
pub enum SceneError {
    #[error(transparent)]
    Npy(#[from] lemo_io::IoError),
    #[error(transparent)]
    Body(#[from] lemo_body::BodyError),
    #[error("{path}: {source}")]
    File {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{path}: invalid JSON: {message}")]
    Json { path: PathBuf, message: String },
    #[error("{path}: field `{field}`: {message}")]
    Field {
        path: PathBuf,
        field: String,
        message: String,
    },
    #[error(
        "SDF grid dimensions disagree: {json} says dim {json_dims:?} ({json_count} values) but {npy} holds shape {npy_shape:?}"
    )]
    DimMismatch {
        json: PathBuf,
        npy: PathBuf,
        json_dims: [usize; 3],
        json_count: usize,
        npy_shape: Vec<usize>,
    },
    #[error("{path}:{line}: {message}")]
    Parse {
        path: PathBuf,
        line: usize,
        message: String,
    },
    #[error("{path}: missing {what}")]
    Missing { path: PathBuf, what: String },
    #[error("{what}: {message}")]
    Invalid { what: String, message: String },
    #[error("shape mismatch in {what}: expected {expected}, found {found:?}")]
    Shape {
        what: String,
        expected: String,
        found: Vec<i64>,
    },
    #[error("torch: {0}")]
    Torch(#[from] tch::TchError),
    #[error(transparent)]
    Render(#[from] lemo_render::RenderError),
    #[error("{path}: {message}")]
    Image { path: PathBuf, message: String },
}

pub type Result<T, E = SceneError> = std::result::Result<T, E>;

pub(crate) fn invalid(what: impl Into<String>, message: impl Into<String>) -> SceneError {
    SceneError::Invalid {
        what: what.into(),
        message: message.into(),
    }
}

pub(crate) fn read_text(path: &std::path::Path) -> Result<String> {
    std::fs::read_to_string(path).map_err(|source| SceneError::File {
        path: path.to_path_buf(),
        source,
    })
}

pub(crate) fn read_json(path: &std::path::Path) -> Result<serde_json::Value> {
    let text = read_text(path)?;
    serde_json::from_str(&text).map_err(|e| SceneError::Json {
        path: path.to_path_buf(),
        message: e.to_string(),
    })
}

pub(crate) fn write_json(path: &std::path::Path, value: &serde_json::Value) -> Result<()> {
    let text = serde_json::to_string_pretty(value).map_err(|e| SceneError::Json {
        path: path.to_path_buf(),
        message: e.to_string(),
    })?;
    Ok(lemo_io::write_atomic_bytes(path, text.as_bytes())?)
}
