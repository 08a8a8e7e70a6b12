//! Step 1: the motion at the recording's frame rate, posed on the body model (world frame).

use glam::DVec3;
use lemo_body::{BodyModel, BodyParams, LoadOptions};
use lemo_motion::SmplxMotion;
use lemo_motion::posed::{forward_motion, tensor_f64};
use tch::{Device, Kind, Tensor};

use crate::{Result, SynthOptions, invalid};

/// The motion as recorded: its parameters and posed vertices and joints per frame.
#[derive(Debug)]
pub(crate) struct PosedMotion {
    /// At the recording's frame rate, betas padded or cut to the model's count.
    pub motion: SmplxMotion,
    /// The nearest source frame of every output frame.
    pub source_frames: Vec<usize>,
    pub vertices: Vec<Vec<[f64; 3]>>,
    pub joints: Vec<Vec<[f64; 3]>>,
    /// The rest pelvis for this shape (the centre of the global rotation).
    pub pelvis_rest: DVec3,
}

impl PosedMotion {
    pub fn frames(&self) -> usize {
        self.motion.num_frames()
    }
}

/// The body model in float64 on the CPU, full hands with a flat mean (motions store absolute hand
/// poses).
pub(crate) fn load_model(opts: &SynthOptions) -> Result<BodyModel> {
    let lo = LoadOptions {
        kind: Kind::Double,
        device: Device::Cpu,
        hand_pca: None,
        flat_hand_mean: true,
        ..Default::default()
    };
    Ok(BodyModel::load(&opts.model, &lo)?)
}

/// Rows of a `[B, N, 3]` tensor as points.
fn to_points(t: &Tensor) -> Result<Vec<Vec<[f64; 3]>>> {
    let s = t.size();
    let flat = tensor_f64(t)?;
    let (b, n) = (s[0] as usize, s[1] as usize);
    Ok((0..b)
        .map(|i| {
            (0..n)
                .map(|j| std::array::from_fn(|c| flat[(i * n + j) * 3 + c]))
                .collect()
        })
        .collect())
}

/// Reads the motion, brings it to `opts.fps`, keeps at most `opts.max_frames` frames and poses it.
pub(crate) fn pose(opts: &SynthOptions, model: &BodyModel) -> Result<PosedMotion> {
    let source = lemo_motion::amass::read_amass(&opts.motion)?;
    let mut motion = lemo_motion::clips::to_fps(&source, opts.fps)?;
    if let Some(mx) = opts.max_frames.filter(|&mx| mx < motion.num_frames()) {
        motion = motion.slice(0, mx);
    }
    motion.betas.resize(model.num_betas(), 0.0);
    let n = motion.num_frames();
    let last = source.num_frames() - 1;
    let source_frames = (0..n)
        .map(|k| ((k as f64 / opts.fps * source.fps).round() as usize).min(last))
        .collect();
    let out = forward_motion(model, &motion)?;
    let (vertices, joints) = (to_points(&out.vertices)?, to_points(&out.joints)?);
    let nb = motion.betas.len() as i64;
    let betas = Tensor::from_slice(&motion.betas).reshape([1, nb]);
    let rest = model.forward(&BodyParams {
        betas: Some(betas),
        ..Default::default()
    })?;
    let pelvis_rest = DVec3::from_array(to_points(&rest.joints)?[0][0]);
    if vertices.len() != n {
        return Err(invalid(
            "posing the motion",
            format!("{} posed frames for {n}", vertices.len()),
        ));
    }
    Ok(PosedMotion {
        motion,
        source_frames,
        vertices,
        joints,
        pelvis_rest,
    })
}
