// Evaluates LEMO clips of SMPL-X motions on a body model with lemo-body (shared by a test and the
// benchmark example; included with `#[path]`/`mod`).
#![allow(dead_code)]

use std::path::Path;

use glam::DVec3;
use lemo_body::{BodyModel, BodyParams, LoadOptions, MarkerSet};
use lemo_motion::SmplxMotion;
use lemo_motion::repr::Points;
use tch::{Device, Kind, Tensor};

/// Markers [T, K, 3], pelvis [T] and the frame-0 hips of one clip (Z-up world).
#[derive(Debug)]
pub struct ClipBody {
    pub markers: Points,
    pub pelvis: Vec<DVec3>,
    pub hips0: [DVec3; 2],
}

pub fn load_model(path: &Path) -> BodyModel {
    let opts = LoadOptions { kind: Kind::Double, device: Device::Cpu, num_betas: Some(10), num_expression: None, hand_pca: None, flat_hand_mean: true };
    BodyModel::load(path, &opts).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

fn t(v: &[f64], w: i64) -> Tensor {
    Tensor::from_slice(v).to_kind(Kind::Double).reshape([-1, w])
}

/// Poses the body for every frame of `clip` and reads the markers of `set`.
pub fn clip_body(model: &BodyModel, set: &MarkerSet, clip: &SmplxMotion) -> ClipBody {
    let n = clip.num_frames();
    let betas: Vec<f64> = (0..10).map(|i| clip.betas.get(i).copied().unwrap_or(0.0)).collect();
    let p = BodyParams {
        betas: Some(t(&betas, 10)),
        global_orient: Some(t(&clip.global_orient, 3)),
        body_pose: Some(t(&clip.body_pose, 63)),
        left_hand_pose: Some(t(&clip.left_hand_pose, 45)),
        right_hand_pose: Some(t(&clip.right_hand_pose, 45)),
        jaw_pose: Some(t(&clip.jaw_pose, 3)),
        leye_pose: Some(t(&clip.leye_pose, 3)),
        reye_pose: Some(t(&clip.reye_pose, 3)),
        transl: Some(t(&clip.transl, 3)),
        expression: None,
    };
    let out = model.forward(&p).expect("forward");
    let m = set.positions(&out.vertices).contiguous();
    let mv = Vec::<f64>::try_from(m.reshape([-1])).expect("markers");
    let jv = Vec::<f64>::try_from(out.joints.narrow(1, 0, 3).contiguous().reshape([-1])).expect("joints");
    let j = |f: usize, k: usize| DVec3::new(jv[9 * f + 3 * k], jv[9 * f + 3 * k + 1], jv[9 * f + 3 * k + 2]);
    ClipBody {
        markers: Points::new(n, set.len(), mv, "markers").expect("points"),
        pelvis: (0..n).map(|f| j(f, 0)).collect(),
        hips0: [j(0, 1), j(0, 2)],
    }
}
