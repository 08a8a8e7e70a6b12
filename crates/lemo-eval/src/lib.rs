//! Evaluation, between a motion on disk and a report: loading and posing motions
//! ([`motion`]), the metrics of a motion against ground truth and against a recording
//! ([`metrics`], [`recording`]), one report type ([`Metrics`], the JSON schema shared by
//! `lemo eval`, `lemo fit` and the experiments), and markdown and PNG reports ([`table`],
//! [`plot`], [`report`]). The metric definitions themselves are `lemo-metrics`'.
//!
//! ```
//! use lemo_eval::{EvalMotion, EvalOptions, LoadContext, evaluate};
//! use lemo_body::{BodyModel, LoadOptions};
//! let fixtures = concat!(env!("CARGO_MANIFEST_DIR"), "/../../fixtures");
//! let model = BodyModel::load(
//!     format!("{fixtures}/anny/anny_smplx55_tpose.npz"),
//!     &LoadOptions { flat_hand_mean: true, ..LoadOptions::default() },
//! )?;
//! let ctx = LoadContext { model: Some(&model), ..LoadContext::default() };
//! // a fit would be `pred`; a motion against itself has zero error
//! let clip = format!("{fixtures}/motion/cmu_131_02_walk.npz");
//! let pred = EvalMotion::load(clip.as_ref(), &ctx)?;
//! let gt = EvalMotion::load(clip.as_ref(), &ctx)?;
//! let m = evaluate(&pred, &gt, &EvalOptions::default())?;
//! assert!(m.joints.mpjpe_mm < 1e-6);
//! # Ok::<(), lemo_eval::EvalError>(())
//! ```

use std::path::PathBuf;

pub mod finite;
pub mod metrics;
pub mod motion;
pub mod pictures;
pub mod plot;
pub mod points;
pub mod recording;
pub mod reference;
pub mod report;
pub mod table;
pub mod views;

pub use metrics::{EvalOptions, Metrics, PointMetrics, evaluate};
pub use motion::{EvalMotion, LoadContext};
pub use points::PointArray;
pub use reference::GroundTruth;

/// Errors of evaluation; every variant names the file, the input or the report involved.
#[derive(Debug, thiserror::Error)]
pub enum EvalError {
    #[error(transparent)]
    Io(#[from] lemo_io::IoError),
    #[error(transparent)]
    Body(#[from] lemo_body::BodyError),
    #[error(transparent)]
    Motion(#[from] lemo_motion::MotionError),
    #[error(transparent)]
    Scene(#[from] lemo_scene::SceneError),
    #[error(transparent)]
    Metrics(#[from] lemo_metrics::MetricsError),
    #[error(transparent)]
    Render(#[from] lemo_render::RenderError),
    #[error("torch: {0}")]
    Torch(#[from] tch::TchError),
    /// An input file holds something other than what is expected.
    #[error("{path}: {message}")]
    Input { path: PathBuf, message: String },
    /// A report or plot could not be written.
    #[error("report {path}: {message}")]
    Report { path: PathBuf, message: String },
    #[error("{what}: {message}")]
    Invalid { what: String, message: String },
}

pub type Result<T, E = EvalError> = std::result::Result<T, E>;

pub(crate) fn input_err(path: &std::path::Path, message: impl Into<String>) -> EvalError {
    EvalError::Input {
        path: path.to_path_buf(),
        message: message.into(),
    }
}

pub(crate) fn invalid(what: impl Into<String>, message: impl Into<String>) -> EvalError {
    EvalError::Invalid {
        what: what.into(),
        message: message.into(),
    }
}
