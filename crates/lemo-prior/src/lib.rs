//! LEMO's learned motion priors in tch (libtorch), with LEMO's parameter names so that the published
//! weights load one to one (see `docs/priors.md` and docs/method.md §4):
//!
//! * [`nets::SmoothPrior`]: the motion smoothness prior (`AE_sep.Enc`/`Dec`, no down-sampling) and the
//!   `E_smooth` energy ([`energy::SmoothEnergy`]);
//! * [`nets::InfillAe`]: the contact-aware motion infilling prior (`AE.AE`, 4 input channels);
//! * [`nets::VPoserV1`]: the VPoser v1.0 pose prior (32-d latent → SMPL-X body pose);
//! * [`checkpoint`]: safetensors / `.npz` weight files with a precise mismatch report;
//! * [`train`]: LEMO's training recipes (docs/method.md §4.4), seeded, resumable, with atomic checkpoints.
//!
//! ```
//! use lemo_prior::energy::SmoothEnergy;
//! use tch::{Device, Kind, Tensor};
//! let lemo = std::path::Path::new("../../fixtures/lemo");
//! let prior = SmoothEnergy::load(
//!     &[lemo.join("smooth_prior/Enc_last_model.safetensors")],
//!     &lemo.join("preprocess_stats/preprocess_stats_smooth_withHand_global_markers.npz"),
//!     Device::Cpu,
//! )?;
//! // 30 frames of 81 markers walking along x, and the pelvis and hips of every frame
//! let t = Tensor::arange(30, (Kind::Float, Device::Cpu)).reshape([30, 1, 1]) * 0.02;
//! let x = Tensor::from_slice(&[1.0f32, 0.0, 0.0]).reshape([1, 1, 3]);
//! let markers = Tensor::rand([1, 81, 3], (Kind::Float, Device::Cpu)) * 0.4 + &t * &x;
//! let hips = Tensor::from_slice(&[0.0f32, 0.0, 1.0, 0.1, 0.0, 0.9, -0.1, 0.0, 0.9]).reshape([1, 3, 3]);
//! let e = prior.energy(&markers, &(hips + &t * &x))?.double_value(&[]);
//! assert!(e.is_finite() && e >= 0.0);
//! # Ok::<(), lemo_prior::PriorError>(())
//! ```

pub mod checkpoint;
pub mod energy;
pub mod eval;
pub mod nets;

pub mod amass;
pub mod dataset;
pub mod shards;
pub mod train;

use std::path::PathBuf;

/// Errors of this crate.
#[derive(Debug, thiserror::Error)]
pub enum PriorError {
    #[error(transparent)]
    Io(#[from] lemo_io::IoError),
    #[error(transparent)]
    Body(#[from] lemo_body::BodyError),
    #[error(transparent)]
    Motion(#[from] lemo_motion::MotionError),
    #[error(transparent)]
    Metrics(#[from] lemo_metrics::MetricsError),
    /// The weight file does not fit the network: every missing, mis-shaped and unexpected tensor is listed.
    #[error("{path}: weights do not fit the {net} network: {}", mismatch_summary(.missing, .mis_shaped, .unexpected))]
    WeightMismatch {
        path: PathBuf,
        net: String,
        missing: Vec<String>,
        /// (name, expected shape, shape in the file)
        mis_shaped: Vec<(String, Vec<i64>, Vec<i64>)>,
        unexpected: Vec<String>,
    },
    #[error("{path}: {message}")]
    Checkpoint { path: PathBuf, message: String },
    /// An input tensor or array has the wrong shape.
    #[error("{what}: expected shape {expected}, found {found:?}")]
    InputShape {
        what: String,
        expected: String,
        found: Vec<i64>,
    },
    #[error("{what}: {message}")]
    Invalid { what: String, message: String },
    #[error(
        "training stopped: the {which} loss is {value} at step {step}; the last good checkpoint is {checkpoint}"
    )]
    NonFiniteLoss {
        which: String,
        value: f64,
        step: u64,
        checkpoint: String,
    },
    /// A fresh training run was pointed at a folder that holds an earlier run's files.
    #[error(
        "{path} is from an earlier run: continue it with --resume, start over with --replace (deletes it), or choose another --out"
    )]
    RunInUse { path: PathBuf },
    #[error("torch: {0}")]
    Torch(#[from] tch::TchError),
}

pub type Result<T, E = PriorError> = std::result::Result<T, E>;

fn mismatch_summary(
    missing: &[String],
    mis_shaped: &[(String, Vec<i64>, Vec<i64>)],
    unexpected: &[String],
) -> String {
    let mut parts = Vec::new();
    if !missing.is_empty() {
        parts.push(format!(
            "missing {} tensor(s): {}",
            missing.len(),
            missing.join(", ")
        ));
    }
    if !mis_shaped.is_empty() {
        let items: Vec<String> = mis_shaped
            .iter()
            .map(|(n, e, f)| format!("{n} (expected {e:?}, found {f:?})"))
            .collect();
        parts.push(format!(
            "mis-shaped {} tensor(s): {}",
            items.len(),
            items.join(", ")
        ));
    }
    if !unexpected.is_empty() {
        parts.push(format!(
            "unexpected {} tensor(s): {}",
            unexpected.len(),
            unexpected.join(", ")
        ));
    }
    parts.join("; ")
}

/// Checks that `t` has `dims.len()` dimensions and the given sizes (`None` = any size).
pub(crate) fn check_shape(t: &tch::Tensor, what: &str, dims: &[Option<i64>]) -> Result<()> {
    let size = t.size();
    let ok = size.len() == dims.len()
        && size
            .iter()
            .zip(dims)
            .all(|(s, d)| d.is_none_or(|d| *s == d));
    if ok {
        Ok(())
    } else {
        let expected: Vec<String> = dims
            .iter()
            .map(|d| d.map_or("_".to_string(), |d| d.to_string()))
            .collect();
        Err(PriorError::InputShape {
            what: what.to_string(),
            expected: format!("[{}]", expected.join(", ")),
            found: size,
        })
    }
}
