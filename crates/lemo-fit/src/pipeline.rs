//! The multi-stage pipeline on one recording: Stage 1 → Stage 2 → Stage 3, each stage's result in
//! `<out>/stageN/` (see [`crate::output`]), the temporal stages' windows in
//! `<out>/stageN/windows/` so that `resume` continues an interrupted run.
//!
//! A stage that is not requested but whose result another stage needs is read from
//! `<out>/stageN/params.npz` (e.g. `--stages 3` after a run of 1 and 2).

use std::fmt;
use std::path::{Path, PathBuf};
use std::str::FromStr;

use serde::{Deserialize, Serialize};

use crate::config::{FitConfig, OptimizerConfig, Stage3Init};
use crate::error::{FitError, Result};
use crate::output::{self, params_checksum};
use crate::params::MotionParams;
use crate::problem::Problem;
use crate::stage1;
use crate::temporal::{self, TemporalStage, WindowLog, WindowStore};

/// One stage of the pipeline (docs/method.md §5, §6).
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[cfg_attr(feature = "clap", derive(clap::ValueEnum))]
pub enum Stage {
    /// Per-frame fitting (PROX-D).
    #[cfg_attr(feature = "clap", value(name = "1"))]
    One,
    /// Temporal fitting with the smoothness prior and friction.
    #[cfg_attr(feature = "clap", value(name = "2"))]
    Two,
    /// Temporal fitting with the infilling prior.
    #[cfg_attr(feature = "clap", value(name = "3"))]
    Three,
}

impl Stage {
    pub const ALL: [Stage; 3] = [Stage::One, Stage::Two, Stage::Three];

    /// 1, 2 or 3.
    pub fn number(self) -> u8 {
        match self {
            Stage::One => 1,
            Stage::Two => 2,
            Stage::Three => 3,
        }
    }

    /// The stage's output folder name, `stageN`.
    pub fn dir_name(self) -> String {
        format!("stage{}", self.number())
    }
}

impl fmt::Display for Stage {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "stage {}", self.number())
    }
}

impl FromStr for Stage {
    type Err = FitError;

    /// `1`, `2` or `3`.
    fn from_str(s: &str) -> Result<Stage> {
        match s.trim() {
            "1" => Ok(Stage::One),
            "2" => Ok(Stage::Two),
            "3" => Ok(Stage::Three),
            o => Err(FitError::Config {
                field: "stages".into(),
                message: format!("`{o}` is not a stage (1, 2 or 3)"),
            }),
        }
    }
}

/// Options of [`run`].
#[derive(Clone, Debug)]
pub struct PipelineOptions {
    pub out: PathBuf,
    /// Stages to run, in this order (Stage 1 first when given; a temporal stage starts from the
    /// stage before it, e.g. `[1, 3, 2]`: Stage 3 on Stage 1's result, then Stage 2 on Stage 3's).
    pub stages: Vec<Stage>,
    pub resume: bool,
}

/// One stage's result.
#[derive(Debug)]
pub struct StageResult {
    pub stage: Stage,
    pub dir: PathBuf,
    pub params: MotionParams,
    /// Stage 1: per frame, the final loss of each phase.
    pub frame_losses: Vec<Vec<f64>>,
    /// Stages 2 and 3: the windows' logs.
    pub windows: Vec<WindowLog>,
    /// Loaded from an earlier run instead of computed.
    pub reused: bool,
}

/// Progress events.
#[derive(Clone, Copy, Debug)]
pub enum Progress {
    /// Stage 1 finished a frame (of `frames`).
    Frame { frame: usize, frames: usize },
    /// A temporal stage's window `window` (of `windows`) is at `step` of `steps`.
    Step {
        stage: Stage,
        window: usize,
        windows: usize,
        step: usize,
        steps: usize,
    },
    /// A stage's result is written (or was reused).
    StageDone { stage: Stage, reused: bool },
}

pub fn stage_dir(out: &Path, stage: Stage) -> PathBuf {
    out.join(stage.dir_name())
}

/// The settings of temporal stage `stage` (2 or 3; Stage 3 with the infilling prior) in `cfg`.
pub fn temporal_stage(cfg: &FitConfig, stage: Stage) -> TemporalStage {
    if stage == Stage::Two {
        let s = &cfg.stage2;
        TemporalStage {
            name: "stage2".into(),
            window: s.window.clone(),
            optimizer: s.optimizer.clone(),
            weights: s.weights.clone(),
            friction: s.friction.clone(),
            keypoints: s.keypoints.clone(),
            infill: None,
            depth_anchor: s.depth_anchor.clone(),
        }
    } else {
        let s = &cfg.stage3;
        TemporalStage {
            name: "stage3".into(),
            window: s.window.clone(),
            optimizer: s.optimizer.clone(),
            weights: s.weights.clone(),
            friction: s.friction.clone(),
            keypoints: s.keypoints.clone(),
            infill: Some(s.infill.clone()),
            depth_anchor: s.depth_anchor.clone(),
        }
    }
}

/// What a stage's result depends on (Stage 3 also on the marker masks; a temporal stage with the
/// depth anchor also on Stage 1's depths, `anchor`).
fn signature(
    problem: &Problem,
    stage: Stage,
    stage_cfg: &str,
    start: &MotionParams,
    anchor: Option<&tch::Tensor>,
) -> Result<String> {
    let mask = match (stage, problem.marker_mask()) {
        (Stage::Three, (Some(m), source)) => {
            let bytes: Vec<u8> = m.visible.iter().map(|&v| u8::from(v)).collect();
            serde_json::json!({"source": source, "fnv1a64": crate::output::fnv1a64(&bytes)})
        }
        _ => serde_json::Value::Null,
    };
    let mut sig = serde_json::json!({
        "stage": stage.number(),
        "recording": crate::outdir::path_key(&problem.recording_dir),
        "frames": problem.frames,
        "model": crate::outdir::path_key(problem.body.model.path()),
        "config": stage_cfg,
        "start": params_checksum(start)?,
        "mask": mask,
    });
    // only with the anchor, so that the signatures of fits without it stay as they were
    if let Some(z) = anchor {
        sig["stage1_depth"] = serde_json::json!(crate::output::tensor_checksum(z)?);
    }
    Ok(sig.to_string())
}

/// Before a temporal stage with the depth anchor: Stage 1's pelvis depth (camera z) per frame,
/// the anchor's target, posed from Stage 1's result (once per fit).
fn ensure_stage1_depth(run: &Run<'_>) -> Result<()> {
    let problem = run.problem;
    if problem.stage1_depth().is_some() {
        return Ok(());
    }
    let s1 = run.previous(Stage::One)?;
    let posed = tch::no_grad(|| crate::objective::pose(problem, &s1))?;
    problem.set_stage1_depth(&crate::params::flat_f64(&posed.pelvis_depth())?)
}

/// Before Stage 3 on a recording without marker masks: computes them from Stage 1 by LEMO's
/// rule, writes them to `stage1/mask_markers.npy` and lets Stage 3 use them.
fn ensure_masks(run: &Run<'_>) -> Result<()> {
    let problem = run.problem;
    if problem.marker_mask().0.is_some() {
        return Ok(());
    }
    let s1 = run.previous(Stage::One)?;
    let mask = crate::masks::marker_masks(
        &problem.rec,
        &problem.body,
        problem.pose_prior.as_ref(),
        &s1,
    )?;
    let path = stage_dir(&run.opts.out, Stage::One).join("mask_markers.npy");
    mask.save(&path)?;
    let frames = mask.occluded_frames().iter().filter(|o| **o).count();
    tracing::info!(
        "{}: no marker masks in the recording; computed them from Stage 1 ({frames} of {} frames with an occluded marker), written to {}",
        problem.recording_dir.display(),
        mask.frames,
        path.display()
    );
    problem.set_computed_mask(mask);
    Ok(())
}

/// A stage's configuration as its signature records it.
pub(crate) fn stage_config_text(cfg: &FitConfig, stage: Stage) -> String {
    match stage {
        Stage::One => serde_json::to_string(&cfg.stage1),
        Stage::Two => serde_json::to_string(&cfg.stage2),
        Stage::Three => serde_json::to_string(&cfg.stage3),
    }
    .unwrap_or_default()
}

/// The stages to run, in the given order, each once. Stage 1 (per frame) can only come first;
/// the temporal stages run in any order (`1,3,2` is Table S1's swap).
fn plan(opts: &PipelineOptions) -> Result<Vec<Stage>> {
    let stages = opts.stages.clone();
    let err = |message: String| FitError::Config {
        field: "--stages".into(),
        message,
    };
    if stages.is_empty() {
        return Err(err("give stages among 1, 2, 3".into()));
    }
    for (i, s) in stages.iter().enumerate() {
        if stages[..i].contains(s) {
            return Err(err(format!("{s} is given twice")));
        }
        if *s == Stage::One && i > 0 {
            return Err(err(
                "stage 1 fits every frame from the recording's start and can only come first"
                    .into(),
            ));
        }
    }
    Ok(stages)
}

/// The stages whose results derive from `stage`'s in a run of `order`: those after it in the
/// order, and the stages not in the run that would start from it by default (the later ones).
pub(crate) fn derived_from(stage: Stage, order: &[Stage]) -> Vec<Stage> {
    let at = order.iter().position(|s| *s == stage);
    let mut out: Vec<Stage> = at.map_or(&[][..], |i| &order[i + 1..]).to_vec();
    out.extend(
        Stage::ALL
            .into_iter()
            .filter(|s| *s > stage && !order.contains(s)),
    );
    out
}

/// The pipeline's state between stages: the initial parameters and the results so far.
struct Run<'a> {
    problem: &'a Problem,
    cfg: &'a FitConfig,
    opts: &'a PipelineOptions,
    /// The stages of this run, in order.
    order: Vec<Stage>,
    init: MotionParams,
    results: Vec<StageResult>,
}

impl Run<'_> {
    /// A stage's result: from this run, else from an earlier run's `params.npz`.
    fn previous(&self, stage: Stage) -> Result<MotionParams> {
        if let Some(r) = self.results.iter().find(|r| r.stage == stage) {
            return Ok(r.params.copy());
        }
        let dir = stage_dir(&self.opts.out, stage);
        output::read_stage(&dir, self.problem, &self.init)?.ok_or_else(|| FitError::Input {
            path: dir.join("params.npz"),
            message: format!(
                "needed as the start of a later stage: run {stage} first (or include it in --stages)"
            ),
        })
    }

    /// Where `stage` starts: the result of the stage before it in this run's order; else, as
    /// by default, Stage 2 from Stage 1 and Stage 3 from its configured start.
    fn start(&self, stage: Stage) -> Result<MotionParams> {
        let at = self.order.iter().position(|s| *s == stage).unwrap_or(0);
        if stage != Stage::One
            && let Some(before) = at.checked_sub(1).map(|i| self.order[i])
        {
            return self.previous(before);
        }
        match stage {
            Stage::One => Ok(self.init.copy()),
            Stage::Two => self.previous(Stage::One),
            Stage::Three => match self.cfg.stage3.init {
                Stage3Init::Stage2 => self.previous(Stage::Two),
                Stage3Init::Stage1 => self.previous(Stage::One),
            },
        }
    }
}

/// A finished stage of the same fit (same signature), when `resume` allows reusing it.
fn reuse(
    problem: &Problem,
    stage: Stage,
    dir: &Path,
    sig: &str,
    start: &MotionParams,
) -> Result<Option<StageResult>> {
    let sig_path = dir.join("signature.json");
    if !std::fs::read_to_string(&sig_path).is_ok_and(|s| s == sig) {
        return Ok(None);
    }
    let Some(params) = output::read_stage(dir, problem, start)? else {
        return Ok(None);
    };
    let windows = if stage == Stage::One {
        Vec::new()
    } else {
        temporal::read_logs(&dir.join("windows"))?
    };
    Ok(Some(StageResult {
        stage,
        dir: dir.to_path_buf(),
        params,
        frame_losses: Vec::new(),
        windows,
        reused: true,
    }))
}

/// Runs one stage from `start`: (parameters, Stage 1 losses, window logs).
fn compute(
    run: &Run<'_>,
    stage: Stage,
    dir: &Path,
    sig: &str,
    start: &MotionParams,
    progress: &mut dyn FnMut(Progress),
) -> Result<(MotionParams, Vec<Vec<f64>>, Vec<WindowLog>)> {
    let (problem, cfg) = (run.problem, run.cfg);
    if stage == Stage::One {
        let frames = problem.frames;
        let r = stage1::run(problem, start, &cfg.stage1, &mut |frame| {
            progress(Progress::Frame { frame, frames })
        })?;
        return Ok((r.params, r.losses, Vec::new()));
    }
    let ts = temporal_stage(cfg, stage);
    let store = WindowStore::open(&dir.join("windows"), sig, run.opts.resume)?;
    let windows = crate::windows::plan_windows(problem.frames, &ts.window)?.len();
    let steps = match &ts.optimizer {
        OptimizerConfig::Adam { iterations, .. } => *iterations,
        OptimizerConfig::Lbfgs { .. } => 0,
    };
    let (p, logs) = temporal::run(problem, start, &ts, &store, &mut |window, step| {
        progress(Progress::Step {
            stage,
            window,
            windows,
            step,
            steps,
        })
    })?;
    Ok((p, Vec::new(), logs))
}

/// Every check of a run that needs no computation, before anything is written: the
/// configuration, the stages, the recording's length for the temporal stages and the output
/// folder ([`crate::outdir::check`]).
pub fn preflight(problem: &Problem, cfg: &FitConfig, opts: &PipelineOptions) -> Result<()> {
    cfg.validate()?;
    let stages = plan(opts)?;
    let min = crate::config::MIN_WINDOW_FRAMES;
    if stages.iter().any(|s| *s != Stage::One) && problem.frames < min {
        return Err(FitError::Input {
            path: problem.recording_dir.clone(),
            message: format!(
                "{} frames: the temporal stages need at least {min} (fit it with --stages 1)",
                problem.frames
            ),
        });
    }
    crate::outdir::check(&opts.out, problem, cfg, &stages, opts.resume)
}

/// Runs the requested stages (after [`preflight`]). Before a stage is computed, the results
/// derived from its old result are removed ([`crate::outdir::invalidate_after`]); a stage is
/// finished — its `signature.json` written — once its parameters, motion and losses are.
pub fn run(
    problem: &Problem,
    cfg: &FitConfig,
    opts: &PipelineOptions,
    progress: &mut dyn FnMut(Progress),
) -> Result<Vec<StageResult>> {
    preflight(problem, cfg, opts)?;
    let stages = plan(opts)?;
    let mut run = Run {
        problem,
        cfg,
        opts,
        order: stages.clone(),
        init: stage1::initial_params(problem)?,
        results: Vec::new(),
    };
    for &stage in &stages {
        let dir = stage_dir(&opts.out, stage);
        let start = run.start(stage)?;
        if stage == Stage::Three {
            ensure_masks(&run)?;
        }
        let anchored = stage != Stage::One && temporal_stage(cfg, stage).uses_depth_anchor();
        if anchored {
            ensure_stage1_depth(&run)?;
        }
        let anchor = problem.stage1_depth().filter(|_| anchored);
        let sig = signature(
            problem,
            stage,
            &stage_config_text(cfg, stage),
            &start,
            anchor,
        )?;
        if opts.resume
            && let Some(r) = reuse(problem, stage, &dir, &sig, &start)?
        {
            run.results.push(r);
            progress(Progress::StageDone {
                stage,
                reused: true,
            });
            continue;
        }
        crate::outdir::invalidate_after(&opts.out, stage, &derived_from(stage, &stages))?;
        tracing::info!(
            stage = stage.number(),
            frames = problem.frames,
            "running stage"
        );
        let (params, frame_losses, windows) = compute(&run, stage, &dir, &sig, &start, progress)?;
        output::write_stage(&dir, problem, &params)?;
        let result = StageResult {
            stage,
            dir,
            params,
            frame_losses,
            windows,
            reused: false,
        };
        crate::report::write_losses(&result)?;
        lemo_io::write_atomic_bytes(&result.dir.join("signature.json"), sig.as_bytes())?;
        run.results.push(result);
        progress(Progress::StageDone {
            stage,
            reused: false,
        });
    }
    Ok(run.results)
}
