//! LEMO's clip extraction (docs/method.md §3.1) and the AMASS train/test split (§4.4).
//!
//! * 150, 120 and 60 fps sequences (within 1e-3 fps) are cut into non-overlapping windows of
//!   4 s × fps source frames (the remainder is dropped) and each window is sub-sampled with steps
//!   5, 4 and 2 → 120 frames at 30 fps, exactly as LEMO. 30 fps sequences use step 1.
//! * Other rates (LEMO skips them) are first resampled to 30 fps over the whole sequence: output
//!   frame k is at time k/30 s, for every k with k/30 ≤ (N−1)/fps; rotations (every axis-angle
//!   joint of every group) are interpolated with quaternion slerp, translations linearly; then
//!   cut into non-overlapping 120-frame windows.

use std::path::Path;

use crate::sequence::SmplxMotion;
use crate::{MotionError, Result};
use glam::DVec3;
use lemo_body::rotation::cpu::slerp_axis_angle;

/// Target frame rate of LEMO clips.
pub const CLIP_FPS: f64 = 30.0;
/// Clip length in seconds and in frames at 30 fps.
pub const CLIP_SECONDS: f64 = 4.0;
pub const CLIP_FRAMES: usize = 120;

/// The integer sub-sampling step for a source rate LEMO accepts (150/120/60, plus 30), if any.
pub fn lemo_step(fps: f64) -> Option<usize> {
    [(150.0, 5), (120.0, 4), (60.0, 2), (30.0, 1)]
        .iter()
        .find(|(r, _)| (fps - r).abs() < 1e-3)
        .map(|&(_, s)| s)
}

/// Resamples `m` to `fps_out` (slerp on rotations, linear on translation).
pub fn resample(m: &SmplxMotion, fps_out: f64) -> Result<SmplxMotion> {
    crate::amass::check_fps("resample target", fps_out)?;
    m.validate("resample input")?;
    let n = m.num_frames();
    let dur = (n - 1) as f64 / m.fps;
    let n_out = (dur * fps_out + 1e-9).floor() as usize + 1;
    let mut out = SmplxMotion::zeros(n_out, fps_out, m.gender, m.betas.clone(), m.up);
    let rot_groups: [(&Vec<f64>, usize); 7] = [
        (&m.global_orient, 3),
        (&m.body_pose, 63),
        (&m.left_hand_pose, 45),
        (&m.right_hand_pose, 45),
        (&m.jaw_pose, 3),
        (&m.leye_pose, 3),
        (&m.reye_pose, 3),
    ];
    for k in 0..n_out {
        let x = k as f64 / fps_out * m.fps;
        let i0 = (x.floor() as usize).min(n - 1);
        let i1 = (i0 + 1).min(n - 1);
        let s = (x - i0 as f64).clamp(0.0, 1.0);
        let dsts: [&mut Vec<f64>; 7] = [
            &mut out.global_orient,
            &mut out.body_pose,
            &mut out.left_hand_pose,
            &mut out.right_hand_pose,
            &mut out.jaw_pose,
            &mut out.leye_pose,
            &mut out.reye_pose,
        ];
        for ((src, w), dst) in rot_groups.iter().zip(dsts) {
            for j in 0..w / 3 {
                let a = |i: usize| {
                    DVec3::new(
                        src[i * w + 3 * j],
                        src[i * w + 3 * j + 1],
                        src[i * w + 3 * j + 2],
                    )
                };
                let r = slerp_axis_angle(a(i0), a(i1), s);
                dst[k * w + 3 * j..k * w + 3 * j + 3].copy_from_slice(&r.to_array());
            }
        }
        for c in 0..3 {
            out.transl[3 * k + c] = m.transl[3 * i0 + c] * (1.0 - s) + m.transl[3 * i1 + c] * s;
        }
    }
    Ok(out)
}

/// `m` at `fps_out`: sub-sampled when the source rate is an integer multiple of it (within 1e-6),
/// otherwise resampled with [`resample`].
pub fn to_fps(m: &SmplxMotion, fps_out: f64) -> Result<SmplxMotion> {
    crate::amass::check_fps("target", fps_out)?;
    m.validate("to_fps input")?;
    let ratio = m.fps / fps_out;
    if ratio >= 1.0 && (ratio - ratio.round()).abs() < 1e-6 {
        let step = ratio.round() as usize;
        let frames: Vec<usize> = (0..m.num_frames()).step_by(step).collect();
        let mut out = m.select(&frames);
        out.fps = fps_out;
        return Ok(out);
    }
    resample(m, fps_out)
}

/// LEMO clips of `m`: non-overlapping 4 s windows at 30 fps (120 frames each), docs/method.md §3.1.
pub fn lemo_clips(m: &SmplxMotion) -> Result<Vec<SmplxMotion>> {
    m.validate("clip input")?;
    let n = m.num_frames();
    if let Some(step) = lemo_step(m.fps) {
        let src_len = CLIP_FRAMES * step;
        let mut out = Vec::new();
        for i in 0..n / src_len {
            let frames: Vec<usize> = (0..CLIP_FRAMES).map(|k| i * src_len + k * step).collect();
            let mut c = m.select(&frames);
            c.fps = CLIP_FPS;
            out.push(c);
        }
        return Ok(out);
    }
    let r = resample(m, CLIP_FPS)?;
    Ok((0..r.num_frames() / CLIP_FRAMES)
        .map(|i| r.slice(i * CLIP_FRAMES, (i + 1) * CLIP_FRAMES))
        .collect())
}

/// Overlapping 4 s / 30 fps clips of `m` starting every `stride` frames (at 30 fps), each with its
/// start frame; `stride = 120` gives [`lemo_clips`]' clips (data augmentation for small motion sets).
pub fn strided_clips(m: &SmplxMotion, stride: usize) -> Result<Vec<(usize, SmplxMotion)>> {
    if stride == 0 {
        return Err(MotionError::Invalid {
            what: "clip stride".into(),
            message: "must be >= 1 frame".into(),
        });
    }
    m.validate("clip input")?;
    let r = to_fps(m, CLIP_FPS)?;
    let n = r.num_frames();
    let mut out = Vec::new();
    let mut s = 0;
    while s + CLIP_FRAMES <= n {
        let mut c = r.slice(s, s + CLIP_FRAMES);
        c.fps = CLIP_FPS;
        out.push((s, c));
        s += stride;
    }
    Ok(out)
}

/// LEMO's data split.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Split {
    Train,
    Test,
}

/// The 12 AMASS sub-datasets LEMO trains on.
pub const TRAIN_DATASETS: [&str; 12] = [
    "HumanEva",
    "MPI_HDM05",
    "MPI_mosh",
    "Transitions_mocap",
    "ACCAD",
    "BMLhandball",
    "BMLmovi",
    "BioMotionLab_NTroje",
    "CMU",
    "DFaust_67",
    "Eyes_Japan_Dataset",
    "MPI_Limits",
];
/// The 3 AMASS sub-datasets LEMO tests on.
pub const TEST_DATASETS: [&str; 3] = ["TCD_handMocap", "TotalCapture", "SFU"];

/// The split of an AMASS sub-dataset name (`None` for datasets LEMO does not use).
pub fn split_of(dataset: &str) -> Option<Split> {
    if TRAIN_DATASETS.contains(&dataset) {
        Some(Split::Train)
    } else if TEST_DATASETS.contains(&dataset) {
        Some(Split::Test)
    } else {
        None
    }
}

/// The sub-dataset of an AMASS file path `AMASS_ROOT/<dataset>/<subject>/<name>_poses.npz`.
pub fn dataset_of(path: &Path) -> Option<&str> {
    path.parent()?.parent()?.file_name()?.to_str()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{Gender, UpAxis};

    fn ramp(n: usize, fps: f64) -> SmplxMotion {
        let mut m = SmplxMotion::zeros(n, fps, Gender::Female, vec![0.0; 10], UpAxis::Z);
        for t in 0..n {
            m.transl[3 * t] = t as f64;
            m.global_orient[3 * t + 2] = 0.001 * t as f64;
        }
        m
    }

    #[test]
    fn lemo_rates_are_subsampled_exactly() {
        let m = ramp(1300, 120.0);
        let c = lemo_clips(&m).expect("clips");
        assert_eq!(c.len(), 2); // 1300 / 480
        assert_eq!(c[1].num_frames(), 120);
        assert_eq!(c[1].transl[0], 480.0);
        assert_eq!(c[1].transl[3 * 119], 480.0 + 4.0 * 119.0);
        assert_eq!(c[0].fps, 30.0);
        assert_eq!(lemo_clips(&ramp(1199, 150.0)).expect("short").len(), 1);
        assert_eq!(lemo_clips(&ramp(599, 150.0)).expect("short").len(), 0);
    }

    #[test]
    fn other_rates_are_resampled_with_slerp_and_lerp() {
        let m = ramp(300, 50.0);
        let r = resample(&m, 30.0).expect("resample");
        assert_eq!(r.num_frames(), 180); // (299/50)*30 = 179.4 → 180 frames
        // frame 7 at t = 7/30 s = source frame 11.666..
        let x = 7.0 / 30.0 * 50.0;
        assert!((r.transl[21] - x).abs() < 1e-9);
        assert!((r.global_orient[23] - 0.001 * x).abs() < 1e-9);
        assert_eq!(lemo_clips(&m).expect("clips").len(), 1);
    }

    #[test]
    fn split_follows_lemo() {
        assert_eq!(split_of("CMU"), Some(Split::Train));
        assert_eq!(split_of("TotalCapture"), Some(Split::Test));
        assert_eq!(split_of("KIT"), None);
        assert_eq!(
            dataset_of(Path::new("/a/AMASS/SFU/0005/0005_Walking001_poses.npz")),
            Some("SFU")
        );
    }
}
