//! The SMPL-X → OpenPose keypoint mapping (SMPLify-X's `JointMapper` on the `smplx` joint layout).
//!
//! The `smplx` package (0.1.26/0.1.28) returns, for an SMPL-X model with hands and face: the 55
//! skeleton joints (0–54), then 21 "extra" joints read off single mesh vertices (55–75), then 51
//! face landmarks (76–126, barycentric points on fixed faces; 68 with the face contour). The extra
//! joints come, in this order, from the vertex ids of `smplx.vertex_ids['smplx']`: nose, right eye,
//! left eye, right ear, left ear (55–59); left big toe, left small toe, left heel, right big toe,
//! right small toe, right heel (60–65); left thumb, index, middle, ring, pinky tips (66–70); the
//! same for the right hand (71–75). The OpenPose slot ↔ SMPL-X index table below is the
//! `smpl_to_openpose('smplx', use_hands=True, use_face=True, use_face_contour=False)` table of
//! SMPLify-X, as listed in docs/method.md §2.2.
//!
//! Body models whose output has fewer joints (for example 55 FK joints only, or 76 without face
//! landmarks) simply leave the unmapped slots invalid: their keypoints get weight 0.

use tch::Tensor;

use crate::prox::openpose::{NUM_BODY, NUM_KEYPOINTS};
use crate::{Result, SceneError};

/// SMPL-X joint index of each BODY_25 slot.
pub const BODY25: [i64; 25] = [
    55, 12, 17, 19, 21, 16, 18, 20, 0, 2, 5, 8, 1, 4, 7, 56, 57, 58, 59, 60, 61, 62, 63, 64, 65,
];
/// SMPL-X joint index of each left-hand slot (wrist, then thumb→pinky, base→tip).
pub const LEFT_HAND: [i64; 21] = [
    20, 37, 38, 39, 66, 25, 26, 27, 67, 28, 29, 30, 68, 34, 35, 36, 69, 31, 32, 33, 70,
];
/// SMPL-X joint index of each right-hand slot.
pub const RIGHT_HAND: [i64; 21] = [
    21, 52, 53, 54, 71, 40, 41, 42, 72, 43, 44, 45, 73, 49, 50, 51, 74, 46, 47, 48, 75,
];
/// First SMPL-X index of the 51 face landmarks (76..=126).
pub const FACE_FIRST: i64 = 76;

/// SMPL-X vertex ids of the 21 extra joints 55–75, in `smplx` order (the SMPL-X topology only).
pub const SMPLX_EXTRA_VERTEX_IDS: [i64; 21] = [
    9120, 9929, 9448, 616, 6, // nose, reye, leye, rear, lear
    5770, 5780, 8846, 8463, 8474,
    8635, // LBigToe, LSmallToe, LHeel, RBigToe, RSmallToe, RHeel
    5361, 4933, 5058, 5169, 5286, // left thumb, index, middle, ring, pinky
    8079, 7669, 7794, 7905, 8022, // right thumb, index, middle, ring, pinky
];

/// The 118 SMPL-X joint indices in OpenPose order (body, left hand, right hand, face).
pub fn openpose_to_smplx() -> [i64; NUM_KEYPOINTS] {
    let mut out = [0i64; NUM_KEYPOINTS];
    out[..25].copy_from_slice(&BODY25);
    out[25..46].copy_from_slice(&LEFT_HAND);
    out[46..67].copy_from_slice(&RIGHT_HAND);
    for (k, o) in out[67..].iter_mut().enumerate() {
        *o = FACE_FIRST + k as i64;
    }
    out
}

/// The first keypoint of each group in PROX's / LEMO's weighting: `25..76` take the hand weight
/// and `76..` the face weight. (The 42 hand points end at 67, so PROX gives the first 9 face points
/// the hand weight; SMPLify-X slices at 67. The two agree whenever both weights are equal, as in
/// LEMO's configurations: 2.0. Kept as PROX has it, since Stage 1 is PROX-D.)
pub const PROX_HAND_WEIGHT_SLOTS: std::ops::Range<usize> = 25..76;

/// Per-keypoint fitting weights `w_j` of PROX/LEMO (docs/method.md §2.2): 1 for body keypoints,
/// 0 for those in `ignore_body` (LEMO: OpenPose 1, 9, 12); [`PROX_HAND_WEIGHT_SLOTS`] ←
/// `hand_weight`, the rest ← `face_weight`; 0 wherever `valid` says the model has no such joint.
pub fn keypoint_weights(
    hand_weight: f64,
    face_weight: f64,
    ignore_body: &[usize],
    valid: &[bool; NUM_KEYPOINTS],
) -> Vec<f64> {
    (0..NUM_KEYPOINTS)
        .map(|k| {
            let w = if k < NUM_BODY {
                if ignore_body.contains(&k) { 0.0 } else { 1.0 }
            } else if PROX_HAND_WEIGHT_SLOTS.contains(&k) {
                hand_weight
            } else {
                face_weight
            };
            if valid[k] { w } else { 0.0 }
        })
        .collect()
}

/// Maps model joints to the 118 OpenPose keypoints.
#[derive(Debug)]
pub struct JointMapper {
    index: [i64; NUM_KEYPOINTS],
}

impl Default for JointMapper {
    fn default() -> Self {
        JointMapper {
            index: openpose_to_smplx(),
        }
    }
}

impl JointMapper {
    pub fn smplx_index(&self) -> &[i64; NUM_KEYPOINTS] {
        &self.index
    }

    /// Which of the 118 slots a model with `num_joints` output joints can fill.
    pub fn valid(&self, num_joints: usize) -> [bool; NUM_KEYPOINTS] {
        std::array::from_fn(|k| (self.index[k] as usize) < num_joints)
    }

    /// `joints` `[B, J, 3]` → `[B, 118, 3]`; invalid slots are zeros (differentiable).
    pub fn map(&self, joints: &Tensor) -> Result<Tensor> {
        let s = joints.size();
        if s.len() != 3 || s[2] != 3 {
            return Err(SceneError::Shape {
                what: "joints to map".into(),
                expected: "[B, J, 3]".into(),
                found: s,
            });
        }
        let j = s[1];
        let idx: Vec<i64> = self
            .index
            .iter()
            .map(|&i| if i < j { i } else { 0 })
            .collect();
        let valid: Vec<f64> = self
            .index
            .iter()
            .map(|&i| if i < j { 1.0 } else { 0.0 })
            .collect();
        let idx = Tensor::from_slice(&idx).to_device(joints.device());
        let valid = Tensor::from_slice(&valid)
            .to_kind(joints.kind())
            .to_device(joints.device())
            .reshape([1, -1, 1]);
        Ok(joints.index_select(1, &idx) * valid)
    }

    /// Pure-Rust version of [`JointMapper::map`] for one frame of joints.
    pub fn map_frame(&self, joints: &[[f64; 3]]) -> Vec<Option<[f64; 3]>> {
        self.index
            .iter()
            .map(|&i| joints.get(i as usize).copied())
            .collect()
    }
}

/// Appends the 21 extra vertex joints to FK joints, for SMPL-X-topology models:
/// `joints` `[B, 55, 3]`, `vertices` `[B, 10475, 3]` → `[B, 76, 3]`.
pub fn append_smplx_extra_joints(joints: &Tensor, vertices: &Tensor) -> Result<Tensor> {
    let vs = vertices.size();
    if vs.len() != 3 || vs[2] != 3 || vs[1] <= 9929 {
        return Err(SceneError::Shape {
            what: "SMPL-X vertices".into(),
            expected: "[B, 10475, 3]".into(),
            found: vs,
        });
    }
    let ids = Tensor::from_slice(&SMPLX_EXTRA_VERTEX_IDS).to_device(vertices.device());
    Ok(Tensor::cat(
        &[
            joints.shallow_clone(),
            vertices.index_select(1, &ids).to_kind(joints.kind()),
        ],
        1,
    ))
}
