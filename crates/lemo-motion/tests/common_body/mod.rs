// Evaluates LEMO clips of SMPL-X motions on a body model with lemo-body (shared by a test and the
// benchmark example; included with `#[path]`/`mod`).
#![allow(dead_code)]

use std::path::Path;

use lemo_body::{BodyModel, LoadOptions, MarkerSet};
use lemo_motion::SmplxMotion;
use tch::{Device, Kind};

pub use lemo_motion::posed::PosedClip as ClipBody;

pub fn load_model(path: &Path) -> BodyModel {
    let opts = LoadOptions {
        kind: Kind::Double,
        device: Device::Cpu,
        num_betas: Some(10),
        num_expression: None,
        hand_pca: None,
        flat_hand_mean: true,
    };
    BodyModel::load(path, &opts).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

/// Poses the body for every frame of `clip` and reads the markers of `set`.
pub fn clip_body(model: &BodyModel, set: &MarkerSet, clip: &SmplxMotion) -> ClipBody {
    lemo_motion::posed::pose_motion(model, set, clip).expect("posing the clip")
}
