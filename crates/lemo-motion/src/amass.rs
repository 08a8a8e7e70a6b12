//! The project's one reader of motion parameter files (AMASS's two flavours and plain SMPL-X
//! `poses` files, detected from the keys) and its writer of the SMPL-X G flavour (the output
//! format for motion). Every command that takes a motion reads it here.
//!
//! * SMPL-X G: `root_orient` `[N,3]`, `pose_body` `[N,63]`, `pose_hand` `[N,90]` (left | right),
//!   `pose_jaw` `[N,3]`, `pose_eye` `[N,6]` (left | right), `trans`, `betas`, `gender`,
//!   `mocap_frame_rate`; `poses` `[N,165]` and `surface_model_type` are written but not required,
//!   and hands, jaw and eyes rest when their keys are missing.
//! * SMPL-X poses: `poses` `[N,165]` = root 3 | body 63 | jaw 3 | left eye 3 | right eye 3 | left
//!   hand 45 | right hand 45 (SMPL-X's full-pose order), `trans` `[N,3]`.
//! * SMPL+H G: `poses` `[N,156]` = root 3 | body 63 | left hand 45 | right hand 45, `trans` `[N,3]`,
//!   `betas` `[B]`, `gender`, `mocap_framerate`. Jaw and eyes are zero. (LEMO feeds these parameters
//!   straight into SMPL-X, a known approximation, docs/method.md §3.1.)
//!
//! The frame rate is `mocap_frame_rate`, `mocap_framerate` or `fps` (whichever is present), or
//! [`ReadOptions::default_fps`]; it must lie in [`MIN_FPS`, `MAX_FPS`]. `gender` may be missing
//! (neutral) but must otherwise be male, female or neutral (byte strings are decoded); `betas` may
//! be missing (the mean shape). AMASS worlds are Z-up. Non-finite values are rejected naming the
//! key.

use std::path::Path;

use lemo_io::{Array, Dim, Npz, NpzWriter};

use crate::sequence::{BODY_POSE, Gender, HAND_POSE, SmplxMotion, UpAxis};
use crate::{MotionError, Result};

/// Which parameter layout a file has.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Flavour {
    /// AMASS SMPL+H G (`poses` `[N, 156]`).
    SmplhG,
    /// AMASS SMPL-X G (`root_orient`, `pose_body`, …).
    SmplxG,
    /// SMPL-X full poses (`poses` `[N, 165]`).
    SmplxPoses,
}

/// The slowest and fastest frame rates accepted (mocap runs at 30–480 fps).
pub const MIN_FPS: f64 = 1.0;
pub const MAX_FPS: f64 = 10_000.0;

/// Keys that may hold the frame rate, in the order they are looked for.
pub const FPS_KEYS: [&str; 3] = ["mocap_frame_rate", "mocap_framerate", "fps"];

/// Options of [`read_amass_with`].
#[derive(Clone, Copy, Debug, Default)]
pub struct ReadOptions {
    /// The frame rate of files that store none (otherwise such a file is an error).
    pub default_fps: Option<f64>,
}

/// Checks that `fps` is a usable frame rate; `what` names its source.
pub fn check_fps(what: &str, fps: f64) -> Result<f64> {
    if fps.is_finite() && (MIN_FPS..=MAX_FPS).contains(&fps) {
        Ok(fps)
    } else {
        Err(MotionError::BadFps {
            what: what.to_string(),
            fps,
        })
    }
}

/// Detects the flavour from the keys (and the `poses` width) of `npz`.
pub fn detect(npz: &Npz) -> Result<Flavour> {
    if npz.contains("root_orient") {
        return Ok(Flavour::SmplxG);
    }
    if let Ok(p) = npz.get("poses")
        && let [_, w] = p.shape[..]
    {
        match w {
            165 => return Ok(Flavour::SmplxPoses),
            156 => return Ok(Flavour::SmplhG),
            _ => {}
        }
    }
    if npz.contains("poses") {
        let n = npz.get("poses")?.shape.first().copied().unwrap_or(0);
        return Err(MotionError::Shape {
            what: format!("{}: key `poses`", npz.path.display()),
            expected: format!("[{n}, 165] (SMPL-X) or [{n}, 156] (SMPL+H)"),
            found: format!("{:?}", npz.get("poses")?.shape),
        });
    }
    let mut found: Vec<&str> = npz.keys().collect();
    found.extend(npz.skipped.iter().map(String::as_str));
    Err(MotionError::UnknownFlavour {
        path: npz.path.clone(),
        found: if found.is_empty() {
            "none".into()
        } else {
            found.join(", ")
        },
    })
}

/// Reads a motion file of any supported flavour.
pub fn read_amass(path: &Path) -> Result<SmplxMotion> {
    read_amass_with(path, &ReadOptions::default())
}

/// [`read_amass`] with options.
pub fn read_amass_with(path: &Path, opts: &ReadOptions) -> Result<SmplxMotion> {
    let npz = Npz::open(path)?;
    from_npz_with(&npz, opts)
}

/// Reads a motion from an opened `.npz`.
pub fn from_npz(npz: &Npz) -> Result<SmplxMotion> {
    from_npz_with(npz, &ReadOptions::default())
}

/// [`from_npz`] with options.
pub fn from_npz_with(npz: &Npz, opts: &ReadOptions) -> Result<SmplxMotion> {
    let flavour = detect(npz)?;
    let path = &npz.path;
    let fps = read_fps(npz, opts)?;
    let gender = read_gender(npz)?;
    let betas = if npz.contains("betas") {
        let a = npz.get("betas")?;
        npz.f64("betas", &vec![Dim::Any; a.shape.len()])?.1
    } else {
        Vec::new()
    };
    let (tshape, transl) = npz.f64("trans", &[Dim::Any, Dim::Is(3)])?;
    let n = tshape[0];
    if n == 0 {
        return Err(MotionError::BadValue {
            path: path.clone(),
            key: "trans".into(),
            message: "no frames".into(),
        });
    }
    let mut m = SmplxMotion::zeros(n, fps, gender, betas, UpAxis::Z);
    m.transl = transl;
    match flavour {
        Flavour::SmplhG => read_smplh_poses(npz, &mut m)?,
        Flavour::SmplxPoses => read_smplx_poses(npz, &mut m)?,
        Flavour::SmplxG => read_smplx_groups(npz, &mut m)?,
    }
    m.validate(&path.display().to_string())?;
    Ok(m)
}

fn read_fps(npz: &Npz, opts: &ReadOptions) -> Result<f64> {
    let path = npz.path.display();
    match FPS_KEYS.iter().find(|k| npz.contains(k)) {
        Some(key) => check_fps(&format!("{path}: key `{key}`"), npz.scalar(key)?),
        None => match opts.default_fps {
            Some(f) => check_fps(&format!("{path}: the given frame rate"), f),
            None => Err(MotionError::BadValue {
                path: npz.path.clone(),
                key: FPS_KEYS.join(" / "),
                message: "no frame rate stored (give one, e.g. --fps)".into(),
            }),
        },
    }
}

fn read_gender(npz: &Npz) -> Result<Gender> {
    if !npz.contains("gender") {
        return Ok(Gender::Neutral);
    }
    let s = npz.string("gender")?;
    Gender::parse(&s).ok_or_else(|| MotionError::BadValue {
        path: npz.path.clone(),
        key: "gender".into(),
        message: format!("`{s}` is not male, female or neutral"),
    })
}

/// Columns `a..b` of every row of a `[n, w]` array.
fn columns(v: &[f64], n: usize, w: usize, a: usize, b: usize) -> Vec<f64> {
    (0..n)
        .flat_map(|t| v[t * w + a..t * w + b].iter().copied())
        .collect()
}

fn frames(npz: &Npz, key: &str, n: usize, w: usize) -> Result<Vec<f64>> {
    Ok(npz.f64(key, &[Dim::Is(n), Dim::Is(w)])?.1)
}

fn read_smplh_poses(npz: &Npz, m: &mut SmplxMotion) -> Result<()> {
    let n = m.num_frames();
    let p = frames(npz, "poses", n, 156)?;
    m.global_orient = columns(&p, n, 156, 0, 3);
    m.body_pose = columns(&p, n, 156, 3, 66);
    m.left_hand_pose = columns(&p, n, 156, 66, 111);
    m.right_hand_pose = columns(&p, n, 156, 111, 156);
    Ok(())
}

fn read_smplx_poses(npz: &Npz, m: &mut SmplxMotion) -> Result<()> {
    let n = m.num_frames();
    let p = frames(npz, "poses", n, 165)?;
    m.global_orient = columns(&p, n, 165, 0, 3);
    m.body_pose = columns(&p, n, 165, 3, 66);
    m.jaw_pose = columns(&p, n, 165, 66, 69);
    m.leye_pose = columns(&p, n, 165, 69, 72);
    m.reye_pose = columns(&p, n, 165, 72, 75);
    m.left_hand_pose = columns(&p, n, 165, 75, 120);
    m.right_hand_pose = columns(&p, n, 165, 120, 165);
    Ok(())
}

/// `root_orient` and `pose_body` are required; `pose_hand`, `pose_jaw` and `pose_eye` are read
/// when present (files of body-only tools leave them out: the hands, jaw and eyes then rest).
fn read_smplx_groups(npz: &Npz, m: &mut SmplxMotion) -> Result<()> {
    let n = m.num_frames();
    m.global_orient = frames(npz, "root_orient", n, 3)?;
    m.body_pose = frames(npz, "pose_body", n, BODY_POSE)?;
    if npz.contains("pose_hand") {
        let h = frames(npz, "pose_hand", n, 2 * HAND_POSE)?;
        m.left_hand_pose = columns(&h, n, 90, 0, 45);
        m.right_hand_pose = columns(&h, n, 90, 45, 90);
    }
    if npz.contains("pose_jaw") {
        m.jaw_pose = frames(npz, "pose_jaw", n, 3)?;
    }
    if npz.contains("pose_eye") {
        let e = frames(npz, "pose_eye", n, 6)?;
        m.leye_pose = columns(&e, n, 6, 0, 3);
        m.reye_pose = columns(&e, n, 6, 3, 6);
    }
    Ok(())
}

/// Writes `m` as an AMASS SMPL-X G file, atomically. The motion must be Z-up (convert with
/// [`SmplxMotion::convert_up`] first: the conversion needs the pelvis rest joint).
pub fn write_smplx_g(path: &Path, m: &SmplxMotion) -> Result<()> {
    let w = smplx_g_arrays(m).map_err(|e| match e {
        MotionError::Invalid { message, .. } => crate::invalid(path.display().to_string(), message),
        other => other,
    })?;
    w.write(path)?;
    Ok(())
}

/// The arrays of an AMASS SMPL-X G file of `m`, for a caller that adds keys of its own before
/// writing (e.g. the ground truth of a synthetic recording).
pub fn smplx_g_arrays(m: &SmplxMotion) -> Result<NpzWriter> {
    let what = "SMPL-X G motion";
    m.validate(what)?;
    if m.up != UpAxis::Z {
        return Err(crate::invalid(
            what,
            "AMASS files are Z-up; convert the motion with convert_up(UpAxis::Z, ..) first",
        ));
    }
    let n = m.num_frames();
    let poses: Vec<f64> = (0..n).flat_map(|t| m.full_pose(t)).collect();
    let hands: Vec<f64> = (0..n)
        .flat_map(|t| {
            m.left_hand_pose[t * 45..(t + 1) * 45]
                .iter()
                .chain(&m.right_hand_pose[t * 45..(t + 1) * 45])
                .copied()
                .collect::<Vec<_>>()
        })
        .collect();
    let eyes: Vec<f64> = (0..n)
        .flat_map(|t| {
            m.leye_pose[t * 3..t * 3 + 3]
                .iter()
                .chain(&m.reye_pose[t * 3..t * 3 + 3])
                .copied()
                .collect::<Vec<_>>()
        })
        .collect();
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
    Ok(w)
}
