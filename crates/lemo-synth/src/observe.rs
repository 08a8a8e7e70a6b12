//! Step 3: what the camera sees: OpenPose-style keypoints (noise, dropouts, scene occlusion) and
//! the marker occlusion mask, both with LEMO's rule on the scene's rendered depth
//! (`lemo_scene::prox::occlusion`).

use lemo_body::{BodyModel, MarkerMask, MarkerSet};
use lemo_scene::prox::joint_map::JointMapper;
use lemo_scene::prox::occlusion::{marker_mask as occlusion_mask, marker_visibility};
use lemo_scene::prox::openpose::{KeypointFrame, Keypoints, NUM_KEYPOINTS};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::posed::PosedMotion;
use crate::stage::Stage;
use crate::{Result, SynthOptions};

/// A standard normal sample (Box–Muller).
pub(crate) fn normal(rng: &mut ChaCha8Rng) -> f64 {
    let u1: f64 = rng.random::<f64>().max(1e-300);
    let u2: f64 = rng.random::<f64>();
    (-2.0 * u1.ln()).sqrt() * (2.0 * std::f64::consts::PI * u2).cos()
}

/// The keypoints of every frame.
#[derive(Debug)]
pub(crate) struct Observed {
    pub keypoints: Vec<KeypointFrame>,
    /// `[T, 118, 3]`: noise-free pixels, 1 where visible (confidence), else zeros.
    pub keypoints_gt: Vec<f64>,
    /// Fraction of the model-mapped, projected keypoints hidden by the scene.
    pub occluded_fraction: f64,
    /// The generator, to be continued by the later steps (one seeded stream per recording).
    pub rng: ChaCha8Rng,
}

/// One frame's observed keypoints and their noise-free values (`[u, v, visible]` each).
type FrameKeypoints = (Vec<[f64; 3]>, Vec<[f64; 3]>);

/// One frame's observed and noise-free keypoints; counts (projected, hidden) into `counts`.
fn frame_keypoints(
    opts: &SynthOptions,
    stage: &Stage,
    mapped: &[Option<[f64; 3]>],
    rng: &mut ChaCha8Rng,
    counts: &mut (usize, usize),
) -> Result<FrameKeypoints> {
    let world2cam = stage.cam2world.inverse();
    let intr = &stage.intrinsics;
    let cam: Vec<Option<[f64; 3]>> = mapped
        .iter()
        .map(|s| s.map(|p| world2cam.apply(p)))
        .collect();
    let flat: Vec<[f64; 3]> = cam.iter().map(|p| p.unwrap_or([0.0; 3])).collect();
    let visible = marker_visibility(
        &stage.scene_depth,
        &stage.color_camera,
        &flat,
        opts.occlusion_margin_m,
    )?;
    let mut pts = Vec::with_capacity(NUM_KEYPOINTS);
    let mut gts = Vec::with_capacity(NUM_KEYPOINTS);
    for (slot, &vis) in cam.iter().zip(&visible) {
        let (mut kp, mut gt) = ([0.0; 3], [0.0; 3]);
        if let Some(pc) = slot
            && let Some(uv) = intr.project(*pc)
        {
            counts.0 += 1;
            let occ = !vis;
            counts.1 += usize::from(occ);
            if intr.in_image(uv) && !occ {
                gt = [uv[0], uv[1], 1.0];
                if rng.random::<f64>() >= opts.keypoint_dropout {
                    let conf = 0.6 + 0.35 * rng.random::<f64>();
                    let noise = opts.keypoint_noise_px;
                    kp = [
                        uv[0] + noise * normal(rng),
                        uv[1] + noise * normal(rng),
                        conf,
                    ];
                }
            }
        }
        pts.push(kp);
        gts.push(gt);
    }
    Ok((pts, gts))
}

/// Keypoints of every frame, with whole-frame dropouts (half without a file, half with a file
/// that holds no person).
pub(crate) fn keypoints(
    opts: &SynthOptions,
    posed: &PosedMotion,
    stage: &Stage,
) -> Result<Observed> {
    let mut rng = ChaCha8Rng::seed_from_u64(opts.seed);
    let mapper = JointMapper::default();
    let mut keypoints = Vec::with_capacity(posed.frames());
    let mut keypoints_gt = Vec::with_capacity(posed.frames() * NUM_KEYPOINTS * 3);
    let mut counts = (0usize, 0usize);
    for joints in &posed.joints {
        let mapped = mapper.map_frame(joints);
        let (pts, gts) = frame_keypoints(opts, stage, &mapped, &mut rng, &mut counts)?;
        keypoints_gt.extend(gts.iter().flatten());
        if rng.random::<f64>() < opts.frame_dropout {
            let why = if rng.random::<bool>() {
                "no keypoint file"
            } else {
                "no person detected"
            };
            keypoints.push(KeypointFrame::Unobserved(why.into()));
        } else {
            keypoints.push(KeypointFrame::Observed(Keypoints { points: pts }));
        }
    }
    let occluded_fraction = if counts.0 == 0 {
        0.0
    } else {
        counts.1 as f64 / counts.0 as f64
    };
    Ok(Observed {
        keypoints,
        keypoints_gt,
        occluded_fraction,
        rng,
    })
}

/// The marker occlusion mask (when `opts.markers` names a marker set), by LEMO's rule
/// (`lemo_scene::prox::occlusion::marker_mask`): markers outside the image count as visible, as
/// in PROX's script.
pub(crate) fn marker_mask(
    opts: &SynthOptions,
    posed: &PosedMotion,
    stage: &Stage,
    model: &BodyModel,
) -> Result<Option<MarkerMask>> {
    let Some(path) = &opts.markers else {
        return Ok(None);
    };
    let set = MarkerSet::load(path, model.num_vertices())?;
    let world2cam = stage.cam2world.inverse();
    let markers_cam: Vec<Vec<[f64; 3]>> = posed
        .vertices
        .iter()
        .map(|f| {
            set.vertex_ids
                .iter()
                .map(|&vid| world2cam.apply(f[vid as usize]))
                .collect()
        })
        .collect();
    Ok(Some(occlusion_mask(
        &stage.scene_depth,
        &stage.color_camera,
        &markers_cam,
        opts.occlusion_margin_m,
    )?))
}
