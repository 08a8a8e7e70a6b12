//! Stage 1: per-frame fitting, PROX-D's (docs/method.md §5): every observed frame is fitted to its
//! 2D keypoints and, where the recording has depth images, to the person's depth points
//! (scan-to-mesh, mesh-to-scan; [`crate::scan`]), with L-BFGS and a strong-Wolfe line search over a
//! schedule of phases. A frame started from scratch gets PROX-D's initialisation: the mean pose
//! with its pelvis at the mean of the frame's depth points (without depth: the similar-triangles
//! guess), the camera/orientation fit `E_init` on the torso keypoints, and on side views a second
//! fit turned by 180°, the lower final loss winning. Or the recording's own per-frame fits are
//! taken as they are (`source = "import"`).

use glam::DVec3;
use lemo_body::rotation::cpu::{axis_angle_to_mat3, mat3_to_axis_angle};
use lemo_scene::losses::ContactConfig;
use lemo_scene::prox::ProxFit;
use tch::{Kind, Tensor};

use crate::config::{OptimizerConfig, Stage1Config, Stage1Phase, Stage1Source, Stage1Start};
use crate::error::{FitError, Result, input_err};
use crate::objective::{DataTerm, Targets, Weights, energy, keypoint_weights};
use crate::optim::{
    Lbfgs, LbfgsConfig, MAX_NAN_RETRIES, flat_params, lbfgs_with_rollback, set_flat,
};
use crate::params::{MotionParams, flat_f64};
use crate::problem::Problem;
use crate::scan::{DepthAvailability, DepthWeights, FrameScan, Visibility, visibility};

/// OpenPose BODY_25 slots of the torso: right/left shoulder, right/left hip, mid-hip.
const R_SHOULDER: usize = 2;
const L_SHOULDER: usize = 5;
const MID_HIP: usize = 8;
const R_HIP: usize = 9;
const L_HIP: usize = 12;
/// The keypoints of PROX's camera/orientation initialisation.
const INIT_KEYPOINTS: [usize; 4] = [R_HIP, L_HIP, R_SHOULDER, L_SHOULDER];
/// The shoulder–hip pairs of PROX's similar-triangles depth guess.
const GUESS_PAIRS: [(usize, usize); 2] = [(L_SHOULDER, L_HIP), (R_SHOULDER, R_HIP)];
/// The start orientation: upright (camera y points down) and facing the camera.
const UPRIGHT_FACING_CAMERA: [f64; 3] = [std::f64::consts::PI, 0.0, 0.0];

/// Initial parameters for every frame: the recording's fits (frames without one take the
/// previous frame's), or, when the recording has none, every frame's from-scratch start (the mean
/// pose at the frame's initial translation). This is Stage 1's result with `source = "import"`.
pub fn initial_params(problem: &Problem) -> Result<MotionParams> {
    if let Some(first) = problem.rec.fits.iter().flatten().next().cloned() {
        let mut last = first;
        let fits: Vec<ProxFit> = problem
            .rec
            .fits
            .iter()
            .map(|f| {
                if let Some(f) = f {
                    last = f.clone();
                }
                last.clone()
            })
            .collect();
        return params_of(problem, &fits);
    }
    let start = StartModel::new(problem)?;
    let mut fits = Vec::with_capacity(problem.frames);
    for t in 0..problem.frames {
        let scan = problem.frame_scan(t, 1)?;
        fits.push(start.fit_at(start.initial_pelvis(problem, t, scan.as_ref())));
    }
    params_of(problem, &fits)
}

fn params_of(problem: &Problem, fits: &[ProxFit]) -> Result<MotionParams> {
    let m = &problem.body.model;
    MotionParams::from_fits(
        fits,
        problem.pose_prior.as_ref(),
        problem.body.hand_dim,
        m.num_betas(),
        m.num_expression(),
        problem.device,
    )
}

/// The mean-pose body a from-scratch frame starts from.
struct StartModel {
    /// Its pelvis with zero translation (camera frame).
    pelvis_m: DVec3,
    /// Mean 3D length of [`GUESS_PAIRS`] in the mean pose, metres (`None` when the model cannot
    /// fill those keypoints).
    torso_m: Option<f64>,
    num_betas: usize,
    num_expression: usize,
    hand_dim: usize,
}

impl StartModel {
    fn new(problem: &Problem) -> Result<StartModel> {
        let m = &problem.body.model;
        let mut start = StartModel {
            pelvis_m: DVec3::ZERO,
            torso_m: None,
            num_betas: m.num_betas(),
            num_expression: m.num_expression(),
            hand_dim: problem.body.hand_dim,
        };
        let p = params_of(problem, &[start.fit_at(DVec3::ZERO)])?;
        let posed = tch::no_grad(|| crate::objective::pose(problem, &p))?;
        let joints = flat_f64(&posed.joints.select(0, 0))?;
        start.pelvis_m = DVec3::new(joints[0], joints[1], joints[2]);
        let mapped = flat_f64(&problem.mapper.map(&posed.joints)?.select(0, 0))?;
        let valid = &problem.body.keypoint_valid;
        let at = |k: usize| DVec3::new(mapped[3 * k], mapped[3 * k + 1], mapped[3 * k + 2]);
        let lengths: Vec<f64> = GUESS_PAIRS
            .iter()
            .filter(|(a, b)| valid[*a] && valid[*b])
            .map(|(a, b)| at(*a).distance(at(*b)))
            .collect();
        start.torso_m =
            (!lengths.is_empty()).then(|| lengths.iter().sum::<f64>() / lengths.len() as f64);
        Ok(start)
    }

    /// The mean pose (latent 0 with a pose prior) with the pelvis at `pelvis_m`.
    fn fit_at(&self, pelvis_m: DVec3) -> ProxFit {
        let transl = pelvis_m - self.pelvis_m;
        ProxFit {
            transl: transl.to_array(),
            global_orient: UPRIGHT_FACING_CAMERA,
            betas: vec![0.0; self.num_betas],
            body_pose: vec![0.0; 63],
            pose_embedding: Some(vec![0.0; 32]),
            left_hand_pose: vec![0.0; self.hand_dim],
            right_hand_pose: vec![0.0; self.hand_dim],
            jaw_pose: [0.0; 3],
            leye_pose: [0.0; 3],
            reye_pose: [0.0; 3],
            expression: vec![0.0; self.num_expression],
        }
    }

    /// Where a from-scratch frame puts the pelvis: the mean of its depth points (PROX-D's scan
    /// initialisation), else the similar-triangles guess.
    fn initial_pelvis(&self, problem: &Problem, t: usize, scan: Option<&FrameScan>) -> DVec3 {
        match scan {
            Some(s) => DVec3::from_array(s.mean_m()),
            None => self.guess(problem, t),
        }
    }

    /// PROX's `guess_init`: depth = f · (mean 3D shoulder–hip length) / (mean 2D length), the
    /// pelvis on the ray through the mid-hip keypoint (or the torso keypoints' mean, or the image
    /// centre). 3 m when nothing is measurable.
    fn guess(&self, problem: &Problem, t: usize) -> DVec3 {
        let intr = &problem.intrinsics;
        let kp = frame_keypoints(problem, t);
        let seen = |k: usize| kp[k][2] > 0.0;
        let lengths: Vec<f64> = GUESS_PAIRS
            .iter()
            .filter(|(a, b)| seen(*a) && seen(*b))
            .map(|(a, b)| {
                ((kp[*a][0] - kp[*b][0]).powi(2) + (kp[*a][1] - kp[*b][1]).powi(2)).sqrt()
            })
            .collect();
        let len_px = lengths.iter().sum::<f64>() / lengths.len().max(1) as f64;
        let depth_m = match self.torso_m {
            Some(l) if len_px > 1.0 => (intr.fx * l / len_px).clamp(0.5, 15.0),
            _ => 3.0,
        };
        let torso: Vec<usize> = INIT_KEYPOINTS
            .iter()
            .copied()
            .filter(|&k| seen(k))
            .collect();
        let (u, v) = if seen(MID_HIP) {
            (kp[MID_HIP][0], kp[MID_HIP][1])
        } else if !torso.is_empty() {
            let n = torso.len() as f64;
            (
                torso.iter().map(|&k| kp[k][0]).sum::<f64>() / n,
                torso.iter().map(|&k| kp[k][1]).sum::<f64>() / n,
            )
        } else {
            (intr.cx, intr.cy)
        };
        DVec3::new(
            (u - intr.cx) * depth_m / intr.fx,
            (v - intr.cy) * depth_m / intr.fy,
            depth_m,
        )
    }
}

/// The BODY_25 keypoints of frame `t` (x, y, confidence); zeros when unobserved.
fn frame_keypoints(problem: &Problem, t: usize) -> Vec<[f64; 3]> {
    match problem.rec.keypoints.get(t).and_then(|k| k.keypoints()) {
        Some(k) => k.points.iter().take(25).copied().collect(),
        None => vec![[0.0; 3]; 25],
    }
}

/// The weights of one Stage 1 phase.
pub fn phase_weights(problem: &Problem, cfg: &Stage1Config, ph: &Stage1Phase) -> Weights {
    Weights {
        data: ph.data,
        data_term: DataTerm::Gmof { rho_px: cfg.rho_px },
        keypoint_weights: keypoint_weights(
            ph.hand_keypoints,
            ph.face_keypoints,
            &cfg.ignore_body_keypoints,
            &problem.body.keypoint_valid,
        ),
        pose: ph.pose,
        shape: ph.shape,
        hand: ph.hand,
        expression: ph.expression,
        jaw: ph.jaw,
        bend: ph.bend,
        penetration: ph.penetration,
        contact: (ph.contact > 0.0).then_some(ContactConfig {
            weight: ph.contact,
            rho_m: cfg.contact_rho_m,
            angle_deg: cfg.contact_angle_deg,
            max_distance_m: f64::INFINITY,
        }),
        depth: (ph.s2m > 0.0 || ph.m2s > 0.0).then_some(DepthWeights {
            s2m: ph.s2m,
            s2m_rho_m: cfg.s2m_rho_m,
            m2s: ph.m2s,
            m2s_rho_m: cfg.m2s_rho_m,
        }),
        friction: None,
        smooth: 0.0,
        smooth_velocity: 0.0,
        smooth_acceleration: 0.0,
        infill_rec: 0.0,
        infill_contact: None,
        depth_anchor: None,
    }
}

fn lbfgs_config(o: &OptimizerConfig) -> Result<(LbfgsConfig, usize)> {
    match o {
        OptimizerConfig::Lbfgs {
            lr,
            max_iter,
            steps,
            tolerance_grad,
            tolerance_change,
            history_size,
        } => Ok((
            LbfgsConfig {
                lr: *lr,
                max_iter: *max_iter,
                max_eval: None,
                tolerance_grad: *tolerance_grad,
                tolerance_change: *tolerance_change,
                history_size: *history_size,
                line_search: true,
            },
            *steps,
        )),
        OptimizerConfig::Adam { .. } => Err(FitError::Config {
            field: "stage1.optimizer.kind".into(),
            message: "Stage 1 runs L-BFGS (`lbfgs`)".into(),
        }),
    }
}

/// Per-frame results: the parameters and, per frame, the final loss of each phase.
#[derive(Debug)]
pub struct Stage1Result {
    pub params: MotionParams,
    /// `[frame][phase]` final total loss (empty for imported fits and unobserved frames).
    pub losses: Vec<Vec<f64>>,
    /// Frames fitted with depth points.
    pub frames_with_depth: usize,
}

/// Whether a phase optimises the translation.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Translation {
    Free,
    Fixed,
}

/// What every frame's fit shares.
struct Fitter<'a> {
    problem: &'a Problem,
    cfg: &'a Stage1Config,
    /// L-BFGS and its call count for cold starts (`optimizer`) and for warm starts
    /// (`warm_optimizer`, else `optimizer`).
    cold: (LbfgsConfig, usize),
    warm: (LbfgsConfig, usize),
    start: StartModel,
}

/// One frame's observations.
struct Frame<'a> {
    keypoints: Tensor,
    scan: Option<&'a FrameScan>,
    /// `(λ, t_z)` of the optional pull to the recording's own fit.
    anchor: Option<(f64, f64)>,
}

/// Runs Stage 1. `progress(frame)` is called after each frame.
///
/// libtorch runs single-threaded meanwhile (restored afterwards): one frame's tensors are too
/// small to share, and on a busy machine OpenMP's waiting threads made a frame four times slower
/// (docs/performance.md, `stage1` benchmark).
pub fn run(
    problem: &Problem,
    init: &MotionParams,
    cfg: &Stage1Config,
    progress: &mut dyn FnMut(usize),
) -> Result<Stage1Result> {
    if cfg.source == Stage1Source::Import {
        return import(problem, init);
    }
    let threads = tch::get_num_threads();
    tch::set_num_threads(1);
    let r = run_frames(problem, init, cfg, progress);
    tch::set_num_threads(threads);
    r
}

fn run_frames(
    problem: &Problem,
    init: &MotionParams,
    cfg: &Stage1Config,
    progress: &mut dyn FnMut(usize),
) -> Result<Stage1Result> {
    let cold = lbfgs_config(&cfg.optimizer)?;
    let warm = match &cfg.warm_optimizer {
        Some(o) => lbfgs_config(o)?,
        None => cold.clone(),
    };
    let fitter = Fitter {
        problem,
        cfg,
        cold,
        warm,
        start: StartModel::new(problem)?,
    };
    let mut out = init.copy();
    let mut losses = Vec::with_capacity(problem.frames);
    let mut prev: Option<MotionParams> = None;
    let mut frames_with_depth = 0;
    for t in 0..problem.frames {
        let (x, frame_losses, depth) = fitter.frame(t, prev.as_ref()).map_err(|e| match e {
            FitError::NonFinite { what, value } => FitError::NonFinite {
                what: format!("stage 1, frame {t} ({}): {what}", problem.rec.frames[t]),
                value,
            },
            other => other,
        })?;
        frames_with_depth += usize::from(depth == DepthAvailability::Present);
        out.assign(t, &x);
        losses.push(frame_losses);
        prev = Some(x);
        progress(t);
    }
    warn_depth(problem, frames_with_depth);
    Ok(Stage1Result {
        params: out,
        losses,
        frames_with_depth,
    })
}

fn import(problem: &Problem, init: &MotionParams) -> Result<Stage1Result> {
    if let Some(i) = problem.rec.fits.iter().position(Option::is_none) {
        return Err(input_err(
            &problem.rec.layout.fit_file(&problem.rec.frames[i]),
            "stage1.source = \"import\" needs a per-frame fit for every frame (this one is missing); use source = \"fit\"",
        ));
    }
    Ok(Stage1Result {
        params: init.copy(),
        losses: Vec::new(),
        frames_with_depth: 0,
    })
}

fn warn_depth(problem: &Problem, frames_with_depth: usize) {
    let observed = problem.observed.iter().filter(|o| **o).count();
    if frames_with_depth == 0 {
        tracing::warn!(
            "{}: no depth points (no Depth/ and BodyIndexColor/ images): Stage 1 runs PROX's RGB configuration and the body's depth is constrained by the keypoints alone",
            problem.recording_dir.display()
        );
    } else if frames_with_depth < observed {
        tracing::warn!(
            "{}: {} of {observed} observed frames have no depth points and were fitted RGB-only",
            problem.recording_dir.display(),
            observed - frames_with_depth
        );
    }
}

impl Fitter<'_> {
    /// Frame `t`'s fit, its phase losses, and whether it had depth points.
    fn frame(
        &self,
        t: usize,
        prev: Option<&MotionParams>,
    ) -> Result<(MotionParams, Vec<f64>, DepthAvailability)> {
        let problem = self.problem;
        let scan = problem.frame_scan(t, self.cfg.max_scan_points)?;
        let depth = if scan.is_some() {
            DepthAvailability::Present
        } else {
            DepthAvailability::Absent
        };
        let fresh = || -> Result<MotionParams> {
            let pelvis = self.start.initial_pelvis(problem, t, scan.as_ref());
            params_of(problem, &[self.start.fit_at(pelvis)])
        };
        if !problem.observed[t] {
            let x = match prev {
                Some(p) => p.copy(),
                None => fresh()?,
            };
            return Ok((x, Vec::new(), DepthAvailability::Absent));
        }
        let frame = Frame {
            keypoints: problem.keypoints.narrow(0, t as i64, 1),
            scan: scan.as_ref(),
            anchor: problem.rec.fits[t]
                .as_ref()
                .filter(|_| self.cfg.fit_anchor_weight > 0.0)
                .map(|f| (self.cfg.fit_anchor_weight, f.transl[2])),
        };
        if let (Stage1Start::PreviousFrame, Some(p)) = (self.cfg.start, prev) {
            let schedule = self.cfg.warm_schedule(depth);
            let (x, l) = self.run_schedule(&frame, p.copy(), &schedule, &self.warm)?;
            return Ok((x, l, depth));
        }
        let schedule = self.cfg.schedule(depth);
        let mut x = fresh()?;
        let t0_z = x.transl.double_value(&[0, 2]);
        self.camera_init(
            &frame,
            &mut x,
            t0_z,
            schedule.first().map_or(1.0, |p| p.data),
        )?;
        let mut best: Option<(MotionParams, Vec<f64>)> = None;
        for start in self.orientations(&x, t)? {
            let (r, l) = self.run_schedule(&frame, start, &schedule, &self.cold)?;
            let better = best.as_ref().is_none_or(|(_, b)| {
                l.last().copied().unwrap_or(f64::INFINITY)
                    < b.last().copied().unwrap_or(f64::INFINITY)
            });
            if better {
                best = Some((r, l));
            }
        }
        let (x, l) = best.unwrap_or_else(|| (x.copy(), Vec::new()));
        Ok((x, l, depth))
    }

    /// The start after the camera initialisation and, on a side view (shoulders closer than
    /// the threshold in the image), the same start turned by 180° about the camera's y axis.
    fn orientations(&self, x: &MotionParams, t: usize) -> Result<Vec<MotionParams>> {
        let kp = frame_keypoints(self.problem, t);
        let (r, l) = (kp[R_SHOULDER], kp[L_SHOULDER]);
        let side = r[2] > 0.0
            && l[2] > 0.0
            && ((r[0] - l[0]).powi(2) + (r[1] - l[1]).powi(2)).sqrt()
                < self.cfg.side_view_threshold_px;
        let mut starts = vec![x.copy()];
        if side {
            let o = flat_f64(&x.global_orient)?;
            let turned = axis_angle_to_mat3(DVec3::new(0.0, std::f64::consts::PI, 0.0))
                * axis_angle_to_mat3(DVec3::new(o[0], o[1], o[2]));
            let aa = mat3_to_axis_angle(turned);
            let y = x.copy();
            tch::no_grad(|| {
                let mut g = y.global_orient.shallow_clone();
                g.copy_(
                    &Tensor::from_slice(&[aa.x as f32, aa.y as f32, aa.z as f32])
                        .reshape([1, 3])
                        .to_device(self.problem.device),
                );
            });
            starts.push(y);
        }
        Ok(starts)
    }

    /// PROX's camera/orientation initialisation: translation and orientation of the mean-pose body
    /// fitted with [`init_energy`].
    fn camera_init(
        &self,
        frame: &Frame<'_>,
        x: &mut MotionParams,
        t0_z: f64,
        data_weight: f64,
    ) -> Result<()> {
        let problem = self.problem;
        let (y, _) = x.with_leaves(|n| matches!(n, "transl" | "global_orient"));
        let params = [y.transl.shallow_clone(), y.global_orient.shallow_clone()];
        let weights = InitWeights {
            data: data_weight,
            depth: self.cfg.init_depth_weight,
        };
        let mut closure = || -> Result<f64> {
            zero_grads(&params);
            let Some(e) = init_energy(problem, &y, &frame.keypoints, t0_z, weights)? else {
                return Ok(0.0);
            };
            finite_backward(&e)
        };
        // nothing to fit without a detected torso keypoint
        if init_energy(problem, &y, &frame.keypoints, t0_z, weights)?.is_none() {
            return Ok(());
        }
        let (lbfgs, steps) = &self.cold;
        lbfgs_with_rollback(
            &params,
            lbfgs,
            *steps,
            &mut closure,
            "Stage 1 camera initialisation",
        )?;
        *x = y.copy();
        Ok(())
    }

    /// The phases in order from `x`: the result and each phase's final loss.
    fn run_schedule(
        &self,
        frame: &Frame<'_>,
        mut x: MotionParams,
        schedule: &[Stage1Phase],
        optimizer: &(LbfgsConfig, usize),
    ) -> Result<(MotionParams, Vec<f64>)> {
        let mut losses = Vec::with_capacity(schedule.len());
        for ph in schedule {
            let w = phase_weights(self.problem, self.cfg, ph);
            let free = if ph.optimize_translation {
                Translation::Free
            } else {
                Translation::Fixed
            };
            losses.push(self.fit_phase(frame, &mut x, (&w, free), optimizer)?);
        }
        Ok((x, losses))
    }

    /// The camera-visible vertices of `x`'s body.
    fn visibility(&self, x: &MotionParams) -> Result<Visibility> {
        let posed = tch::no_grad(|| crate::objective::pose(self.problem, x))?;
        let flat = flat_f64(&posed.vertices.select(0, 0))?;
        let verts: Vec<[f64; 3]> = flat.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect();
        let body = &self.problem.body;
        visibility(&verts, &body.faces, &body.head, &self.problem.intrinsics)
    }

    /// One phase on one frame: returns the final loss; `x` is updated in place. The visible
    /// vertices are recomputed before every optimiser call (every `max_iter` iterations).
    fn fit_phase(
        &self,
        frame: &Frame<'_>,
        x: &mut MotionParams,
        (w, translation): (&Weights, Translation),
        (lbfgs, steps): &(LbfgsConfig, usize),
    ) -> Result<f64> {
        let free_transl = translation == Translation::Free;
        let problem = self.problem;
        // the eyes have no term in Stage 1
        let (y, _) = x.with_leaves(|n| {
            !matches!(n, "leye_pose" | "reye_pose") && (free_transl || n != "transl")
        });
        let mut params: Vec<Tensor> = vec![
            y.global_orient.shallow_clone(),
            y.pose.shallow_clone(),
            y.left_hand_pose.shallow_clone(),
            y.right_hand_pose.shallow_clone(),
            y.jaw_pose.shallow_clone(),
            y.expression.shallow_clone(),
            y.betas.shallow_clone(),
        ];
        if free_transl {
            params.push(y.transl.shallow_clone());
        }
        let scan = frame.scan.filter(|_| w.depth.is_some());
        let mut opt = Lbfgs::new(lbfgs.clone());
        let last = std::cell::Cell::new(f64::NAN);
        let mut prev_loss = f64::INFINITY;
        let (mut step, mut retries) = (0, 0);
        while step < *steps {
            let before = flat_params(&params);
            let vis = scan.map(|_| self.visibility(&y)).transpose()?;
            let targets = Targets {
                infill: None,
                scan: scan.zip(vis.as_ref()),
                stage1_depth: None,
            };
            let mut closure = || -> Result<f64> {
                zero_grads(&params);
                let e = energy(problem, &y, &frame.keypoints, w, targets)?;
                let total = match frame.anchor {
                    Some((lambda, z0)) => {
                        e.total
                            + (y.transl.select(1, 2) - z0).square().sum(Kind::Float)
                                * (lambda * lambda)
                    }
                    None => e.total,
                };
                let v = finite_backward(&total)?;
                last.set(v);
                Ok(v)
            };
            match opt.step(&params, &mut closure) {
                Ok(_) => {}
                // as `optim::lbfgs_with_rollback`: roll back, clear the memory, halve the rate
                Err(FitError::NonFinite { value, .. }) if retries < MAX_NAN_RETRIES => {
                    set_flat(&params, &before);
                    retries += 1;
                    let lr = lbfgs.lr * 0.5f64.powi(retries as i32);
                    opt = Lbfgs::new(LbfgsConfig {
                        lr,
                        ..lbfgs.clone()
                    });
                    tracing::warn!(
                        "Stage 1: non-finite objective {value}; rolled back, learning rate {lr}"
                    );
                    continue;
                }
                Err(e) => return Err(e),
            }
            step += 1;
            let l = last.get();
            if (prev_loss - l).abs() <= 1e-9 * prev_loss.abs().max(1.0) {
                break;
            }
            prev_loss = l;
        }
        *x = y.copy();
        Ok(last.get())
    }
}

/// λ_data and λ_depth of [`init_energy`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct InitWeights {
    pub data: f64,
    pub depth: f64,
}

/// PROX's `E_init` of one frame: `λ_data² · Σ_j ‖Π(J_j) − x_j‖² + λ_depth² · (t_z − t0_z)²` over
/// the detected keypoints among OpenPose's right/left hip and right/left shoulder (`keypoints`
/// `[1, 118, 3]`); `None` when none of them is detected.
pub fn init_energy(
    problem: &Problem,
    p: &MotionParams,
    keypoints: &Tensor,
    t0_z: f64,
    w: InitWeights,
) -> Result<Option<Tensor>> {
    let conf = flat_f64(&keypoints.select(0, 0).select(1, 2))?;
    let used: Vec<i64> = INIT_KEYPOINTS
        .iter()
        .filter(|&&k| conf[k] > 0.0 && problem.body.keypoint_valid[k])
        .map(|&k| k as i64)
        .collect();
    if used.is_empty() {
        return Ok(None);
    }
    let idx = Tensor::from_slice(&used).to_device(problem.device);
    let target = keypoints.index_select(1, &idx).narrow(2, 0, 2);
    let posed = crate::objective::pose(problem, p)?;
    let mapped = problem.mapper.map(&posed.joints)?.index_select(1, &idx);
    let proj = problem.intrinsics.project_tensor(&mapped)?;
    Ok(Some(
        (&proj - &target).square().sum(Kind::Float) * (w.data * w.data)
            + (p.transl.select(1, 2) - t0_z).square().sum(Kind::Float) * (w.depth * w.depth),
    ))
}

fn zero_grads(params: &[Tensor]) {
    for p in params {
        let mut g = p.grad();
        if g.defined() {
            let _ = g.zero_();
        }
    }
}

/// The loss value after `backward`; an error when it is not finite.
fn finite_backward(total: &Tensor) -> Result<f64> {
    let v = total.double_value(&[]);
    if !v.is_finite() {
        return Err(FitError::NonFinite {
            what: "loss".into(),
            value: v,
        });
    }
    total.backward();
    Ok(v)
}
