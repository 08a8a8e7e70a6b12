//! Motions posed on a body model: the markers, pelvis and frame-0 hips that the clip
//! representations are built from.

use glam::DVec3;
use lemo_body::{BodyModel, BodyOutput, BodyParams, MarkerSet};
use tch::{Kind, Tensor};

use crate::repr::Points;
use crate::{MotionError, Result, SmplxMotion};

/// Markers [T, K, 3], the pelvis per frame and the frame-0 hips of one posed motion (the motion's
/// world frame).
#[derive(Debug)]
pub struct PosedClip {
    pub markers: Points,
    pub pelvis: Vec<DVec3>,
    /// Left and right hip joints of frame 0.
    pub hips0: [DVec3; 2],
}

/// Poses `model` with every frame of `motion` (without gradients; hands as full axis-angle, so the
/// model must not use hand PCA; as many betas as the model uses, missing ones zero).
pub fn forward_motion(model: &BodyModel, motion: &SmplxMotion) -> Result<BodyOutput> {
    let kind = model.kind();
    let t = |v: &[f64], w: i64| Tensor::from_slice(v).to_kind(kind).to_device(model.device()).reshape([-1, w]);
    let betas: Vec<f64> = (0..model.num_betas()).map(|i| motion.betas.get(i).copied().unwrap_or(0.0)).collect();
    let params = BodyParams {
        betas: Some(t(&betas, betas.len() as i64)),
        global_orient: Some(t(&motion.global_orient, 3)),
        body_pose: Some(t(&motion.body_pose, 63)),
        left_hand_pose: Some(t(&motion.left_hand_pose, 45)),
        right_hand_pose: Some(t(&motion.right_hand_pose, 45)),
        jaw_pose: Some(t(&motion.jaw_pose, 3)),
        leye_pose: Some(t(&motion.leye_pose, 3)),
        reye_pose: Some(t(&motion.reye_pose, 3)),
        transl: Some(t(&motion.transl, 3)),
        expression: None,
    };
    let body = |e: lemo_body::BodyError| MotionError::Invalid { what: "posing the body model".into(), message: e.to_string() };
    tch::no_grad(|| model.forward(&params)).map_err(body)
}

/// [`forward_motion`], then the markers of `set`, the pelvis and the frame-0 hips.
pub fn pose_motion(model: &BodyModel, set: &MarkerSet, motion: &SmplxMotion) -> Result<PosedClip> {
    let n = motion.num_frames();
    let out = forward_motion(model, motion)?;
    let flat = |x: Tensor| -> Result<Vec<f64>> {
        Vec::<f64>::try_from(x.to_kind(Kind::Double).to_device(tch::Device::Cpu).contiguous().reshape([-1]))
            .map_err(|e| MotionError::Invalid { what: "posing the body model".into(), message: e.to_string() })
    };
    let mv = flat(set.positions(&out.vertices))?;
    let jv = flat(out.joints.narrow(1, 0, 3))?;
    let j = |f: usize, k: usize| DVec3::new(jv[9 * f + 3 * k], jv[9 * f + 3 * k + 1], jv[9 * f + 3 * k + 2]);
    Ok(PosedClip { markers: Points::new(n, set.len(), mv, "markers")?, pelvis: (0..n).map(|f| j(f, 0)).collect(), hips0: [j(0, 1), j(0, 2)] })
}
