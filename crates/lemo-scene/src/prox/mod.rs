//! PROX recordings: camera, cam2world, OpenPose keypoints, the SMPL-X → OpenPose mapping,
//! per-frame PROX-D fits and the recording folder layout.

pub mod camera;
pub mod fits;
pub mod joint_map;
pub mod openpose;
pub mod recording;

pub use camera::{CamToWorld, Intrinsics};
pub use fits::ProxFit;
pub use joint_map::JointMapper;
pub use lemo_body::MarkerMask;
pub use openpose::{KeypointFrame, Keypoints};
pub use recording::{ProxLayout, ProxRecording};
