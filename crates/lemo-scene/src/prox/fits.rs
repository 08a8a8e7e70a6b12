//! Per-frame PROX-D SMPL-X fits (`PROXD/<rec>/results/<stem>/000.pkl`, converted to `000.npz` by
//! `py/convert_prox.py`). Arrays are stored with a leading batch dimension of 1 (`[1, n]`); `[n]`
//! is accepted too.

use std::path::Path;

use lemo_io::{Array, Dim, Npz, NpzWriter};

use crate::{Result, SceneError};

/// One frame's SMPL-X parameters (axis-angle; hands as PCA coefficients in PROX-D).
#[derive(Clone, Debug, PartialEq)]
pub struct ProxFit {
    pub transl: [f64; 3],
    pub global_orient: [f64; 3],
    pub betas: Vec<f64>,
    /// 63 (21 joints × axis-angle).
    pub body_pose: Vec<f64>,
    /// VPoser v1.0 latent (32), when present.
    pub pose_embedding: Option<Vec<f64>>,
    pub left_hand_pose: Vec<f64>,
    pub right_hand_pose: Vec<f64>,
    pub jaw_pose: [f64; 3],
    pub leye_pose: [f64; 3],
    pub reye_pose: [f64; 3],
    pub expression: Vec<f64>,
}

fn vector(npz: &Npz, key: &str, len: Option<usize>) -> Result<Vec<f64>> {
    let a = npz.get(key)?;
    let shape_ok = match a.shape.as_slice() {
        [n] => len.is_none_or(|l| *n == l),
        [1, n] => len.is_none_or(|l| *n == l),
        _ => false,
    };
    if !shape_ok {
        return Err(SceneError::Npy(lemo_io::IoError::ShapeMismatch {
            path: npz.path.clone(),
            key: key.into(),
            expected: match len {
                Some(l) => format!("[1, {l}] or [{l}]"),
                None => "[1, N] or [N]".into(),
            },
            found: a.shape.clone(),
        }));
    }
    let shape = a.shape.clone();
    let dims: Vec<Dim> = shape.iter().map(|&d| Dim::Is(d)).collect();
    Ok(npz.f64(key, &dims)?.1)
}

fn vec3(npz: &Npz, key: &str) -> Result<[f64; 3]> {
    let v = vector(npz, key, Some(3))?;
    Ok([v[0], v[1], v[2]])
}

fn opt<T>(npz: &Npz, key: &str, f: impl Fn(&Npz, &str) -> Result<T>, default: T) -> Result<T> {
    if npz.contains(key) {
        f(npz, key)
    } else {
        Ok(default)
    }
}

impl ProxFit {
    /// Reads a converted fit. Required: `transl`, `global_orient`, `betas`, `body_pose`; the
    /// others default to zeros / empty when absent.
    pub fn load(path: &Path) -> Result<ProxFit> {
        let npz = Npz::open(path)?;
        Ok(ProxFit {
            transl: vec3(&npz, "transl")?,
            global_orient: vec3(&npz, "global_orient")?,
            betas: vector(&npz, "betas", None)?,
            body_pose: vector(&npz, "body_pose", Some(63))?,
            pose_embedding: if npz.contains("pose_embedding") {
                Some(vector(&npz, "pose_embedding", None)?)
            } else {
                None
            },
            left_hand_pose: opt(
                &npz,
                "left_hand_pose",
                |n, k| vector(n, k, None),
                Vec::new(),
            )?,
            right_hand_pose: opt(
                &npz,
                "right_hand_pose",
                |n, k| vector(n, k, None),
                Vec::new(),
            )?,
            jaw_pose: opt(&npz, "jaw_pose", vec3, [0.0; 3])?,
            leye_pose: opt(&npz, "leye_pose", vec3, [0.0; 3])?,
            reye_pose: opt(&npz, "reye_pose", vec3, [0.0; 3])?,
            expression: opt(&npz, "expression", |n, k| vector(n, k, None), Vec::new())?,
        })
    }

    /// Writes the fit as `.npz` with PROX's `[1, n]` shapes (float64), atomically.
    pub fn save(&self, path: &Path) -> Result<()> {
        let mut w = NpzWriter::new();
        let row = |v: &[f64]| Array::f64(&[1, v.len()], v.to_vec());
        w.add("transl", row(&self.transl))
            .add("global_orient", row(&self.global_orient))
            .add("betas", row(&self.betas))
            .add("body_pose", row(&self.body_pose))
            .add("left_hand_pose", row(&self.left_hand_pose))
            .add("right_hand_pose", row(&self.right_hand_pose))
            .add("jaw_pose", row(&self.jaw_pose))
            .add("leye_pose", row(&self.leye_pose))
            .add("reye_pose", row(&self.reye_pose))
            .add("expression", row(&self.expression))
            .add(
                "camera_rotation",
                Array::f64(
                    &[1, 3, 3],
                    vec![1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
                ),
            )
            .add("camera_translation", row(&[0.0; 3]));
        if let Some(z) = &self.pose_embedding {
            w.add("pose_embedding", row(z));
        }
        Ok(w.write(path)?)
    }
}
