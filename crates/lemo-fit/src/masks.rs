//! Marker occlusion masks for any recording (docs/method.md §2.8): LEMO's rule
//! (`lemo_scene::prox::occlusion`: a marker is occluded when it projects into the colour image,
//! the scene rendered alone has depth there, and the marker is more than 0.1 m behind it) applied
//! to fitted bodies, so that Stage 3 can infill recordings that come without LEMO's masks.
//!
//! `lemo masks` writes them from a stage's parameters; `lemo fit` computes them from Stage 1 when
//! the recording has none.

use lemo_body::MarkerMask;
use lemo_render::Pinhole;
use lemo_scene::prox::occlusion::{OCCLUSION_MARGIN_M, marker_mask, render_scene_depth};
use lemo_scene::prox::{Intrinsics, ProxRecording};
use tch::{Device, Tensor};

use crate::error::{Result, input_err};
use crate::params::{MotionParams, PoseParam, flat_f64};
use crate::problem::{AssetPaths, BodyAssets, PosePrior};

/// Frames posed at once (bounded memory on long recordings).
const CHUNK_FRAMES: usize = 64;

/// Where the marker masks of a fit came from.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum MaskSource {
    /// The recording's `mask_markers/<rec>/mask_markers.npy`.
    Recording,
    /// Computed from the Stage 1 fit by LEMO's rule.
    Stage1,
    /// No masks: every marker counts as visible.
    None,
}

/// The full-resolution colour camera.
pub fn color_camera(c: &Intrinsics) -> Result<Pinhole> {
    Ok(Pinhole::new(c.fx, c.fy, c.cx, c.cy, c.width, c.height)?)
}

/// The 67 SSM2 markers of `p`'s bodies in the camera frame, per frame.
pub fn camera_markers(
    body: &BodyAssets,
    pose_prior: Option<&PosePrior>,
    p: &MotionParams,
) -> Result<Vec<Vec<[f64; 3]>>> {
    let mut out = Vec::with_capacity(p.frames());
    let mut start = 0;
    while start < p.frames() {
        let len = CHUNK_FRAMES.min(p.frames() - start);
        let chunk = p.narrow(start, len);
        let vertices = tch::no_grad(|| -> Result<Tensor> {
            let body_pose = chunk.body_pose(pose_prior)?;
            Ok(body.model.forward(&chunk.body_params(body_pose))?.vertices)
        })?;
        let markers = flat_f64(&vertices.index_select(1, &body.markers67))?;
        let per_frame = markers.len() / len.max(1);
        out.extend(markers.chunks_exact(per_frame.max(1)).map(|f| {
            f.chunks_exact(3)
                .map(|c| [c[0], c[1], c[2]])
                .collect::<Vec<_>>()
        }));
        start += len;
    }
    Ok(out)
}

/// LEMO's marker masks `[T, 67]` (1 = visible) of the bodies `p` (camera frame) in `rec`'s scene.
pub fn marker_masks(
    rec: &ProxRecording,
    body: &BodyAssets,
    pose_prior: Option<&PosePrior>,
    p: &MotionParams,
) -> Result<MarkerMask> {
    let (scene, _) = rec.scene_mesh()?;
    let camera = color_camera(&rec.intrinsics)?;
    let scene_depth = render_scene_depth(&scene, &rec.cam2world, &camera, 0)?;
    let markers = camera_markers(body, pose_prior, p)?;
    Ok(marker_mask(
        &scene_depth,
        &camera,
        &markers,
        OCCLUSION_MARGIN_M,
    )?)
}

/// The marker masks of a stage's parameters file (`stageN/params.npz`) on `recording_dir`: the
/// body model and assets of `paths` (with `paths.pose_prior` when the file holds latents), the
/// hand width taken from the file (12: PROX-D's PCA with the mean hand; 45: axis-angle, flat).
pub fn masks_for_params(
    recording_dir: &std::path::Path,
    params_path: &std::path::Path,
    paths: &AssetPaths,
    device: Device,
) -> Result<(ProxRecording, MarkerMask)> {
    let rec = ProxRecording::open(recording_dir)?;
    let params = MotionParams::load(params_path, device)?;
    if params.frames() != rec.frames.len() {
        return Err(input_err(
            params_path,
            format!(
                "{} frames, the recording {} has {}",
                params.frames(),
                recording_dir.display(),
                rec.frames.len()
            ),
        ));
    }
    let hand = params.left_hand_pose.size()[1] as usize;
    let (hand_pca, flat_hand_mean) = if hand == 45 {
        (None, true)
    } else {
        (Some(hand), false)
    };
    let body = BodyAssets::load(paths, device, hand_pca, flat_hand_mean)?;
    let prior = match (params.pose_param, &paths.pose_prior) {
        (PoseParam::Latent, Some(p)) => Some(PosePrior::load(p, device)?),
        (PoseParam::Latent, None) => {
            return Err(input_err(
                params_path,
                "holds pose-prior latents: give the pose prior (--pose-prior) that the fit used",
            ));
        }
        (PoseParam::AxisAngle, _) => None,
    };
    let mask = marker_masks(&rec, &body, prior.as_ref(), &params)?;
    Ok((rec, mask))
}
