//! Motion data for LEMO.
//!
//! * [`skeleton`]: a joint-hierarchy motion (rest offsets, per-frame local rotations) with forward
//!   kinematics in f64, read from BVH ([`bvh`]) or ASF/AMC ([`asf`]) mocap files.
//! * [`sequence`]: [`SmplxMotion`], SMPL-X parameters per frame with fps, gender, betas and an
//!   explicit [`UpAxis`]; [`amass`] reads both AMASS flavours and writes the SMPL-X G flavour.
//! * [`clips`]: LEMO's 30 fps, 120-frame clip extraction, resampling and the AMASS train/test split.
//! * [`repr`]: LEMO's clip representations (`global_markers`, `local_markers_4chan`), their inverse,
//!   normalisation statistics and occlusion masks.
//! * [`posed`]: motions posed on a body model (`lemo-body`): markers, pelvis, frame-0 hips.
//! * [`retarget`]: CMU 31-joint skeleton → SMPL-X body joints.
//!
//! ```
//! use lemo_motion::{amass, clips};
//! let walk = amass::read_amass("../../fixtures/motion/cmu_131_02_walk.npz".as_ref())?;
//! assert_eq!(walk.fps, 30.0);
//! let four_second_clips = clips::lemo_clips(&walk)?;
//! assert!(four_second_clips.iter().all(|c| c.num_frames() == clips::CLIP_FRAMES));
//! # Ok::<(), lemo_motion::MotionError>(())
//! ```

pub mod amass;
pub mod asf;
pub mod bvh;
pub mod clips;
pub mod posed;
pub mod repr;
pub mod retarget;
pub mod sequence;
pub mod skeleton;

use std::path::PathBuf;

pub use sequence::{Gender, SmplxMotion, UpAxis};
pub use skeleton::{Joint, Skeleton, SkeletonMotion};

/// Errors of the motion crate. Every variant names the file (or the argument) and the place.
#[derive(Debug, thiserror::Error)]
pub enum MotionError {
    #[error(transparent)]
    Io(#[from] lemo_io::IoError),
    #[error("{path}: cannot read: {source}")]
    Read {
        path: PathBuf,
        source: std::io::Error,
    },
    /// A text mocap file (BVH, ASF, AMC) is malformed at `line` (1-based).
    #[error("{path}:{line}: {message}")]
    Parse {
        path: PathBuf,
        line: usize,
        message: String,
    },
    /// An `.npz` file is none of the supported AMASS flavours.
    #[error(
        "{path}: not an AMASS file of a known flavour (SMPL+H G needs poses [N,156], trans, betas, gender, mocap_framerate; SMPL-X G needs root_orient, pose_body, pose_hand, pose_jaw, pose_eye, trans, betas, gender, mocap_frame_rate); keys found: {found}"
    )]
    UnknownFlavour { path: PathBuf, found: String },
    #[error("{path}: key `{key}`: {message}")]
    BadValue {
        path: PathBuf,
        key: String,
        message: String,
    },
    /// A frame rate outside [`amass::MIN_FPS`, `amass::MAX_FPS`] (zero, negative, not finite, or
    /// absurd).
    #[error("{what}: frame rate {fps} is not a finite rate between 1 and 10000 fps")]
    BadFps { what: String, fps: f64 },
    /// An argument of a function has the wrong shape or content.
    #[error("{what}: {message}")]
    Invalid { what: String, message: String },
    #[error("{what}: expected {expected}, found {found}")]
    Shape {
        what: String,
        expected: String,
        found: String,
    },
    /// Joint names that a retargeting map needs are absent from the skeleton.
    #[error(
        "{what}: skeleton lacks joint(s) {missing:?} needed by the {map} name map (joints present: {present})"
    )]
    UnknownJoints {
        what: String,
        map: String,
        missing: Vec<String>,
        present: String,
    },
    #[error("{path}: JSON: {message}")]
    Json { path: PathBuf, message: String },
}

pub type Result<T, E = MotionError> = std::result::Result<T, E>;

pub(crate) fn invalid(what: impl Into<String>, message: impl Into<String>) -> MotionError {
    MotionError::Invalid {
        what: what.into(),
        message: message.into(),
    }
}
