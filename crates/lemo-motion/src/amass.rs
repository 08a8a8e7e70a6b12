//! AMASS `.npz` readers (SMPL+H G and SMPL-X G flavours, detected from the keys) and a writer of
//! the SMPL-X G flavour (the project's output format for motion).
//!
//! * SMPL+H G: `poses` [N,156] = root 3 | body 63 | left hand 45 | right hand 45, `trans` [N,3],
//!   `betas` [B], `gender`, `mocap_framerate`. Jaw and eyes are zero. (LEMO feeds these parameters
//!   straight into SMPL-X, a known approximation, §1.2.)
//! * SMPL-X G: `root_orient` [N,3], `pose_body` [N,63], `pose_hand` [N,90] (left | right),
//!   `pose_jaw` [N,3], `pose_eye` [N,6] (left | right), `trans`, `betas`, `gender`,
//!   `mocap_frame_rate`; `poses` [N,165] and `surface_model_type` are written but not required.
//!
//! AMASS worlds are Z-up. Genders stored as byte strings are decoded; frame rates of zero,
//! negative or non-finite values are rejected; non-finite poses are rejected naming the key.

use std::path::Path;

use lemo_io::{Array, Dim, Npz, NpzWriter};

use crate::sequence::{BODY_POSE, Gender, HAND_POSE, SmplxMotion, UpAxis};
use crate::{MotionError, Result};

/// Which AMASS flavour a file is.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Flavour {
    SmplhG,
    SmplxG,
}

/// Detects the flavour from the keys of `npz`.
pub fn detect(npz: &Npz) -> Result<Flavour> {
    let has = |k: &str| npz.contains(k);
    if has("root_orient") || has("mocap_frame_rate") || has("surface_model_type") {
        return Ok(Flavour::SmplxG);
    }
    if has("poses") && has("mocap_framerate") {
        return Ok(Flavour::SmplhG);
    }
    let mut found: Vec<&str> = npz.keys().collect();
    found.extend(npz.skipped.iter().map(String::as_str));
    Err(MotionError::UnknownFlavour { path: npz.path.clone(), found: if found.is_empty() { "none".into() } else { found.join(", ") } })
}

/// Reads an AMASS file of either flavour.
pub fn read_amass(path: &Path) -> Result<SmplxMotion> {
    let npz = Npz::open(path)?;
    from_npz(&npz)
}

/// Reads an AMASS motion from an opened `.npz`.
pub fn from_npz(npz: &Npz) -> Result<SmplxMotion> {
    let flavour = detect(npz)?;
    let path = &npz.path;
    let fps_key = match flavour {
        Flavour::SmplhG => "mocap_framerate",
        Flavour::SmplxG => "mocap_frame_rate",
    };
    let fps = npz.scalar(fps_key)?;
    if fps <= 0.0 {
        return Err(MotionError::BadFps { what: format!("{}: key `{fps_key}`", path.display()), fps });
    }
    let gender_s = npz.string("gender")?;
    let gender = Gender::parse(&gender_s).ok_or_else(|| MotionError::BadValue {
        path: path.clone(),
        key: "gender".into(),
        message: format!("`{gender_s}` is not male, female or neutral"),
    })?;
    let (_, betas) = npz.f64("betas", &[Dim::Any])?;
    let (tshape, transl) = npz.f64("trans", &[Dim::Any, Dim::Is(3)])?;
    let n = tshape[0];
    if n == 0 {
        return Err(MotionError::BadValue { path: path.clone(), key: "trans".into(), message: "no frames".into() });
    }
    let frames = |key: &str, w: usize| -> Result<Vec<f64>> {
        let (_, v) = npz.f64(key, &[Dim::Is(n), Dim::Is(w)])?;
        Ok(v)
    };
    let split = |v: &[f64], w: usize, a: usize, b: usize| -> Vec<f64> { (0..n).flat_map(|t| v[t * w + a..t * w + b].iter().copied()).collect() };
    let mut m = SmplxMotion::zeros(n, fps, gender, betas, UpAxis::Z);
    m.transl = transl;
    match flavour {
        Flavour::SmplhG => {
            let p = frames("poses", 156)?;
            m.global_orient = split(&p, 156, 0, 3);
            m.body_pose = split(&p, 156, 3, 66);
            m.left_hand_pose = split(&p, 156, 66, 111);
            m.right_hand_pose = split(&p, 156, 111, 156);
        }
        Flavour::SmplxG => {
            m.global_orient = frames("root_orient", 3)?;
            m.body_pose = frames("pose_body", BODY_POSE)?;
            let h = frames("pose_hand", 2 * HAND_POSE)?;
            m.left_hand_pose = split(&h, 90, 0, 45);
            m.right_hand_pose = split(&h, 90, 45, 90);
            m.jaw_pose = frames("pose_jaw", 3)?;
            let e = frames("pose_eye", 6)?;
            m.leye_pose = split(&e, 6, 0, 3);
            m.reye_pose = split(&e, 6, 3, 6);
        }
    }
    m.validate(&path.display().to_string())?;
    Ok(m)
}

/// Writes `m` as an AMASS SMPL-X G file, atomically. The motion must be Z-up (convert with
/// [`SmplxMotion::convert_up`] first: the conversion needs the pelvis rest joint).
pub fn write_smplx_g(path: &Path, m: &SmplxMotion) -> Result<()> {
    let what = path.display().to_string();
    m.validate(&what)?;
    if m.up != UpAxis::Z {
        return Err(crate::invalid(what, "AMASS files are Z-up; convert the motion with convert_up(UpAxis::Z, ..) first"));
    }
    let n = m.num_frames();
    let poses: Vec<f64> = (0..n).flat_map(|t| m.full_pose(t)).collect();
    let hands: Vec<f64> = (0..n)
        .flat_map(|t| m.left_hand_pose[t * 45..(t + 1) * 45].iter().chain(&m.right_hand_pose[t * 45..(t + 1) * 45]).copied().collect::<Vec<_>>())
        .collect();
    let eyes: Vec<f64> = (0..n).flat_map(|t| m.leye_pose[t * 3..t * 3 + 3].iter().chain(&m.reye_pose[t * 3..t * 3 + 3]).copied().collect::<Vec<_>>()).collect();
    let mut w = NpzWriter::new();
    w.add("gender", Array::string(m.gender.as_str()))
        .add("surface_model_type", Array::string("smplx"))
        .add("mocap_frame_rate", Array::scalar(m.fps))
        .add("mocap_time_length", Array::scalar(n as f64 / m.fps))
        .add("trans", Array::f64(&[n, 3], m.transl.clone()))
        .add("poses", Array::f64(&[n, 165], poses))
        .add("root_orient", Array::f64(&[n, 3], m.global_orient.clone()))
        .add("pose_body", Array::f64(&[n, 63], m.body_pose.clone()))
        .add("pose_hand", Array::f64(&[n, 90], hands))
        .add("pose_jaw", Array::f64(&[n, 3], m.jaw_pose.clone()))
        .add("pose_eye", Array::f64(&[n, 6], eyes))
        .add("betas", Array::f64(&[m.betas.len()], m.betas.clone()))
        .add("num_betas", Array::i64(&[], vec![m.betas.len() as i64]));
    w.write(path)?;
    Ok(())
}
