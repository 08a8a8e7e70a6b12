//! The multi-stage pipeline on one recording: Stage 1 → Stage 2 → Stage 3, each stage's result in
//! `<out>/stageN/` (see [`crate::output`]), the temporal stages' windows in
//! `<out>/stageN/windows/` so that `resume` continues an interrupted run.
//!
//! A stage that is not requested but whose result another stage needs is read from
//! `<out>/stageN/params.npz` (e.g. `--stages 3` after a run of 1 and 2).

use std::path::{Path, PathBuf};

use crate::config::{FitConfig, Stage3Init};
use crate::error::{FitError, Result};
use crate::output::{self, params_checksum};
use crate::params::MotionParams;
use crate::problem::Problem;
use crate::stage1;
use crate::temporal::{self, TemporalStage, WindowLog, WindowStore};

/// Options of [`run`].
#[derive(Clone, Debug)]
pub struct PipelineOptions {
    pub out: PathBuf,
    /// Stages to run, ascending (1, 2, 3).
    pub stages: Vec<u8>,
    pub resume: bool,
}

/// One stage's result.
#[derive(Debug)]
pub struct StageResult {
    pub stage: u8,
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
    Step { stage: u8, window: usize, windows: usize, step: usize, steps: usize },
    /// A stage's result is written (or was reused) in `dir`.
    StageDone { stage: u8, reused: bool },
}

pub fn stage_dir(out: &Path, stage: u8) -> PathBuf {
    out.join(format!("stage{stage}"))
}

fn temporal_stage(cfg: &FitConfig, stage: u8) -> TemporalStage {
    if stage == 2 {
        let s = &cfg.stage2;
        TemporalStage { name: "stage2".into(), window: s.window.clone(), optimizer: s.optimizer.clone(), weights: s.weights.clone(), friction: s.friction.clone(), keypoints: s.keypoints.clone(), infill: None }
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
        }
    }
}

/// What a stage's result depends on.
fn signature(problem: &Problem, stage: u8, stage_cfg: &str, start: &MotionParams) -> Result<String> {
    Ok(serde_json::json!({
        "stage": stage,
        "recording": problem.recording_dir.display().to_string(),
        "frames": problem.frames,
        "model": problem.body.model.path().display().to_string(),
        "config": stage_cfg,
        "start": params_checksum(start)?,
    })
    .to_string())
}

fn stage_config_text(cfg: &FitConfig, stage: u8) -> String {
    match stage {
        1 => serde_json::to_string(&cfg.stage1),
        2 => serde_json::to_string(&cfg.stage2),
        _ => serde_json::to_string(&cfg.stage3),
    }
    .unwrap_or_default()
}

/// Runs the requested stages.
pub fn run(problem: &Problem, cfg: &FitConfig, opts: &PipelineOptions, progress: &mut dyn FnMut(Progress)) -> Result<Vec<StageResult>> {
    cfg.validate()?;
    let mut stages = opts.stages.clone();
    stages.sort_unstable();
    stages.dedup();
    if stages.is_empty() || stages.iter().any(|s| !(1..=3).contains(s)) {
        return Err(FitError::Config { field: "--stages".into(), message: format!("{:?}: give stages among 1, 2, 3", opts.stages) });
    }
    let init = stage1::initial_params(problem)?;
    let mut results: Vec<StageResult> = Vec::new();
    let previous = |results: &[StageResult], stage: u8| -> Result<MotionParams> {
        if let Some(r) = results.iter().find(|r| r.stage == stage) {
            return Ok(r.params.copy());
        }
        let dir = stage_dir(&opts.out, stage);
        output::read_stage(&dir, problem, &init)?.ok_or_else(|| FitError::Input {
            path: dir.join("params.npz"),
            message: format!("needed as the start of a later stage: run stage {stage} first (or include it in --stages)"),
        })
    };
    for &stage in &stages {
        let dir = stage_dir(&opts.out, stage);
        let start = match stage {
            1 => init.copy(),
            2 => previous(&results, 1)?,
            _ => match cfg.stage3.init {
                Stage3Init::Stage2 => previous(&results, 2)?,
                Stage3Init::Stage1 => previous(&results, 1)?,
            },
        };
        let sig = signature(problem, stage, &stage_config_text(cfg, stage), &start)?;
        let sig_path = dir.join("signature.json");
        // a finished stage of the same fit is reused with --resume
        if opts.resume
            && std::fs::read_to_string(&sig_path).is_ok_and(|s| s == sig)
            && let Some(p) = output::read_stage(&dir, problem, &start)?
        {
            let windows = if stage == 1 { Vec::new() } else { temporal::read_logs(&dir.join("windows"))? };
            results.push(StageResult { stage, dir, params: p, frame_losses: Vec::new(), windows, reused: true });
            progress(Progress::StageDone { stage, reused: true });
            continue;
        }
        let _ = std::fs::remove_file(&sig_path);
        tracing::info!(stage, frames = problem.frames, "running stage");
        let (params, frame_losses, windows) = if stage == 1 {
            let frames = problem.frames;
            let r = stage1::run(problem, &start, &cfg.stage1, &mut |frame| progress(Progress::Frame { frame, frames }))?;
            (r.params, r.losses, Vec::new())
        } else {
            let ts = temporal_stage(cfg, stage);
            let store = WindowStore::open(&dir.join("windows"), &sig, opts.resume)?;
            let n_win = crate::windows::plan_windows(problem.frames, &ts.window)?.len();
            let steps = match &ts.optimizer {
                crate::config::OptimizerConfig::Adam { iterations, .. } => *iterations,
                crate::config::OptimizerConfig::Lbfgs { .. } => 0,
            };
            let (p, logs) = temporal::run(problem, &start, &ts, &store, &mut |window, step| progress(Progress::Step { stage, window, windows: n_win, step, steps }))?;
            (p, Vec::new(), logs)
        };
        output::write_stage(&dir, problem, &params)?;
        lemo_io::write_atomic_bytes(&sig_path, sig.as_bytes())?;
        results.push(StageResult { stage, dir, params, frame_losses, windows, reused: false });
        progress(Progress::StageDone { stage, reused: false });
    }
    Ok(results)
}
