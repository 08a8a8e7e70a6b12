//! Stage outputs: the fitted motion in the world frame as an AMASS SMPL-X G `.npz`, the
//! camera-frame parameters (the next stage's start, and what `--resume` reloads), loss curves as
//! CSV, and checksums for the metadata.

use std::path::Path;

use glam::{DMat3, DVec3};
use lemo_body::BodyParams;
use lemo_body::rotation::cpu::{axis_angle_to_mat3, mat3_to_axis_angle};
use lemo_io::{Npz, NpzWriter};
use lemo_motion::{Gender, SmplxMotion, UpAxis};
use tch::{Device, Kind};

use crate::error::Result;
use crate::params::{MotionParams, flat_f64 as flat};
use crate::problem::Problem;

/// The motion in the recording's world frame (z-up), AMASS conventions (absolute hand poses).
/// SMPL-X rotates about the rest pelvis `j0`, so `R_w = R_c2w·R` and `t_w = R_c2w·(j0 + t) + t_c2w − j0`.
pub fn world_motion(problem: &Problem, p: &MotionParams) -> Result<SmplxMotion> {
    let n = p.frames();
    let betas_mean = p.betas.mean_dim([0i64].as_slice(), true, Kind::Float);
    let rest = tch::no_grad(|| {
        problem.body.model.forward(&BodyParams {
            betas: Some(betas_mean.shallow_clone()),
            ..Default::default()
        })
    })?;
    let j0 = flat(&rest.joints.get(0).get(0))?;
    let j0 = DVec3::new(j0[0], j0[1], j0[2]);
    let c = &problem.cam2world;
    let r = DMat3::from_cols_array_2d(&c.r).transpose(); // rows → glam's columns
    let tc = DVec3::from_array(c.t);
    let orient = flat(&p.global_orient)?;
    let transl = flat(&p.transl)?;
    let mut m = SmplxMotion::zeros(
        n,
        problem.fps,
        Gender::Neutral,
        flat(&betas_mean)?,
        UpAxis::Z,
    );
    for t in 0..n {
        let ro = r * axis_angle_to_mat3(DVec3::new(
            orient[3 * t],
            orient[3 * t + 1],
            orient[3 * t + 2],
        ));
        m.global_orient[3 * t..3 * t + 3].copy_from_slice(&mat3_to_axis_angle(ro).to_array());
        let tw =
            r * (j0 + DVec3::new(transl[3 * t], transl[3 * t + 1], transl[3 * t + 2])) + tc - j0;
        m.transl[3 * t..3 * t + 3].copy_from_slice(&tw.to_array());
    }
    m.body_pose = flat(&tch::no_grad(|| p.body_pose(problem.pose_prior.as_ref()))?)?;
    let (lh, rh) = problem
        .body
        .model
        .absolute_hand_poses(&p.left_hand_pose, &p.right_hand_pose);
    m.left_hand_pose = flat(&lh)?;
    m.right_hand_pose = flat(&rh)?;
    m.jaw_pose = flat(&p.jaw_pose)?;
    m.leye_pose = flat(&p.leye_pose)?;
    m.reye_pose = flat(&p.reye_pose)?;
    Ok(m)
}

/// Writes `<dir>/motion.npz` (AMASS SMPL-X G, world) and `<dir>/params.npz` (camera frame).
pub fn write_stage(dir: &Path, problem: &Problem, p: &MotionParams) -> Result<()> {
    std::fs::create_dir_all(dir).map_err(|e| lemo_io::IoError::Io {
        path: dir.to_path_buf(),
        source: e,
    })?;
    lemo_motion::amass::write_smplx_g(&dir.join("motion.npz"), &world_motion(problem, p)?)?;
    let mut w = NpzWriter::new();
    p.add_to(&mut w)?;
    w.write(dir.join("params.npz"))?;
    Ok(())
}

/// Reads `<dir>/params.npz` if present.
pub fn read_stage(
    dir: &Path,
    problem: &Problem,
    like: &MotionParams,
) -> Result<Option<MotionParams>> {
    let path = dir.join("params.npz");
    if !path.exists() {
        return Ok(None);
    }
    Ok(Some(MotionParams::read(
        &Npz::open(&path)?,
        &path,
        like,
        problem.frames,
        problem.device,
    )?))
}

/// Writes a CSV (header + rows) atomically.
pub fn write_csv(path: &Path, header: &[String], rows: &[Vec<String>]) -> Result<()> {
    let mut s = header.join(",");
    s.push('\n');
    for r in rows {
        s.push_str(&r.join(","));
        s.push('\n');
    }
    Ok(lemo_io::write_atomic_bytes(path, s.as_bytes())?)
}

/// FNV-1a (64-bit) of a byte string, as 16 hex digits: the checksums of the metadata and of the
/// resume signatures.
pub fn fnv1a64(bytes: &[u8]) -> String {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for b in bytes {
        h ^= u64::from(*b);
        h = h.wrapping_mul(0x0100_0000_01b3);
    }
    format!("{h:016x}")
}

/// [`fnv1a64`] of a file.
pub fn file_checksum(path: &Path) -> Result<String> {
    let b = std::fs::read(path).map_err(|e| lemo_io::IoError::Io {
        path: path.to_path_buf(),
        source: e,
    })?;
    Ok(fnv1a64(&b))
}

/// A tensor's values as float32, little-endian bytes (what the checksums hash).
fn f32_bytes(t: &tch::Tensor) -> Result<Vec<u8>> {
    let v: Vec<f32> = Vec::try_from(
        &t.detach()
            .to_kind(Kind::Float)
            .to_device(Device::Cpu)
            .reshape([-1]),
    )?;
    Ok(v.iter().flat_map(|x| x.to_le_bytes()).collect())
}

/// [`fnv1a64`] of parameters (their float32 values).
pub fn params_checksum(p: &MotionParams) -> Result<String> {
    let mut bytes = Vec::new();
    for t in p.tensors() {
        bytes.extend(f32_bytes(t)?);
    }
    Ok(fnv1a64(&bytes))
}

/// [`fnv1a64`] of one tensor (its float32 values).
pub fn tensor_checksum(t: &tch::Tensor) -> Result<String> {
    Ok(fnv1a64(&f32_bytes(t)?))
}
