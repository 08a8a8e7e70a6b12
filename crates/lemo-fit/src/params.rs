//! Per-frame SMPL-X parameters of a motion in the camera frame (PROX's convention), as tensors
//! with time as the batch dimension.

use std::collections::BTreeMap;
use std::path::Path;

use lemo_io::{Array, Dim, Npz, NpzWriter};
use lemo_scene::prox::ProxFit;
use tch::{Device, Kind, Tensor};

use crate::error::{FitError, Result, input_err};
use crate::problem::PosePrior;

/// How the body pose is parameterised.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PoseParam {
    /// The pose prior's 32-d latent (LEMO / PROX with VPoser).
    Latent,
    /// 63 axis-angle values (when no pose prior is given).
    AxisAngle,
}

/// Parameter names, in [`MotionParams::tensors`] order.
pub const PARAM_NAMES: [&str; 10] = [
    "transl",
    "global_orient",
    "pose",
    "left_hand_pose",
    "right_hand_pose",
    "jaw_pose",
    "leye_pose",
    "reye_pose",
    "expression",
    "betas",
];

/// `[T, k]` f32 tensors, camera frame.
#[derive(Debug)]
pub struct MotionParams {
    pub pose_param: PoseParam,
    pub transl: Tensor,
    pub global_orient: Tensor,
    /// `[T, 32]` latent or `[T, 63]` axis-angle, see [`PoseParam`].
    pub pose: Tensor,
    pub left_hand_pose: Tensor,
    pub right_hand_pose: Tensor,
    pub jaw_pose: Tensor,
    pub leye_pose: Tensor,
    pub reye_pose: Tensor,
    pub expression: Tensor,
    pub betas: Tensor,
}

fn rows(v: &[Vec<f64>], width: usize, device: Device) -> Tensor {
    let flat: Vec<f32> = v
        .iter()
        .flat_map(|r| (0..width).map(move |k| r.get(k).copied().unwrap_or(0.0) as f32))
        .collect();
    Tensor::from_slice(&flat)
        .reshape([v.len() as i64, width as i64])
        .to_device(device)
}

/// Any tensor's values, flattened, as f64 on the CPU.
pub(crate) fn flat_f64(t: &Tensor) -> Result<Vec<f64>> {
    Ok(Vec::try_from(
        &t.detach()
            .to_kind(Kind::Double)
            .to_device(Device::Cpu)
            .reshape([-1]),
    )?)
}

fn to_rows(t: &Tensor) -> Result<Vec<Vec<f64>>> {
    let s = t.size();
    Ok(flat_f64(t)?
        .chunks_exact(s[1].max(1) as usize)
        .map(<[f64]>::to_vec)
        .collect())
}

impl MotionParams {
    pub fn frames(&self) -> usize {
        self.transl.size()[0] as usize
    }

    pub fn tensors(&self) -> [&Tensor; 10] {
        [
            &self.transl,
            &self.global_orient,
            &self.pose,
            &self.left_hand_pose,
            &self.right_hand_pose,
            &self.jaw_pose,
            &self.leye_pose,
            &self.reye_pose,
            &self.expression,
            &self.betas,
        ]
    }

    fn from_tensors(pose_param: PoseParam, t: [Tensor; 10]) -> MotionParams {
        let [
            transl,
            global_orient,
            pose,
            left_hand_pose,
            right_hand_pose,
            jaw_pose,
            leye_pose,
            reye_pose,
            expression,
            betas,
        ] = t;
        MotionParams {
            pose_param,
            transl,
            global_orient,
            pose,
            left_hand_pose,
            right_hand_pose,
            jaw_pose,
            leye_pose,
            reye_pose,
            expression,
            betas,
        }
    }

    fn map(&self, f: impl Fn(&Tensor) -> Tensor) -> MotionParams {
        let t = self.tensors();
        Self::from_tensors(self.pose_param, std::array::from_fn(|i| f(t[i])))
    }

    /// A detached copy of frames `start..start + len`.
    pub fn narrow(&self, start: usize, len: usize) -> MotionParams {
        self.map(|t| t.narrow(0, start as i64, len as i64).detach().copy())
    }

    /// A detached deep copy.
    pub fn copy(&self) -> MotionParams {
        self.map(|t| t.detach().copy())
    }

    /// A detached copy in which the parameters that `free` names are fresh leaves requiring
    /// gradients, and those leaves by name (what the optimisers update).
    pub fn with_leaves(
        &self,
        free: impl Fn(&str) -> bool,
    ) -> (MotionParams, BTreeMap<String, Tensor>) {
        let t = self.tensors();
        let p = Self::from_tensors(
            self.pose_param,
            std::array::from_fn(|i| {
                let c = t[i].detach().copy();
                if free(PARAM_NAMES[i]) {
                    c.set_requires_grad(true)
                } else {
                    c
                }
            }),
        );
        let named = PARAM_NAMES
            .iter()
            .zip(p.tensors())
            .filter(|(n, _)| free(n))
            .map(|(n, t)| (n.to_string(), t.shallow_clone()))
            .collect();
        (p, named)
    }

    /// Writes `src`'s frames into frames `start..start + src.frames()`.
    pub fn assign(&mut self, start: usize, src: &MotionParams) {
        let n = src.frames() as i64;
        let dst = self.tensors();
        tch::no_grad(|| {
            for (d, s) in dst.iter().zip(src.tensors()) {
                let mut view = d.narrow(0, start as i64, n);
                view.copy_(&s.detach());
            }
        });
    }

    /// Per-frame fits → parameters. Frames without a fit take the nearest earlier fit (or the
    /// first one). With a pose prior, the latent comes from `pose_embedding` when every fit has
    /// one of the right size, otherwise from encoding `body_pose`.
    pub fn from_fits(
        fits: &[ProxFit],
        prior: Option<&PosePrior>,
        hand_dim: usize,
        num_betas: usize,
        num_expression: usize,
        device: Device,
    ) -> Result<MotionParams> {
        if fits.is_empty() {
            return Err(FitError::Config {
                field: "recording".into(),
                message: "no frames".into(),
            });
        }
        let col = |f: &dyn Fn(&ProxFit) -> Vec<f64>, w: usize| {
            rows(&fits.iter().map(f).collect::<Vec<_>>(), w, device)
        };
        let body = col(&|f| f.body_pose.clone(), 63);
        let (pose_param, pose) = match prior {
            None => (PoseParam::AxisAngle, body),
            Some(p) => {
                let have = fits
                    .iter()
                    .all(|f| f.pose_embedding.as_ref().is_some_and(|z| z.len() == 32));
                let z = if have {
                    col(&|f| f.pose_embedding.clone().unwrap_or_default(), 32)
                } else {
                    p.encode(&body)?
                };
                (PoseParam::Latent, z)
            }
        };
        Ok(MotionParams {
            pose_param,
            transl: col(&|f| f.transl.to_vec(), 3),
            global_orient: col(&|f| f.global_orient.to_vec(), 3),
            pose,
            left_hand_pose: col(&|f| f.left_hand_pose.clone(), hand_dim),
            right_hand_pose: col(&|f| f.right_hand_pose.clone(), hand_dim),
            jaw_pose: col(&|f| f.jaw_pose.to_vec(), 3),
            leye_pose: col(&|f| f.leye_pose.to_vec(), 3),
            reye_pose: col(&|f| f.reye_pose.to_vec(), 3),
            expression: col(&|f| f.expression.clone(), num_expression),
            betas: col(&|f| f.betas.clone(), num_betas),
        })
    }

    /// The body model's inputs for these parameters with the axis-angle `body_pose` (per-frame
    /// betas as stored).
    pub fn body_params(&self, body_pose: Tensor) -> lemo_body::BodyParams {
        lemo_body::BodyParams {
            betas: Some(self.betas.shallow_clone()),
            expression: Some(self.expression.shallow_clone()),
            global_orient: Some(self.global_orient.shallow_clone()),
            body_pose: Some(body_pose),
            jaw_pose: Some(self.jaw_pose.shallow_clone()),
            leye_pose: Some(self.leye_pose.shallow_clone()),
            reye_pose: Some(self.reye_pose.shallow_clone()),
            left_hand_pose: Some(self.left_hand_pose.shallow_clone()),
            right_hand_pose: Some(self.right_hand_pose.shallow_clone()),
            transl: Some(self.transl.shallow_clone()),
        }
    }

    /// The axis-angle body pose `[T, 63]` (decoded through the pose prior for a latent).
    pub fn body_pose(&self, prior: Option<&PosePrior>) -> Result<Tensor> {
        match (self.pose_param, prior) {
            (PoseParam::AxisAngle, _) => Ok(self.pose.shallow_clone()),
            (PoseParam::Latent, Some(p)) => Ok(p.net.decode(&self.pose)?.body_pose),
            (PoseParam::Latent, None) => Err(FitError::Config {
                field: "pose prior".into(),
                message: "latent pose parameters need the pose prior".into(),
            }),
        }
    }

    /// Parameters → per-frame fits (body pose decoded; `pose_embedding` for a latent).
    pub fn to_fits(&self, prior: Option<&PosePrior>) -> Result<Vec<ProxFit>> {
        let body = to_rows(&tch::no_grad(|| self.body_pose(prior))?)?;
        let z = match self.pose_param {
            PoseParam::Latent => Some(to_rows(&self.pose)?),
            PoseParam::AxisAngle => None,
        };
        let [tr, go, _, lh, rh, jaw, le, re, ex, be] = self.tensors().map(to_rows);
        let (tr, go, lh, rh, jaw, le, re, ex, be) = (tr?, go?, lh?, rh?, jaw?, le?, re?, ex?, be?);
        let v3 = |v: &[f64]| [v[0], v[1], v[2]];
        Ok((0..self.frames())
            .map(|t| ProxFit {
                transl: v3(&tr[t]),
                global_orient: v3(&go[t]),
                betas: be[t].clone(),
                body_pose: body[t].clone(),
                pose_embedding: z.as_ref().map(|z| z[t].clone()),
                left_hand_pose: lh[t].clone(),
                right_hand_pose: rh[t].clone(),
                jaw_pose: v3(&jaw[t]),
                leye_pose: v3(&le[t]),
                reye_pose: v3(&re[t]),
                expression: ex[t].clone(),
            })
            .collect())
    }

    /// Writes every parameter as a `[T, k]` float32 array into `w`.
    pub fn add_to(&self, w: &mut NpzWriter) -> Result<()> {
        for (name, t) in PARAM_NAMES.iter().zip(self.tensors()) {
            let s = t.size();
            let v: Vec<f32> = Vec::try_from(
                &t.detach()
                    .to_kind(Kind::Float)
                    .to_device(Device::Cpu)
                    .reshape([-1]),
            )?;
            w.add(name, Array::f32(&[s[0] as usize, s[1] as usize], v));
        }
        w.add(
            "pose_param",
            Array::string(match self.pose_param {
                PoseParam::Latent => "latent",
                PoseParam::AxisAngle => "axis_angle",
            }),
        );
        Ok(())
    }

    /// Reads a `params.npz` that [`MotionParams::add_to`] wrote, taking the frame count and the
    /// widths from the file (every array `[T, k]` with the same `T`).
    pub fn load(path: &Path, device: Device) -> Result<MotionParams> {
        let npz = Npz::open(path)?;
        let mut widths = Vec::with_capacity(PARAM_NAMES.len());
        let mut frames = None;
        for name in PARAM_NAMES {
            let shape = npz.check_shape(name, &[Dim::Any, Dim::Any])?.shape.clone();
            let [t, k] = shape[..] else {
                return Err(input_err(
                    path,
                    format!("`{name}` has shape {shape:?}, expected [T, k]"),
                ));
            };
            if frames.is_some_and(|f| f != t) {
                return Err(input_err(
                    path,
                    format!("`{name}` has {t} frames, `transl` {}", frames.unwrap_or(0)),
                ));
            }
            frames = Some(t);
            widths.push(k);
        }
        let frames = frames.unwrap_or(0);
        let kind = if npz.string("pose_param")? == "latent" {
            PoseParam::Latent
        } else {
            PoseParam::AxisAngle
        };
        let like = Self::from_tensors(
            kind,
            std::array::from_fn(|i| Tensor::zeros([1, widths[i] as i64], (Kind::Float, device))),
        );
        Self::read(&npz, path, &like, frames, device)
    }

    /// Reads what [`MotionParams::add_to`] wrote; `like` gives the expected widths.
    pub fn read(
        npz: &Npz,
        path: &Path,
        like: &MotionParams,
        frames: usize,
        device: Device,
    ) -> Result<MotionParams> {
        let kind = match npz.string("pose_param")?.as_str() {
            "latent" => PoseParam::Latent,
            "axis_angle" => PoseParam::AxisAngle,
            other => {
                return Err(input_err(
                    path,
                    format!("`pose_param` is `{other}`, expected `latent` or `axis_angle`"),
                ));
            }
        };
        if kind != like.pose_param {
            return Err(input_err(
                path,
                format!(
                    "stored with pose parameters {kind:?}, this fit uses {:?}",
                    like.pose_param
                ),
            ));
        }
        let mut out = Vec::with_capacity(10);
        for (name, t) in PARAM_NAMES.iter().zip(like.tensors()) {
            let w = t.size()[1] as usize;
            let (_, v) = npz.f64(name, &[Dim::Is(frames), Dim::Is(w)])?;
            out.push(
                Tensor::from_slice(&v)
                    .to_kind(Kind::Float)
                    .reshape([frames as i64, w as i64])
                    .to_device(device),
            );
        }
        let arr: [Tensor; 10] = out
            .try_into()
            .map_err(|_| input_err(path, "parameter count"))?;
        Ok(Self::from_tensors(kind, arr))
    }
}
