//! Stage 1: per-frame fitting to the 2D keypoints (PROX-D-like, docs/method.md §5), warm-started from the
//! previous frame, with L-BFGS and a strong-Wolfe line search over a schedule of phases; or the
//! recording's own per-frame fits taken as they are.

use lemo_scene::losses::ContactConfig;
use lemo_scene::prox::ProxFit;
use tch::Tensor;

use crate::config::{OptimizerConfig, Stage1Config, Stage1Phase, Stage1Source};
use crate::error::{FitError, Result, input_err};
use crate::objective::{DataTerm, Weights, energy, keypoint_weights};
use crate::optim::{LbfgsConfig, lbfgs_with_rollback};
use crate::params::MotionParams;
use crate::problem::Problem;

/// Initial parameters for every frame: the recording's fits (frames without one take the
/// previous frame's), or, when the recording has none, a guess from frame 0's keypoints.
pub fn initial_params(problem: &Problem) -> Result<MotionParams> {
    let m = &problem.body.model;
    let first = problem.rec.fits.iter().flatten().next().cloned();
    let first = match first {
        Some(f) => f,
        None => guess_fit(problem)?,
    };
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
    MotionParams::from_fits(
        &fits,
        problem.pose_prior.as_ref(),
        problem.body.hand_dim,
        m.num_betas(),
        m.num_expression(),
        problem.device,
    )
}

/// PROX's `guess_init` in small: depth from similar triangles on the torso (neck → mid-hip, taken
/// as 0.5 m), the body upright facing the camera, mean pose.
fn guess_fit(problem: &Problem) -> Result<ProxFit> {
    let intr = &problem.intrinsics;
    let kp = problem
        .rec
        .keypoints
        .iter()
        .find_map(|k| k.keypoints())
        .ok_or_else(|| {
            input_err(
                &problem.rec.layout.keypoints_dir(),
                "no frame has keypoints",
            )
        })?;
    let (neck, hip) = (kp.points[1], kp.points[8]);
    let len = ((neck[0] - hip[0]).powi(2) + (neck[1] - hip[1]).powi(2)).sqrt();
    let depth = if neck[2] > 0.0 && hip[2] > 0.0 && len > 1.0 {
        (intr.fx * 0.5 / len).clamp(0.5, 15.0)
    } else {
        3.0
    };
    let (u, v) = if hip[2] > 0.0 {
        (hip[0], hip[1])
    } else {
        (intr.cx, intr.cy)
    };
    let m = &problem.body.model;
    Ok(ProxFit {
        transl: [
            (u - intr.cx) * depth / intr.fx,
            (v - intr.cy) * depth / intr.fy,
            depth,
        ],
        global_orient: [std::f64::consts::PI, 0.0, 0.0],
        betas: vec![0.0; m.num_betas()],
        body_pose: vec![0.0; 63],
        pose_embedding: None,
        left_hand_pose: vec![0.0; problem.body.hand_dim],
        right_hand_pose: vec![0.0; problem.body.hand_dim],
        jaw_pose: [0.0; 3],
        leye_pose: [0.0; 3],
        reye_pose: [0.0; 3],
        expression: vec![0.0; m.num_expression()],
    })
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
        friction: None,
        smooth: 0.0,
        infill_rec: 0.0,
        infill_contact: None,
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
}

/// Runs Stage 1. `progress(frame)` is called after each frame.
pub fn run(
    problem: &Problem,
    init: &MotionParams,
    cfg: &Stage1Config,
    progress: &mut dyn FnMut(usize),
) -> Result<Stage1Result> {
    if cfg.source == Stage1Source::Import {
        if let Some(i) = problem.rec.fits.iter().position(Option::is_none) {
            return Err(input_err(
                &problem.rec.layout.fit_file(&problem.rec.frames[i]),
                "stage1.source = \"import\" needs a per-frame fit for every frame (this one is missing); use source = \"fit\"",
            ));
        }
        return Ok(Stage1Result {
            params: init.copy(),
            losses: Vec::new(),
        });
    }
    let (lcfg, steps) = lbfgs_config(&cfg.optimizer)?;
    let weights: Vec<Weights> = cfg
        .phases
        .iter()
        .map(|ph| phase_weights(problem, cfg, ph))
        .collect();
    let mut out = init.copy();
    let mut losses = Vec::with_capacity(problem.frames);
    let mut prev: Option<MotionParams> = None;
    for t in 0..problem.frames {
        let mut x = match &prev {
            Some(p) => p.copy(),
            None => init.narrow(0, 1),
        };
        let mut frame_losses = Vec::new();
        if problem.observed[t] {
            let kp = problem.keypoints.narrow(0, t as i64, 1);
            let anchor = problem.rec.fits[t]
                .as_ref()
                .filter(|_| cfg.depth_weight > 0.0)
                .map(|f| (cfg.depth_weight, f.transl[2]));
            for (ph, w) in cfg.phases.iter().zip(&weights) {
                let loss = fit_phase(
                    problem,
                    &mut x,
                    &kp,
                    w,
                    anchor,
                    ph.optimize_translation,
                    &lcfg,
                    steps,
                )
                .map_err(|e| match e {
                    FitError::NonFinite { what, value } => FitError::NonFinite {
                        what: format!("stage 1, frame {t} ({}): {what}", problem.rec.frames[t]),
                        value,
                    },
                    other => other,
                })?;
                frame_losses.push(loss);
            }
        }
        out.assign(t, &x);
        losses.push(frame_losses);
        prev = Some(x);
        progress(t);
    }
    Ok(Stage1Result {
        params: out,
        losses,
    })
}

/// One phase on one frame: returns the final loss. `x` is updated in place. `anchor` = (λ_depth,
/// t0_z) adds `λ²·(t_z − t0_z)²`.
#[allow(clippy::too_many_arguments)]
fn fit_phase(
    problem: &Problem,
    x: &mut MotionParams,
    kp: &Tensor,
    w: &Weights,
    anchor: Option<(f64, f64)>,
    free_transl: bool,
    lcfg: &LbfgsConfig,
    steps: usize,
) -> Result<f64> {
    // the eyes have no term in Stage 1
    (*x, _) = x
        .with_leaves(|n| !matches!(n, "leye_pose" | "reye_pose") && (free_transl || n != "transl"));
    let mut params: Vec<Tensor> = vec![
        x.global_orient.shallow_clone(),
        x.pose.shallow_clone(),
        x.left_hand_pose.shallow_clone(),
        x.right_hand_pose.shallow_clone(),
        x.jaw_pose.shallow_clone(),
        x.expression.shallow_clone(),
        x.betas.shallow_clone(),
    ];
    if free_transl {
        params.push(x.transl.shallow_clone());
    }
    // hand and face parameters without any signal stay put (their gradient is exactly 0 then)
    let outcome = {
        let xr = &*x;
        let ps = &params;
        let mut closure = || -> Result<f64> {
            for p in ps {
                let mut g = p.grad();
                if g.defined() {
                    let _ = g.zero_();
                }
            }
            let e = energy(problem, xr, kp, w, None)?;
            let total = match anchor {
                Some((lambda, z0)) => {
                    e.total
                        + (xr.transl.select(1, 2) - z0).square().sum(tch::Kind::Float)
                            * (lambda * lambda)
                }
                None => e.total,
            };
            let v = total.double_value(&[]);
            if !v.is_finite() {
                return Err(FitError::NonFinite {
                    what: "loss".into(),
                    value: v,
                });
            }
            total.backward();
            Ok(v)
        };
        lbfgs_with_rollback(ps, lcfg, steps, &mut closure, "L-BFGS objective")?
    };
    *x = x.copy();
    Ok(outcome.loss)
}
