//! Metrics for motion capture and fitting, as LEMO reports them and later work adds:
//! PSKL (power-spectrum KL of accelerations), non-collision, 2D joint error, MPJPE / PA-MPJPE,
//! visible/occluded marker and joint errors, acceleration error, jitter, foot skating, ground
//! penetration and contact precision/recall (tables and plots of them: `lemo-eval`).
//!
//! All inputs are flat row-major `f64` slices with an explicit shape, wrapped in the checked views
//! [`Track`] (`[T, J, D]`) and [`Sequences`] (`[N, T, M, 3]`). Positions are in metres, image points
//! in pixels, rates in frames per second. Definitions, conventions and constants: docs/metrics.md.//!
//! ```
//! use lemo_metrics::{Track, mpjpe};
//! // two frames of one joint, the prediction 3 cm to the side
//! let gt = [0.0, 0.0, 1.0, 0.1, 0.0, 1.0];
//! let pred = [0.03, 0.0, 1.0, 0.13, 0.0, 1.0];
//! let e = mpjpe(&Track::new("pred", &pred, &[2, 1, 3], 3)?, &Track::new("gt", &gt, &[2, 1, 3], 3)?)?;
//! assert!((e.mean_m - 0.03).abs() < 1e-12);
//! # Ok::<(), lemo_metrics::MetricsError>(())
//! ```

pub mod array;
pub mod collision;
pub mod dynamics;
pub mod error;
pub mod ground;
pub mod keypoints2d;
pub mod position;
pub mod pskl;

pub use array::{Sample, Sequences, Track};
pub use collision::{NonCollision, NonCollisionAccumulator, non_collision, non_collision_with};
pub use dynamics::{SeriesStat, acceleration, acceleration_error, jitter, mean_acceleration};
pub use error::{MetricsError, Result};
pub use ground::{
    ContactScores, GroundPenetration, Skating, SkatingComparison, SkatingConfig, SkatingDefinition,
    UpAxis, contact_labels_from_motion, contact_scores, foot_skating, foot_skating_vs_gt,
    ground_penetration,
};
pub use keypoints2d::{
    JointError2d, JointError2dConfig, OPENPOSE_BODY25_NAMES, OPENPOSE_IGNORED_JOINTS,
    SMPLX_TO_OPENPOSE_BODY25, joint_error_2d, select_points,
};
pub use position::{
    CameraAxisError, PositionError, Similarity, SplitError, camera_axis_error, mpjpe, pa_mpjpe,
    procrustes, split_position_error,
};
pub use pskl::{
    DEFAULT_PSKL_EPS, PowerSpectrum, PsklConfig, PsklResult, kl_divergence, mean_power_spectrum,
    pskl,
};
