//! 2DJE: the mean pixel distance between projected body joints and OpenPose keypoints
//! (docs/method.md §8.1).
//!
//! Joint set: the 25 OpenPose BODY_25 keypoints, each taken from the SMPL-X joint that the
//! fitting's joint mapper uses ([`SMPLX_TO_OPENPOSE_BODY25`]; smplx joint layout, 55–65 are the
//! extra vertex joints: nose, eyes, ears, toes, heels). By default the three keypoints the fitting
//! ignores, Neck (1), RHip (9) and LHip (12), are left out ([`OPENPOSE_IGNORED_JOINTS`]), and a
//! keypoint counts when its confidence is strictly above the threshold (default 0: every detected
//! keypoint). 2DJE pools all valid (frame, joint) pairs: the mean over them, not a mean of per-frame means.

use serde::{Deserialize, Serialize};

use crate::array::Track;
use crate::error::{MetricsError, Result, check_finite, check_finite_param, check_len};

/// For each OpenPose BODY_25 keypoint, the index of the SMPL-X joint it is compared with.
pub const SMPLX_TO_OPENPOSE_BODY25: [usize; 25] = [
    55, 12, 17, 19, 21, 16, 18, 20, 0, 2, 5, 8, 1, 4, 7, 56, 57, 58, 59, 60, 61, 62, 63, 64, 65,
];

/// OpenPose BODY_25 keypoint names in order.
pub const OPENPOSE_BODY25_NAMES: [&str; 25] = [
    "Nose",
    "Neck",
    "RShoulder",
    "RElbow",
    "RWrist",
    "LShoulder",
    "LElbow",
    "LWrist",
    "MidHip",
    "RHip",
    "RKnee",
    "RAnkle",
    "LHip",
    "LKnee",
    "LAnkle",
    "REye",
    "LEye",
    "REar",
    "LEar",
    "LBigToe",
    "LSmallToe",
    "LHeel",
    "RBigToe",
    "RSmallToe",
    "RHeel",
];

/// BODY_25 keypoints the LEMO/PROX fitting gives weight 0 (Neck, RHip, LHip): left out of 2DJE by default.
pub const OPENPOSE_IGNORED_JOINTS: [usize; 3] = [1, 9, 12];

/// 2DJE settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct JointError2dConfig {
    /// A keypoint counts when its confidence is > this.
    pub confidence_threshold: f64,
    /// Keypoint indices (in the keypoint array) never counted.
    pub ignore: Vec<usize>,
}

impl Default for JointError2dConfig {
    fn default() -> Self {
        JointError2dConfig {
            confidence_threshold: 0.0,
            ignore: OPENPOSE_IGNORED_JOINTS.to_vec(),
        }
    }
}

/// The 2D joint error.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct JointError2d {
    /// Mean pixel distance over all valid (frame, joint) pairs; None when no keypoint is valid.
    pub mean_px: Option<f64>,
    /// Number of valid (frame, joint) pairs.
    pub valid: usize,
    /// Per-joint mean pixel distance (None for joints never valid).
    pub per_joint_px: Vec<Option<f64>>,
}

/// Picks the points `indices` of every frame: `[T, J, D]` → `[T, indices.len(), D]`, e.g. SMPL-X
/// joints → BODY_25 with [`SMPLX_TO_OPENPOSE_BODY25`]. Returns the new shape and data.
pub fn select_points(track: &Track<'_>, indices: &[usize]) -> Result<([usize; 3], Vec<f64>)> {
    if let Some(&bad) = indices.iter().find(|&&i| i >= track.points()) {
        return Err(MetricsError::IndexOutOfRange {
            input: track.name().to_string(),
            index: bad,
            bound: track.points(),
        });
    }
    let mut out = Vec::with_capacity(track.frames() * indices.len() * track.dim());
    for t in 0..track.frames() {
        for &j in indices {
            out.extend_from_slice(track.at(t, j));
        }
    }
    Ok(([track.frames(), indices.len(), track.dim()], out))
}

/// 2DJE between `projected` joints and `keypoints` (both `[T, J, 2]` pixels) with `confidence` `[T, J]`.
pub fn joint_error_2d(
    projected: &Track<'_>,
    keypoints: &Track<'_>,
    confidence: &[f64],
    cfg: &JointError2dConfig,
) -> Result<JointError2d> {
    for t in [projected, keypoints] {
        if t.dim() != 2 {
            return Err(MetricsError::ShapeMismatch {
                input: t.name().to_string(),
                expected: "[T, J, 2]".into(),
                found: t.shape().to_vec(),
            });
        }
    }
    projected.check_same_shape(keypoints)?;
    let (frames, joints) = (projected.frames(), projected.points());
    check_len("confidence", confidence.len(), &[frames, joints])?;
    check_finite("confidence", confidence)?;
    check_finite_param("confidence_threshold", cfg.confidence_threshold)?;
    if let Some(&bad) = cfg.ignore.iter().find(|&&i| i >= joints) {
        return Err(MetricsError::IndexOutOfRange {
            input: "ignore".into(),
            index: bad,
            bound: joints,
        });
    }
    let mut use_joint = vec![true; joints];
    for &i in &cfg.ignore {
        use_joint[i] = false;
    }
    let mut sum = vec![0.0; joints];
    let mut count = vec![0usize; joints];
    for t in 0..frames {
        for j in (0..joints).filter(|&j| use_joint[j]) {
            if confidence[t * joints + j] > cfg.confidence_threshold {
                let (p, k) = (projected.at(t, j), keypoints.at(t, j));
                sum[j] += ((p[0] - k[0]).powi(2) + (p[1] - k[1]).powi(2)).sqrt();
                count[j] += 1;
            }
        }
    }
    let valid: usize = count.iter().sum();
    let total: f64 = sum.iter().sum();
    Ok(JointError2d {
        mean_px: (valid > 0).then(|| total / valid as f64),
        valid,
        per_joint_px: sum
            .iter()
            .zip(&count)
            .map(|(s, &c)| (c > 0).then(|| s / c as f64))
            .collect(),
    })
}
