//! Metrics of a motion against a recording in the PROX layout: 2DJE of its projected BODY_25
//! joints against the recording's OpenPose keypoints, and non-collision of its vertices in the
//! recording's scene SDF (docs/method.md §8.1, §8.3), and the 3D error split along the
//! recording camera's optical axis.

use lemo_metrics as m;
use lemo_scene::prox::joint_map::JointMapper;
use lemo_scene::prox::recording::ProxRecording;

use crate::points::PointArray;
use crate::{Result, invalid};

/// Projected joints and the observed keypoints `[T, 25, 2]` with confidences `[T, 25]` (zeros
/// where either is missing).
fn projected_body25(rec: &ProxRecording, joints: &PointArray) -> (Vec<f64>, Vec<f64>, Vec<f64>) {
    let frames = rec.frames.len();
    let mapper = JointMapper::default();
    let valid = mapper.valid(joints.points);
    let world_to_cam = rec.cam2world.inverse();
    let (mut proj, mut kp, mut conf) = (
        vec![0.0; frames * 50],
        vec![0.0; frames * 50],
        vec![0.0; frames * 25],
    );
    for t in 0..frames {
        let mapped = mapper.map_frame(&joints.frame_points(t));
        let Some(obs) = rec.keypoints[t].keypoints() else {
            continue;
        };
        for k in 0..25 {
            let uv = mapped[k]
                .filter(|_| valid[k])
                .and_then(|p| rec.intrinsics.project(world_to_cam.apply(p)));
            if let Some(uv) = uv {
                let i = t * 25 + k;
                proj[2 * i..2 * i + 2].copy_from_slice(&uv);
                kp[2 * i] = obs.points[k][0];
                kp[2 * i + 1] = obs.points[k][1];
                conf[i] = obs.points[k][2];
            }
        }
    }
    (proj, kp, conf)
}

/// 2DJE of world-frame `joints` `[T, J, 3]` projected into the recording's camera against its
/// OpenPose keypoints (BODY_25 without 1, 9, 12; slots the model cannot fill left out).
pub fn joint_error_2d(
    rec: &ProxRecording,
    joints: &PointArray,
    conf_threshold: f64,
) -> Result<m::JointError2d> {
    let frames = rec.frames.len();
    if joints.frames != frames {
        return Err(invalid(
            rec.layout.recording_dir().display().to_string(),
            format!(
                "the recording has {frames} frames, the motion {}",
                joints.frames
            ),
        ));
    }
    let (proj, kp, conf) = projected_body25(rec, joints);
    let p = PointArray::new(frames, 25, 2, proj)?;
    let k = PointArray::new(frames, 25, 2, kp)?;
    let cfg = m::JointError2dConfig {
        confidence_threshold: conf_threshold,
        ignore: m::OPENPOSE_IGNORED_JOINTS.to_vec(),
    };
    Ok(m::joint_error_2d(
        &p.track("projected joints")?,
        &k.track("keypoints")?,
        &conf,
        &cfg,
    )?)
}

/// The error of world-frame `joints` against `gt` (both `[T, J, 3]`, the evaluated joints) split
/// along the recording camera's optical axis (depth) and across it (the image plane).
pub fn camera_axis_error(
    rec: &ProxRecording,
    joints: &PointArray,
    gt: &PointArray,
) -> Result<m::CameraAxisError> {
    let world_to_cam = rec.cam2world.inverse();
    Ok(m::camera_axis_error(
        &joints.track("prediction joints")?,
        &gt.track("ground-truth joints")?,
        &world_to_cam.r,
    )?)
}

/// The metrics of `pred` that need its recording, added to `metrics`: 2DJE, the camera-axis split
/// of the body joints against `gt` (`opts.body_joints` of them), and non-collision when `pred`
/// has vertices.
pub fn add_recording_metrics(
    metrics: &mut crate::Metrics,
    rec: &ProxRecording,
    pred: &crate::EvalMotion,
    gt: &crate::EvalMotion,
    opts: &crate::EvalOptions,
) -> Result<()> {
    metrics.joint_error_2d = Some(joint_error_2d(rec, &pred.joints, opts.conf_threshold)?);
    let joints = opts.body_joints;
    metrics.camera_axes = Some(camera_axis_error(
        rec,
        &pred.joints.leading(joints),
        &gt.joints.leading(joints),
    )?);
    if let Some(v) = &pred.vertices {
        metrics.non_collision = Some(non_collision(rec, v)?);
    }
    Ok(())
}

/// Non-collision of world-frame `vertices` `[T, V, 3]` in the recording's scene SDF.
pub fn non_collision(rec: &ProxRecording, vertices: &PointArray) -> Result<m::NonCollision> {
    let frames = rec.frames.len();
    if vertices.frames != frames {
        return Err(invalid(
            rec.layout.recording_dir().display().to_string(),
            format!(
                "the recording has {frames} frames, the motion {}",
                vertices.frames
            ),
        ));
    }
    let grid = rec.scene_sdf()?;
    let sdf: Vec<f64> = vertices
        .data
        .chunks_exact(3)
        .map(|c| grid.sample([c[0], c[1], c[2]]))
        .collect();
    let name = format!("vertices in {}", rec.layout.recording_dir().display());
    Ok(m::non_collision(&name, &sdf, frames, vertices.points)?)
}
