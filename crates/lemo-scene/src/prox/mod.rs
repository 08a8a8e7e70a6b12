//! PROX recordings: camera, cam2world, the Kinect calibration, depth images and person masks,
//! the person point cloud, OpenPose keypoints, the SMPL-X → OpenPose mapping, per-frame PROX-D
//! fits, LEMO's occlusion rule and the recording folder layout.

pub mod camera;
pub mod fits;
pub mod images;
pub mod joint_map;
pub mod kinect;
pub mod occlusion;
pub mod openpose;
pub mod recording;
pub mod scan;

pub use camera::{CamToWorld, Intrinsics};
pub use fits::ProxFit;
pub use images::{DepthImage, PersonMask};
pub use joint_map::JointMapper;
pub use kinect::{Distortion, KinectCalibration, OpenCvCamera, Sensor, SensorCalibration};
pub use lemo_body::MarkerMask;
pub use occlusion::{marker_mask, marker_visibility, render_scene_depth};
pub use openpose::{KeypointFrame, Keypoints};
pub use recording::{KinectDepth, ProxLayout, ProxRecording};
pub use scan::{PersonScan, PersonScanner, person_scan};
