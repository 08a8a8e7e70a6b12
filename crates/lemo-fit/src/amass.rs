//! LEMO's AMASS mode (docs/method.md §7): body-surface markers as the observations, the 22
//! lower-body markers (and every contact input) occluded in all frames; the infilling prior,
//! fine-tuned on the clip's visible markers, fills them in and predicts foot contacts; then a
//! per-frame fit to the infilled markers (§7) and a temporal fit of all frames with the
//! contact-aware foot term and `E_smooth` (§7).
//!
//! Differences from LEMO's scripts, on purpose: the fit runs in the clip's world frame (LEMO fits
//! in the floor-shifted canonical frame; the infilled markers are mapped back instead), the global
//! orientation is axis-angle (LEMO: 6D), the hands are the model's own hand parameters, the
//! facing direction of the infilling input is the smoothed one (LEMO's AMASS loader uses the
//! unsmoothed one, a quirk), and the per-frame start of frame 0 is built from the infilled
//! shoulder markers (LEMO starts from a fixed pose in its canonical frame).

use glam::DVec3;
use lemo_body::BodyParams;
use lemo_motion::repr::{AMASS_OCCLUDED, LSHO, N_SSM2, RSHO};
use lemo_motion::{SmplxMotion, UpAxis};
use lemo_prior::energy::SmoothEnergy;
use tch::{Device, Kind, Tensor};

use crate::config::{AmassPerFrameConfig, AmassTemporalConfig, OptimizerConfig};
use crate::error::{FitError, Result};
use crate::infill;
use crate::objective::InfillTargets;
use crate::optim::Adam;
use crate::params::flat_f64 as flat;
use crate::problem::{BodyAssets, InfillPrior, PosePrior};

/// What an AMASS fit needs.
#[derive(Debug)]
pub struct MarkerFit<'a> {
    pub body: &'a BodyAssets,
    pub smooth: &'a SmoothEnergy,
    pub pose_prior: Option<&'a PosePrior>,
    pub infill: &'a InfillPrior,
    pub fps: f64,
    pub finetune_steps: usize,
    pub finetune_lr: f64,
    pub device: Device,
}

/// A fitted clip: per-frame (T − 1 frames, as LEMO's 119 of 120) world-frame motion, the
/// infilled targets and contacts, and the loss logs.
#[derive(Debug)]
pub struct AmassResult {
    pub perframe: SmplxMotion,
    pub temporal: SmplxMotion,
    /// Infilled markers `[T−1, 67, 3]` (world) and their occlusion (true = occluded in the input).
    pub targets: Vec<f64>,
    pub occluded_markers: Vec<usize>,
    pub contacts: Vec<[bool; 4]>,
    pub perframe_losses: Vec<f64>,
    pub temporal_losses: Vec<f64>,
    pub finetune_losses: Vec<f64>,
}

/// Per-frame parameters being fitted.
struct Vars {
    transl: Tensor,
    orient: Tensor,
    pose: Tensor,
    lhand: Tensor,
    rhand: Tensor,
}

impl Vars {
    fn map(&self, f: impl Fn(&Tensor) -> Tensor) -> Vars {
        Vars {
            transl: f(&self.transl),
            orient: f(&self.orient),
            pose: f(&self.pose),
            lhand: f(&self.lhand),
            rhand: f(&self.rhand),
        }
    }

    /// Fresh leaves requiring gradients.
    fn leaves(&self) -> Vars {
        self.map(|x| x.detach().copy().set_requires_grad(true))
    }

    fn detached(&self) -> Vars {
        self.map(Tensor::detach)
    }

    fn copy(&self) -> Vars {
        self.map(Tensor::copy)
    }

    /// The leaves by name, for the optimiser.
    fn named(&self) -> std::collections::BTreeMap<String, Tensor> {
        [
            // the names of `crate::params::PARAM_NAMES`, which `LrScale` maps
            ("transl", &self.transl),
            ("global_orient", &self.orient),
            ("pose", &self.pose),
            ("left_hand_pose", &self.lhand),
            ("right_hand_pose", &self.rhand),
        ]
        .into_iter()
        .map(|(k, t)| (k.to_string(), t.shallow_clone()))
        .collect()
    }
}

impl<'a> MarkerFit<'a> {
    fn body_pose(&self, pose: &Tensor) -> Result<Tensor> {
        match self.pose_prior {
            Some(p) => Ok(p.net.decode(pose)?.body_pose),
            None => Ok(pose.shallow_clone()),
        }
    }

    fn forward(&self, v: &Vars, betas: &Tensor) -> Result<(Tensor, Tensor)> {
        let out = self.body.model.forward(&BodyParams {
            betas: Some(betas.shallow_clone()),
            global_orient: Some(v.orient.shallow_clone()),
            body_pose: Some(self.body_pose(&v.pose)?),
            left_hand_pose: Some(v.lhand.shallow_clone()),
            right_hand_pose: Some(v.rhand.shallow_clone()),
            transl: Some(v.transl.shallow_clone()),
            ..Default::default()
        })?;
        Ok((out.vertices, out.joints))
    }

    fn priors(&self, v: &Vars, betas: &Tensor, pose_w: f64, shape_w: f64, hand_w: f64) -> Tensor {
        let hands = Tensor::cat(&[&v.lhand, &v.rhand], 1);
        v.pose.square().mean(Kind::Float) * pose_w
            + betas.square().mean(Kind::Float) * shape_w
            + hands.square().mean(Kind::Float) * hand_w
    }

    /// Checks that `gt` is a Z-up motion of at least 11 frames.
    fn check_input(gt: &SmplxMotion) -> Result<()> {
        if gt.up != UpAxis::Z {
            return Err(FitError::Config {
                field: "motion".into(),
                message: "AMASS motions are Z-up".into(),
            });
        }
        let t_n = gt.num_frames();
        if t_n < 11 {
            return Err(FitError::Config {
                field: "motion".into(),
                message: format!("{t_n} frames: at least 11 are needed"),
            });
        }
        Ok(())
    }

    /// The observations (the ground truth's 67 markers, the lower body occluded in every frame),
    /// infilled by the fine-tuned prior: the targets `[T−1, 67, 3]` with the contacts, and the
    /// fine-tuning log.
    fn infilled_targets(&self, gt: &SmplxMotion) -> Result<(InfillTargets, infill::FinetuneLog)> {
        let t_n = gt.num_frames();
        let gt_out = lemo_motion::posed::forward_motion(&self.body.model, gt)?;
        let markers = flat(&gt_out.vertices.index_select(1, &self.body.markers67))?;
        let joints = flat(&gt_out.joints.narrow(1, 0, 3))?;
        let pelvis: Vec<DVec3> = joints
            .chunks_exact(9)
            .map(|c| DVec3::new(c[0], c[1], c[2]))
            .collect();
        let hips0 = [
            DVec3::new(joints[3], joints[4], joints[5]),
            DVec3::new(joints[6], joints[7], joints[8]),
        ];
        let mut visible = vec![true; t_n * N_SSM2];
        for t in 0..t_n {
            for &k in &AMASS_OCCLUDED {
                visible[t * N_SSM2 + k] = false;
            }
        }
        infill::targets(
            self.infill,
            &markers,
            &pelvis,
            hips0,
            &visible,
            self.finetune_steps,
            self.finetune_lr,
            self.device,
        )?
        .ok_or_else(|| FitError::Config {
            field: "mask".into(),
            message: "no marker is occluded".into(),
        })
    }

    /// Frame 0's start: facing from the infilled shoulders, the translation that puts the rest
    /// markers' centroid on the infilled ones' (SMPL-X rotates about the rest pelvis:
    /// `v = R·(v_rest − j0) + j0 + t`), mean pose.
    fn first_frame_start(&self, tgt: &Tensor, betas1: &Tensor) -> Result<Vars> {
        let dev = self.device;
        let tgt_v = flat(tgt)?;
        let m0 = |k: usize| DVec3::new(tgt_v[3 * k], tgt_v[3 * k + 1], tgt_v[3 * k + 2]);
        let right = ((m0(RSHO) - m0(LSHO)) * DVec3::new(1.0, 1.0, 0.0)).normalize_or(DVec3::X);
        let up = DVec3::Z;
        let fwd = up.cross(right);
        let r0 = glam::DMat3::from_cols(-right, up, fwd); // body x = left, y = up, z = forward
        let aa0 = lemo_body::rotation::cpu::mat3_to_axis_angle(r0);
        let centroid = (0..N_SSM2).map(m0).fold(DVec3::ZERO, |a, b| a + b) / N_SSM2 as f64;
        let rest = tch::no_grad(|| {
            self.body.model.forward(&BodyParams {
                betas: Some(betas1.shallow_clone()),
                ..Default::default()
            })
        })?;
        let rest_c = flat(
            &rest
                .vertices
                .index_select(1, &self.body.markers67)
                .mean_dim([1i64].as_slice(), false, Kind::Float),
        )?;
        let j0 = flat(&rest.joints.get(0).get(0))?;
        let (rest_c, j0) = (
            DVec3::new(rest_c[0], rest_c[1], rest_c[2]),
            DVec3::new(j0[0], j0[1], j0[2]),
        );
        let transl0 = centroid - r0 * (rest_c - j0) - j0;
        let pose_w = if self.pose_prior.is_some() { 32 } else { 63 };
        let hand_w = self.body.hand_dim as i64;
        let vec1 = |v: [f64; 3]| {
            Tensor::from_slice(&v)
                .to_kind(Kind::Float)
                .reshape([1, 3])
                .to_device(dev)
        };
        Ok(Vars {
            transl: vec1(transl0.to_array()),
            orient: vec1(aa0.to_array()),
            pose: Tensor::zeros([1, pose_w], (Kind::Float, dev)),
            lhand: Tensor::zeros([1, hand_w], (Kind::Float, dev)),
            rhand: Tensor::zeros([1, hand_w], (Kind::Float, dev)),
        })
    }

    /// One frame fitted to its infilled markers from `start` with Adam: the result and the final
    /// loss.
    fn fit_frame(
        &self,
        t: usize,
        start: &Vars,
        target: &Tensor,
        betas1: &Tensor,
        cfg: &AmassPerFrameConfig,
    ) -> Result<(Vars, f64)> {
        let opt_cfg = if t == 0 {
            &cfg.first_frame
        } else {
            &cfg.later_frames
        };
        let (OptimizerConfig::Adam { iterations, .. }, Some(mut adam)) = (opt_cfg, opt_cfg.adam())
        else {
            return Err(FitError::Config {
                field: "amass_perframe.first_frame.kind".into(),
                message: "AMASS fitting runs Adam".into(),
            });
        };
        let v = start.leaves();
        let named = v.named();
        let mut last = f64::NAN;
        for it in 0..*iterations {
            Adam::zero_grad(&named);
            let (verts, _) = self.forward(&v, betas1)?;
            let m = verts.index_select(1, &self.body.markers67);
            let e = (m - target).abs().mean(Kind::Float) * cfg.marker
                + self.priors(&v, betas1, cfg.pose, cfg.shape, cfg.hand);
            last = e.double_value(&[]);
            if !last.is_finite() {
                return Err(FitError::NonFinite {
                    what: format!("AMASS per-frame loss, frame {t}, iteration {it}"),
                    value: last,
                });
            }
            e.backward();
            adam.lr = opt_cfg.lr_at(it);
            adam.update(&named);
        }
        Ok((v.detached(), last))
    }

    /// Every frame fitted in turn, warm-started from the previous one: the frames stacked and the
    /// final loss per frame.
    fn fit_frames(
        &self,
        tgt: &Tensor,
        betas1: &Tensor,
        cfg: &AmassPerFrameConfig,
    ) -> Result<(Vars, Vec<f64>)> {
        let n = tgt.size()[0] as usize;
        let mut cur = self.first_frame_start(tgt, betas1)?;
        let (mut frames, mut losses) = (Vec::with_capacity(n), Vec::with_capacity(n));
        for t in 0..n {
            let (v, last) =
                self.fit_frame(t, &cur, &tgt.get(t as i64).unsqueeze(0), betas1, cfg)?;
            losses.push(last);
            frames.push(v.copy());
            cur = v;
        }
        let cat = |f: &dyn Fn(&Vars) -> &Tensor| {
            Tensor::cat(&frames.iter().map(f).collect::<Vec<_>>(), 0)
        };
        let stacked = Vars {
            transl: cat(&|v| &v.transl),
            orient: cat(&|v| &v.orient),
            pose: cat(&|v| &v.pose),
            lhand: cat(&|v| &v.lhand),
            rhand: cat(&|v| &v.rhand),
        };
        Ok((stacked, losses))
    }

    /// The temporal fit of all frames from the per-frame result: markers, priors, the
    /// contact-aware foot term (the predicted contacts) and `E_smooth`.
    fn fit_temporal(
        &self,
        start: &Vars,
        targets: &InfillTargets,
        betas1: &Tensor,
        cfg: &AmassTemporalConfig,
    ) -> Result<(Vars, Vec<f64>)> {
        let (OptimizerConfig::Adam { iterations, .. }, Some(mut adam)) =
            (&cfg.optimizer, cfg.optimizer.adam())
        else {
            return Err(FitError::Config {
                field: "amass_temporal.optimizer.kind".into(),
                message: "AMASS fitting runs Adam".into(),
            });
        };
        let v = start.leaves();
        let named = v.named();
        let foot_cfg = lemo_scene::losses::FootContactConfig {
            weight: cfg.foot,
            speed_threshold_mps: cfg.foot_speed_threshold_m_per_s,
            fps: self.fps,
        };
        let tgt = &targets.markers;
        // contacts of frames 0..n−1 (the foot term needs n − 1 velocity rows)
        let labels = targets.contacts.narrow(0, 0, tgt.size()[0] - 1);
        let mut losses = Vec::with_capacity(*iterations);
        for it in 0..*iterations {
            Adam::zero_grad(&named);
            let (verts, joints) = self.forward(&v, betas1)?;
            let m = verts.index_select(1, &self.body.markers67);
            let mut e = (m - tgt).abs().mean(Kind::Float) * cfg.marker
                + self.priors(&v, betas1, cfg.pose, cfg.shape, cfg.hand);
            if cfg.foot > 0.0 {
                e += lemo_scene::losses::foot_contact(
                    &verts,
                    &self.body.foot_parts,
                    &labels,
                    &foot_cfg,
                )?;
            }
            if cfg.smooth > 0.0 {
                let m81 = verts.index_select(1, &self.body.markers81);
                e += self.smooth.energy(&m81, &joints)? * cfg.smooth;
            }
            let val = e.double_value(&[]);
            if !val.is_finite() {
                return Err(FitError::NonFinite {
                    what: format!("AMASS temporal loss, iteration {it}"),
                    value: val,
                });
            }
            losses.push(val);
            e.backward();
            adam.lr = cfg.optimizer.lr_at(it);
            adam.update(&named);
        }
        Ok((v.detached(), losses))
    }

    /// Fits `gt` (a Z-up world motion of T >= 11 frames, e.g. a 120-frame LEMO clip).
    pub fn fit(
        &self,
        gt: &SmplxMotion,
        perframe: &AmassPerFrameConfig,
        temporal: &AmassTemporalConfig,
    ) -> Result<AmassResult> {
        Self::check_input(gt)?;
        let nb = self.body.model.num_betas();
        let mut betas_v = gt.betas.clone();
        betas_v.resize(nb, 0.0);
        let betas1 = Tensor::from_slice(&betas_v)
            .to_kind(Kind::Float)
            .reshape([1, nb as i64])
            .to_device(self.device);
        let (targets, ft) = self.infilled_targets(gt)?;
        let (stacked, pf_losses) = self.fit_frames(&targets.markers, &betas1, perframe)?;
        let perframe_motion = self.to_motion(&stacked, &betas_v, gt)?;
        let (fitted, t_losses) = self.fit_temporal(&stacked, &targets, &betas1, temporal)?;
        let temporal_motion = self.to_motion(&fitted, &betas_v, gt)?;
        let c = flat(&targets.contacts)?;
        Ok(AmassResult {
            perframe: perframe_motion,
            temporal: temporal_motion,
            targets: flat(&targets.markers)?,
            occluded_markers: AMASS_OCCLUDED.to_vec(),
            contacts: c
                .chunks_exact(4)
                .map(|r| [r[0] > 0.5, r[1] > 0.5, r[2] > 0.5, r[3] > 0.5])
                .collect(),
            perframe_losses: pf_losses,
            temporal_losses: t_losses,
            finetune_losses: ft.losses,
        })
    }

    fn to_motion(&self, v: &Vars, betas: &[f64], gt: &SmplxMotion) -> Result<SmplxMotion> {
        let n = v.transl.size()[0] as usize;
        let mut m = SmplxMotion::zeros(n, gt.fps, gt.gender, betas.to_vec(), UpAxis::Z);
        m.transl = flat(&v.transl)?;
        m.global_orient = flat(&v.orient)?;
        m.body_pose = flat(&tch::no_grad(|| self.body_pose(&v.pose))?)?;
        let (l, r) = self.body.model.absolute_hand_poses(&v.lhand, &v.rhand);
        m.left_hand_pose = flat(&l)?;
        m.right_hand_pose = flat(&r)?;
        Ok(m)
    }
}

/// The metrics of a fitted clip against the ground truth's first `fit.num_frames()` frames: the
/// 22 body joints, and the 67 SSM2 markers split by `occluded` (the markers occluded in every
/// frame) — one `lemo_eval::Metrics`, as every evaluation writes.
pub fn clip_metrics(
    body: &BodyAssets,
    fit: &SmplxMotion,
    gt: &SmplxMotion,
    occluded: &[usize],
) -> Result<lemo_eval::Metrics> {
    use lemo_eval::{EvalMotion, EvalOptions, PointArray};
    let n = fit.num_frames();
    if gt.num_frames() < n {
        return Err(FitError::Config {
            field: "motion".into(),
            message: format!("{} ground-truth frames for {n} fitted", gt.num_frames()),
        });
    }
    let pose = |m: &SmplxMotion| -> Result<EvalMotion> {
        let out = lemo_motion::posed::forward_motion(&body.model, m)?;
        let joints = PointArray::from_tensor(&out.joints)?;
        let markers = PointArray::from_tensor(&out.vertices.index_select(1, &body.markers67))?;
        Ok(EvalMotion::from_points(
            joints,
            None,
            Some(markers),
            Some(m.fps),
        ))
    };
    let (p, g) = (pose(fit)?, pose(&gt.slice(0, n))?);
    let mask = lemo_body::MarkerMask::occluding(n, N_SSM2, occluded)?;
    let opts = EvalOptions {
        fps: Some(fit.fps),
        marker_mask: Some(mask),
        ..EvalOptions::default()
    };
    Ok(lemo_eval::evaluate(&p, &g, &opts)?)
}
