//! One recording fitted end to end: the problem loaded, the pipeline run, every stage's losses
//! written, the final motion copied to `fit.npz`, the metadata, and — when the recording has
//! ground truth — the metrics after every stage, `metrics.json` and `report.md`.

use std::path::{Path, PathBuf};
use std::time::Instant;

use lemo_eval::GroundTruth;
use tch::Device;

use crate::config::FitConfig;
use crate::error::{FitError, Result};
use crate::pipeline::{self, PipelineOptions, Progress, Stage, StageResult};
use crate::problem::{AssetPaths, Problem};
use crate::report::{self, StageMetrics};

/// Whether a fit with ground truth is evaluated.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Evaluation {
    /// After every stage, when the recording has ground truth.
    WithGroundTruth,
    Skip,
}

/// What to fit and how.
#[derive(Clone, Debug)]
pub struct RecordingFit {
    pub recording: PathBuf,
    pub out: PathBuf,
    pub config: FitConfig,
    pub paths: AssetPaths,
    pub stages: Vec<Stage>,
    pub resume: bool,
    pub evaluation: Evaluation,
    pub device: Device,
}

/// The result of [`fit_recording`].
#[derive(Debug)]
pub struct FitOutcome {
    pub problem: Problem,
    pub results: Vec<StageResult>,
    /// The evaluated rows (initial fits, then every stage); empty without ground truth.
    pub metrics: Vec<StageMetrics>,
    /// Stage 3's predicted foot contacts per frame.
    pub contacts: Option<Vec<[bool; 4]>>,
    pub seconds: f64,
}

/// Events of [`fit_recording`] for a caller's display.
pub trait FitObserver {
    /// Progress within a stage.
    fn progress(&mut self, p: Progress);
    /// A row of metrics is ready (the initial fits, or a stage just finished).
    fn metrics(&mut self, row: &StageMetrics, reused: bool);
}

/// The name of the reference row of the recording's own per-frame fits.
pub const INPUT_ROW: &str = "input fits";

/// The recording's initial per-frame fits as a reference row (none when the recording has no
/// fits). Frames without a fit are held at the previous frame's fit, as Stage 1 starts from
/// them; the row's name and a warning say how many.
fn input_row(problem: &Problem, gt: &GroundTruth, out: &Path) -> Result<Option<StageMetrics>> {
    let fits = &problem.rec.fits;
    let missing = fits.iter().filter(|f| f.is_none()).count();
    if missing == fits.len() {
        return Ok(None);
    }
    let name = if missing == 0 {
        INPUT_ROW.to_string()
    } else {
        let first = fits.iter().position(Option::is_none).unwrap_or(0);
        tracing::warn!(
            "{missing} of {} frames have no initial fit (the first: {}); the `{INPUT_ROW}` row holds the previous frame's fit there",
            fits.len(),
            problem
                .rec
                .layout
                .fit_file(&problem.rec.frames[first])
                .display()
        );
        format!("{INPUT_ROW} ({missing} of {} frames held)", fits.len())
    };
    let init = crate::stage1::initial_params(problem)?;
    let dir = out.join("input");
    crate::output::write_stage(&dir, problem, &init)?;
    Ok(Some(StageMetrics {
        name,
        metrics: gt.evaluate_file(&dir.join("motion.npz"))?,
    }))
}

/// Runs the stages of `f`, evaluating each as it finishes (see the module documentation).
pub fn fit_recording(f: &RecordingFit, observer: &mut dyn FitObserver) -> Result<FitOutcome> {
    let started = Instant::now();
    let problem = Problem::load(&f.recording, &f.paths, f.device)?;
    let opts = PipelineOptions {
        out: f.out.clone(),
        stages: f.stages.clone(),
        resume: f.resume,
    };
    // every check before the first write (the output folder's included)
    pipeline::preflight(&problem, &f.config, &opts)?;
    let gt = match f.evaluation {
        Evaluation::WithGroundTruth => GroundTruth::for_recording(&problem.rec, &f.paths.model)?,
        Evaluation::Skip => None,
    };
    std::fs::create_dir_all(&f.out).map_err(|e| lemo_io::IoError::Io {
        path: f.out.clone(),
        source: e,
    })?;
    for p in lemo_io::remove_stale_temp_files(&f.out, 3)? {
        tracing::info!("removed {}, left by an interrupted writer", p.display());
    }
    let mut rows = Vec::new();
    if let Some(g) = &gt
        && let Some(row) = input_row(&problem, g, &f.out)?
    {
        observer.metrics(&row, false);
        rows.push(row);
    }
    let mut eval_error: Option<FitError> = None;
    let results = pipeline::run(&problem, &f.config, &opts, &mut |p| {
        if let (Progress::StageDone { stage, reused }, Some(g)) = (p, &gt) {
            let motion = pipeline::stage_dir(&f.out, stage).join("motion.npz");
            match g.evaluate_file(&motion) {
                Ok(metrics) => {
                    let row = StageMetrics {
                        name: stage.to_string(),
                        metrics,
                    };
                    observer.metrics(&row, reused);
                    rows.push(row);
                }
                Err(e) => eval_error = Some(e.into()),
            }
        }
        observer.progress(p);
    })?;
    if let Some(e) = eval_error {
        return Err(e);
    }
    finish(f, problem, results, rows, gt.as_ref(), started)
}

/// The outputs after the stages: losses, `fit.npz`, metadata, metrics and report.
fn finish(
    f: &RecordingFit,
    problem: Problem,
    results: Vec<StageResult>,
    rows: Vec<StageMetrics>,
    gt: Option<&GroundTruth>,
    started: Instant,
) -> Result<FitOutcome> {
    let contacts = results
        .iter()
        .find(|r| r.stage == Stage::Three)
        .map(|r| report::stitched_contacts(r, problem.frames));
    if let Some(last) = results.last() {
        lemo_io::copy_atomic(&last.dir.join("motion.npz"), &f.out.join("fit.npz"))?;
    }
    let seconds = started.elapsed().as_secs_f64();
    let inputs = report::input_sources(&problem, &f.config);
    report::write_metadata(
        &f.out,
        &f.recording,
        &f.config,
        &f.paths,
        (&results, &inputs),
        seconds,
    )?;
    if let Some(g) = gt {
        report::write_metrics(&f.out, &f.recording, &rows)?;
        report::write_report(&f.out, g, (&rows, &inputs), &results, contacts.as_deref())?;
    }
    Ok(FitOutcome {
        problem,
        results,
        metrics: rows,
        contacts,
        seconds,
    })
}
