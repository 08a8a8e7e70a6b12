//! Step 4: noisy initial per-frame fits in the camera frame (what PROX-D's would be), and the
//! ground truth's camera-frame orientation and translation.

use glam::{DMat3, DVec3};
use lemo_body::BodyModel;
use lemo_body::rotation::cpu::{axis_angle_to_mat3, mat3_to_axis_angle};
use lemo_scene::prox::fits::ProxFit;
use rand_chacha::ChaCha8Rng;

use crate::SynthOptions;
use crate::observe::normal;
use crate::posed::PosedMotion;
use crate::stage::Stage;

/// The initial fits and the ground truth in the camera frame.
#[derive(Debug)]
pub(crate) struct Fits {
    pub fits: Vec<ProxFit>,
    /// `[T, 3]` each.
    pub gt_transl_cam: Vec<f64>,
    pub gt_orient_cam: Vec<f64>,
}

fn noise3(rng: &mut ChaCha8Rng) -> DVec3 {
    let x = normal(rng);
    let y = normal(rng);
    DVec3::new(x, y, normal(rng))
}

/// Per frame: the ground truth mapped into the camera (SMPL-X rotates about the rest pelvis
/// `j0`: `R_c = R_w2c·R`, `t_c = R_w2c·(j0 + t) + t_w2c − j0`), then perturbed.
pub(crate) fn initial_fits(
    opts: &SynthOptions,
    posed: &PosedMotion,
    stage: &Stage,
    model: &BodyModel,
    rng: &mut ChaCha8Rng,
) -> Fits {
    let world2cam = stage.cam2world.inverse();
    let r_w2c = DMat3::from_cols_array_2d(&world2cam.r).transpose(); // from row-major
    let t_w2c = DVec3::from_array(world2cam.t);
    let j0 = posed.pelvis_rest;
    let m = &posed.motion;
    let n = posed.frames();
    let mut out = Fits {
        fits: Vec::with_capacity(n),
        gt_transl_cam: Vec::new(),
        gt_orient_cam: Vec::new(),
    };
    for k in 0..n {
        let p = m.full_pose(k);
        let rc = r_w2c * axis_angle_to_mat3(DVec3::new(p[0], p[1], p[2]));
        let tr = DVec3::new(m.transl[3 * k], m.transl[3 * k + 1], m.transl[3 * k + 2]);
        let tc = r_w2c * (j0 + tr) + t_w2c - j0;
        out.gt_transl_cam.extend_from_slice(&tc.to_array());
        out.gt_orient_cam
            .extend_from_slice(&mat3_to_axis_angle(rc).to_array());
        let noise_rot = axis_angle_to_mat3(noise3(rng) * opts.fit_noise_pose_rad);
        let o_noisy = mat3_to_axis_angle(noise_rot * rc);
        let t_noisy = tc + noise3(rng) * opts.fit_noise_transl_m;
        let v3 = |a: usize| -> [f64; 3] { std::array::from_fn(|i| p[a + i]) };
        out.fits.push(ProxFit {
            transl: t_noisy.to_array(),
            global_orient: o_noisy.to_array(),
            betas: m
                .betas
                .iter()
                .map(|b| b + opts.fit_noise_betas * normal(rng))
                .collect(),
            body_pose: p[3..66]
                .iter()
                .map(|x| x + opts.fit_noise_pose_rad * normal(rng))
                .collect(),
            pose_embedding: None,
            left_hand_pose: p[75..120].to_vec(),
            right_hand_pose: p[120..165].to_vec(),
            jaw_pose: v3(66),
            leye_pose: v3(69),
            reye_pose: v3(72),
            expression: vec![0.0; model.num_expression()],
        });
    }
    out
}
