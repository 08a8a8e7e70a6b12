//! Stages 2 and 3: temporal fitting in sliding windows with Adam (docs/method.md §6).
//!
//! Per window: the betas are fixed (one mean over the whole sequence — LEMO takes a mean per
//! window, which makes the shape jump a little between windows); every other parameter is
//! optimised; in every window but the first, the leading frozen frames keep the previous window's
//! result (their gradients are zeroed after each backward pass, as LEMO does, so that they act as
//! boundary conditions of the temporal terms). Stage 3 adds the infilling prior's terms, whose
//! targets are computed once per window from its initial motion (§6.4).
//!
//! Each finished window is written atomically to the stage's folder (see [`WindowStore`]), so an
//! interrupted run resumes at the first missing window.

use std::path::{Path, PathBuf};

use glam::DVec3;
use lemo_io::{Array, Npz, NpzWriter};
use lemo_scene::losses::{FootContactConfig, FrictionConfig as SceneFriction};
use tch::Kind;

use crate::config::{
    DepthAnchorConfig, FrictionConfig, InfillConfig, KeypointConfig, OptimizerConfig,
    TemporalWeights, WindowConfig,
};
use crate::error::{FitError, Result};
use crate::infill;
use crate::objective::{self, DataTerm, InfillTargets, Weights, keypoint_weights};
use crate::params::{MotionParams, flat_f64};
use crate::problem::Problem;
use crate::windows::{Window, plan_windows};

/// One temporal stage's settings (Stage 2: no infilling).
#[derive(Clone, Debug)]
pub struct TemporalStage {
    pub name: String,
    pub window: WindowConfig,
    pub optimizer: OptimizerConfig,
    pub weights: TemporalWeights,
    pub friction: FrictionConfig,
    pub keypoints: KeypointConfig,
    pub infill: Option<InfillConfig>,
    /// The pull of the pelvis depth to Stage 1's ([`Problem::stage1_depth`]); off in LEMO.
    pub depth_anchor: Option<DepthAnchorConfig>,
}

impl TemporalStage {
    /// The objective's weights.
    pub fn objective_weights(&self, problem: &Problem) -> Weights {
        let w = &self.weights;
        Weights {
            data: w.data,
            data_term: DataTerm::L1Mean,
            keypoint_weights: keypoint_weights(
                self.keypoints.hand_weight,
                self.keypoints.face_weight,
                &self.keypoints.ignore_body,
                &problem.body.keypoint_valid,
            ),
            pose: w.pose,
            shape: 0.0,
            hand: w.hand,
            expression: w.expression,
            jaw: [w.jaw; 3],
            bend: w.bend,
            penetration: w.penetration,
            contact: None,
            depth: None,
            friction: Some(SceneFriction {
                normal_weight: w.friction_normal,
                tangent_weight: w.friction_tangent,
                contact_threshold_m: self.friction.contact_distance_m,
                tangent_min_speed_m_per_frame: self.friction.min_tangent_speed_m_per_frame,
            }),
            smooth: w.smooth,
            smooth_velocity: w.smooth_velocity,
            smooth_acceleration: w.smooth_acceleration,
            infill_rec: self.infill.as_ref().map_or(0.0, |i| i.rec_weight),
            infill_contact: self.infill.as_ref().map(|i| FootContactConfig {
                weight: i.contact_weight,
                speed_threshold_mps: i.foot_speed_threshold_m_per_s,
                fps: problem.fps,
            }),
            depth_anchor: self.depth_anchor.clone(),
        }
    }

    /// Whether the depth anchor is on (it needs [`Problem::stage1_depth`]).
    pub fn uses_depth_anchor(&self) -> bool {
        self.depth_anchor.as_ref().is_some_and(|d| d.weight > 0.0)
    }
}

/// The log of one window.
#[derive(Clone, Debug, PartialEq)]
pub struct WindowLog {
    pub index: usize,
    pub window: Window,
    /// Term names, then per iteration the values in that order (the total last).
    pub terms: Vec<String>,
    pub iterations: Vec<Vec<f64>>,
    /// Infilling fine-tuning losses (Stage 3, windows with occlusion).
    pub finetune: Vec<f64>,
    /// Predicted foot contacts `[len − 1][4]` (Stage 3).
    pub contacts: Vec<[bool; 4]>,
    pub resumed: bool,
}

/// Per-window results on disk: `<dir>/w0000.npz` (parameters of the window's frames) and
/// `w0000.json` (its log), written atomically, the JSON last; `<dir>/plan.json` holds what the
/// results depend on, so that `--resume` refuses a folder written for another fit.
#[derive(Debug)]
pub struct WindowStore {
    pub dir: PathBuf,
}

impl WindowStore {
    /// Opens (and creates) the folder. `signature` identifies the fit (configuration, inputs,
    /// start parameters); with `resume` an existing folder must carry the same signature, without
    /// it old results are removed.
    pub fn open(dir: &Path, signature: &str, resume: bool) -> Result<WindowStore> {
        let plan = dir.join("plan.json");
        let io = |e: std::io::Error| lemo_io::IoError::Io {
            path: dir.to_path_buf(),
            source: e,
        };
        if dir.exists() {
            let same = std::fs::read_to_string(&plan)
                .map(|s| s == signature)
                .unwrap_or(false);
            if resume && !same && plan.exists() {
                return Err(FitError::Resume {
                    path: plan,
                    message: "written by a fit with another configuration, recording or start (run without --resume to start over)".into(),
                });
            }
            if !resume || !same {
                std::fs::remove_dir_all(dir).map_err(io)?;
            }
        }
        std::fs::create_dir_all(dir).map_err(io)?;
        lemo_io::write_atomic_bytes(&plan, signature.as_bytes())?;
        Ok(WindowStore {
            dir: dir.to_path_buf(),
        })
    }

    fn paths(&self, k: usize) -> (PathBuf, PathBuf) {
        (
            self.dir.join(format!("w{k:04}.npz")),
            self.dir.join(format!("w{k:04}.json")),
        )
    }

    fn save(&self, log: &WindowLog, params: &MotionParams) -> Result<()> {
        let (npz, json) = self.paths(log.index);
        let mut w = NpzWriter::new();
        params.add_to(&mut w)?;
        w.add("start", Array::i64(&[], vec![log.window.start as i64]));
        w.write(&npz)?;
        let v = serde_json::json!({
            "index": log.index, "start": log.window.start, "len": log.window.len, "frozen": log.window.frozen,
            "terms": log.terms, "iterations": log.iterations, "finetune": log.finetune,
            "contacts": log.contacts.iter().map(|c| c.map(u8::from)).collect::<Vec<_>>(),
        });
        lemo_io::write_atomic_bytes(&json, v.to_string().as_bytes())?;
        Ok(())
    }

    fn load(
        &self,
        k: usize,
        win: Window,
        like: &MotionParams,
        problem: &Problem,
    ) -> Result<Option<(WindowLog, MotionParams)>> {
        let (npz, json) = self.paths(k);
        if !json.exists() || !npz.exists() {
            return Ok(None);
        }
        let log = parse_log(&json)?;
        if log.window.start != win.start || log.window.len != win.len {
            return Err(FitError::Resume {
                path: json,
                message: format!(
                    "window {k} covers other frames than this plan's {}..{}",
                    win.start,
                    win.end()
                ),
            });
        }
        let params = MotionParams::read(&Npz::open(&npz)?, &npz, like, win.len, problem.device)?;
        Ok(Some((log, params)))
    }
}

fn parse_log(json: &Path) -> Result<WindowLog> {
    let bad = |m: String| FitError::Resume {
        path: json.to_path_buf(),
        message: m,
    };
    let text = std::fs::read_to_string(json).map_err(|e| lemo_io::IoError::Io {
        path: json.to_path_buf(),
        source: e,
    })?;
    let v: serde_json::Value =
        serde_json::from_str(&text).map_err(|e| bad(format!("not JSON: {e}")))?;
    let num = |key: &str| {
        v[key]
            .as_u64()
            .map(|x| x as usize)
            .ok_or_else(|| bad(format!("`{key}` missing")))
    };
    let window = Window {
        start: num("start")?,
        len: num("len")?,
        frozen: num("frozen")?,
    };
    let terms: Vec<String> =
        serde_json::from_value(v["terms"].clone()).map_err(|e| bad(format!("`terms`: {e}")))?;
    let iterations: Vec<Vec<f64>> = serde_json::from_value(v["iterations"].clone())
        .map_err(|e| bad(format!("`iterations`: {e}")))?;
    let finetune: Vec<f64> = serde_json::from_value(v["finetune"].clone())
        .map_err(|e| bad(format!("`finetune`: {e}")))?;
    let contacts: Vec<[u8; 4]> = serde_json::from_value(v["contacts"].clone())
        .map_err(|e| bad(format!("`contacts`: {e}")))?;
    Ok(WindowLog {
        index: num("index")?,
        window,
        terms,
        iterations,
        finetune,
        contacts: contacts.iter().map(|c| c.map(|x| x != 0)).collect(),
        resumed: true,
    })
}

/// The window logs in a stage's `windows/` folder, in window order.
pub fn read_logs(dir: &Path) -> Result<Vec<WindowLog>> {
    let mut paths: Vec<PathBuf> = match std::fs::read_dir(dir) {
        Ok(rd) => rd
            .flatten()
            .map(|e| e.path())
            .filter(|p| {
                p.extension().is_some_and(|x| x == "json")
                    && p.file_name()
                        .is_some_and(|n| n.to_string_lossy().starts_with('w'))
            })
            .collect(),
        Err(_) => return Ok(Vec::new()),
    };
    paths.sort();
    paths.iter().map(|p| parse_log(p)).collect()
}

/// Stage 3's targets of one window, from its initial parameters.
fn window_targets(
    problem: &Problem,
    stage: &TemporalStage,
    p: &MotionParams,
    win: &Window,
) -> Result<Option<(InfillTargets, Vec<f64>)>> {
    let (Some(cfg), Some(prior)) = (&stage.infill, &problem.infill) else {
        return Ok(None);
    };
    let visible = problem.visibility(win.start, win.len);
    let posed = tch::no_grad(|| objective::pose(problem, p))?;
    let markers = flat_f64(
        &posed
            .vertices_world
            .index_select(1, &problem.body.markers67),
    )?;
    let joints = flat_f64(&posed.joints_world.narrow(1, 0, 3))?;
    let pelvis: Vec<DVec3> = joints
        .chunks_exact(9)
        .map(|c| DVec3::new(c[0], c[1], c[2]))
        .collect();
    let hips0 = [
        DVec3::new(joints[3], joints[4], joints[5]),
        DVec3::new(joints[6], joints[7], joints[8]),
    ];
    Ok(infill::targets(
        prior,
        &markers,
        &pelvis,
        hips0,
        &visible,
        cfg.finetune_steps,
        cfg.finetune_lr,
        problem.device,
    )?
    .map(|(t, log)| (t, log.losses)))
}

/// Zeroes the gradients of a window's first `frozen` frames (they keep the previous window's
/// result and act as boundary conditions of the temporal terms).
pub fn freeze_gradients(named: &std::collections::BTreeMap<String, tch::Tensor>, frozen: usize) {
    if frozen == 0 {
        return;
    }
    tch::no_grad(|| {
        for t in named.values() {
            let g = t.grad();
            if g.defined() {
                let _ = g.narrow(0, 0, frozen as i64).zero_();
            }
        }
    });
}

/// One window's objective: the window's parameters as leaves (all but the betas), its keypoints
/// and, in Stage 3, the infilling prior's targets (computed once, from the initial parameters).
/// [`WindowObjective::evaluate`] is what every optimiser step of a window calls; the stages run
/// Adam on it, `cargo xtask bench converge` other optimisers.
#[derive(Debug)]
pub struct WindowObjective<'a> {
    pub problem: &'a Problem,
    pub weights: &'a Weights,
    pub window: Window,
    /// The optimised parameters; `named` holds the same tensors (leaves that require gradients).
    pub params: MotionParams,
    pub named: std::collections::BTreeMap<String, tch::Tensor>,
    keypoints: tch::Tensor,
    pub targets: Option<InfillTargets>,
    /// Stage 1's pelvis depth of the window's frames, when the depth anchor is on.
    stage1_depth: Option<tch::Tensor>,
    /// The infilling prior's fine-tuning losses (Stage 3, windows with occlusion).
    pub finetune: Vec<f64>,
}

impl<'a> WindowObjective<'a> {
    /// The objective of window `win` of `stage`, starting from `like` (the window's initial
    /// parameters, which are copied).
    pub fn new(
        problem: &'a Problem,
        stage: &TemporalStage,
        weights: &'a Weights,
        win: Window,
        like: &MotionParams,
    ) -> Result<WindowObjective<'a>> {
        let (targets, finetune) = match window_targets(problem, stage, like, &win)? {
            Some((t, f)) => (Some(t), f),
            None => (None, Vec::new()),
        };
        let (params, named) = like.with_leaves(|n| n != "betas");
        let keypoints = problem
            .keypoints
            .narrow(0, win.start as i64, win.len as i64);
        let stage1_depth = if stage.uses_depth_anchor() {
            let z = problem.stage1_depth().ok_or_else(|| FitError::Config {
                field: format!("{}.depth_anchor", stage.name),
                message: "the depth anchor needs Stage 1's result (run Stage 1 first)".into(),
            })?;
            Some(z.narrow(0, win.start as i64, win.len as i64))
        } else {
            None
        };
        Ok(WindowObjective {
            problem,
            weights,
            window: win,
            params,
            named,
            keypoints,
            targets,
            stage1_depth,
            finetune,
        })
    }

    /// The energy at the current parameters (no backward pass).
    pub fn energy(&self) -> Result<objective::Energy> {
        let t = objective::Targets {
            infill: self.targets.as_ref(),
            scan: None,
            stage1_depth: self.stage1_depth.as_ref(),
        };
        objective::energy(self.problem, &self.params, &self.keypoints, self.weights, t)
    }

    /// The energy and its gradients: `backward` into the (zeroed) leaves, then the frozen
    /// frames' gradients zeroed. The total is not finite when the step went wrong (nothing is
    /// back-propagated then).
    pub fn evaluate(&self) -> Result<objective::Energy> {
        crate::optim::Adam::zero_grad(&self.named);
        let e = self.energy()?;
        if e.total.double_value(&[]).is_finite() {
            e.total.backward();
            freeze_gradients(&self.named, self.window.frozen);
        }
        Ok(e)
    }

    /// Stage 3's predicted foot contacts `[len − 1][4]` (empty without targets).
    pub fn contacts(&self) -> Result<Vec<[bool; 4]>> {
        Ok(match &self.targets {
            Some(t) => flat_f64(&t.contacts)?
                .chunks_exact(4)
                .map(|r| [r[0] > 0.5, r[1] > 0.5, r[2] > 0.5, r[3] > 0.5])
                .collect(),
            None => Vec::new(),
        })
    }
}

/// One window's optimisation from `like` (its initial parameters): the result and its log.
fn fit_window(
    problem: &Problem,
    stage: &TemporalStage,
    weights: &Weights,
    (k, win): (usize, &Window),
    like: &MotionParams,
    progress: &mut dyn FnMut(usize, usize),
) -> Result<(MotionParams, WindowLog)> {
    let (OptimizerConfig::Adam { iterations, .. }, Some(adam)) =
        (&stage.optimizer, stage.optimizer.adam())
    else {
        return Err(FitError::Config {
            field: format!("{}.optimizer.kind", stage.name),
            message: "the temporal stages run Adam (`adam`)".into(),
        });
    };
    let obj = WindowObjective::new(problem, stage, weights, *win, like)?;
    let mut terms: Vec<String> = Vec::new();
    let mut rows = Vec::with_capacity(*iterations);
    let mut eval = |_it: usize| -> Result<f64> {
        let e = obj.evaluate()?;
        let total = e.total.double_value(&[]);
        if !total.is_finite() {
            return Ok(total);
        }
        if terms.is_empty() {
            terms = e
                .terms
                .iter()
                .map(|(n, _)| n.to_string())
                .chain(["total".to_string()])
                .collect();
        }
        let mut row: Vec<f64> = e.values().into_iter().map(|(_, v)| v).collect();
        row.push(total);
        rows.push(row);
        Ok(total)
    };
    let what = |it: usize| {
        format!(
            "{} loss, window {k} (frames {}..{}), iteration {it}",
            stage.name,
            win.start,
            win.end()
        )
    };
    let lr_at = |it: usize| stage.optimizer.lr_at(it);
    crate::optim::adam_with_rollback(
        adam,
        &obj.named,
        *iterations,
        &lr_at,
        &mut eval,
        &mut |it| progress(k, it + 1),
        &what,
    )?;
    let log = WindowLog {
        index: k,
        window: *win,
        terms,
        iterations: rows,
        finetune: obj.finetune.clone(),
        contacts: obj.contacts()?,
        resumed: false,
    };
    Ok((obj.params.copy(), log))
}

/// A copy of `init` whose every frame has the sequence's mean betas (one shape for the
/// sequence): where the temporal stages start.
pub fn with_mean_betas(init: &MotionParams) -> MotionParams {
    let mut cur = init.copy();
    let mean_betas = cur.betas.mean_dim([0i64].as_slice(), true, Kind::Float);
    cur.betas = mean_betas.expand_as(&cur.betas).copy();
    cur
}

/// Runs a temporal stage from `init` (all frames). `progress(window, iteration)` after every step.
pub fn run(
    problem: &Problem,
    init: &MotionParams,
    stage: &TemporalStage,
    store: &WindowStore,
    progress: &mut dyn FnMut(usize, usize),
) -> Result<(MotionParams, Vec<WindowLog>)> {
    if stage.infill.is_some() && problem.infill.is_none() {
        return Err(FitError::Config {
            field: format!("{}.infill", stage.name),
            message: "Stage 3 needs the infilling prior (weights and statistics)".into(),
        });
    }
    let windows = plan_windows(problem.frames, &stage.window)?;
    let iterations = match &stage.optimizer {
        OptimizerConfig::Adam { iterations, .. } => *iterations,
        OptimizerConfig::Lbfgs { .. } => 0,
    };
    let weights = stage.objective_weights(problem);
    let mut cur = with_mean_betas(init);
    let mut logs = Vec::with_capacity(windows.len());
    for (k, win) in windows.iter().enumerate() {
        let like = cur.narrow(win.start, win.len);
        let (params, log) = match store.load(k, *win, &like, problem)? {
            Some((log, params)) => {
                progress(k, iterations);
                (params, log)
            }
            None => {
                let (result, log) =
                    fit_window(problem, stage, &weights, (k, win), &like, progress)?;
                store.save(&log, &result)?;
                (result, log)
            }
        };
        cur.assign(win.start, &params);
        logs.push(log);
    }
    let infilled = logs
        .iter()
        .any(|l| l.terms.iter().any(|t| t.starts_with("infill_")));
    if stage.infill.is_some() && !infilled {
        tracing::warn!(
            "{}: no window has an occluded marker (mask: {:?}), so the infilling prior had nothing to do",
            stage.name,
            problem.marker_mask().1
        );
    }
    Ok((cur, logs))
}
