//! The recording the Stage 1 / Stage 2 / converge benchmarks share: CMU 131_02 (a training
//! motion) on Anny behind a counter, `lemo synth` defaults without frame dropout, and the assets
//! they fit it with (LEMO's encoder, no pose prior: axis-angle poses, as the PyTorch reference
//! takes them).
// Each benchmark uses part of this module.
#![allow(dead_code)]

use std::path::{Path, PathBuf};

use lemo_fit::AssetPaths;
use lemo_synth::{SceneSource, SynthOptions, SynthRecording, synthesize};

/// The repository root.
pub fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..")
}

/// The first `frames` frames of the benchmark recording, written under `dir/data`.
pub fn synthesize_recording(
    dir: &Path,
    frames: usize,
) -> Result<SynthRecording, lemo_synth::SynthError> {
    let repo = repo();
    let mut so = SynthOptions::new(
        repo.join("fixtures/motion/cmu_131_02_walk.npz"),
        repo.join("fixtures/anny/anny_smplx55_tpose.npz"),
        SceneSource::Named("counter".into()),
        dir.join("data"),
    );
    so.markers = Some(repo.join("fixtures/anny/SSM2.json"));
    so.max_frames = Some(frames);
    so.frame_dropout = 0.0;
    synthesize(&so)
}

/// Whether the assets include the shipped infilling prior (Stage 3).
#[derive(Clone, Copy, PartialEq, Eq)]
pub enum Infill {
    Without,
    Shipped,
}

/// Anny, LEMO's released smoothness encoder and statistics, no pose prior.
pub fn assets(infill: Infill) -> AssetPaths {
    let repo = repo();
    let lemo = repo.join("fixtures/lemo");
    let (infill_weights, infill_stats) = match infill {
        Infill::Without => (None, None),
        Infill::Shipped => (
            Some(repo.join("fixtures/priors/infill_prior.safetensors")),
            Some(repo.join("fixtures/priors/infill_prior_stats.npz")),
        ),
    };
    AssetPaths {
        model: repo.join("fixtures/anny/anny_smplx55_tpose.npz"),
        body_assets: repo.join("fixtures/anny"),
        smooth_weights: vec![lemo.join("smooth_prior/Enc_last_model.safetensors")],
        smooth_stats: lemo
            .join("preprocess_stats/preprocess_stats_smooth_withHand_global_markers.npz"),
        pose_prior: None,
        infill_weights,
        infill_stats,
    }
}

/// The converge benchmark's window problem: the first 100 frames of the recording, with the
/// shipped infilling prior, Stage 3's marker masks computed from Stage 1 as `lemo fit` makes
/// them, and the Stage 1 start both temporal stages begin from (the `demo` preset's Stage 1).
pub struct ConvergeSetup {
    /// Holds the synthetic recording; dropped with the setup.
    pub work: tempfile::TempDir,
    pub assets: AssetPaths,
    pub problem: lemo_fit::Problem,
    /// Stage 1's result with the recording's mean betas in every frame.
    pub start: lemo_fit::MotionParams,
    /// Stage 1's wall time, 0 when it was read from the cache.
    pub stage1_seconds: f64,
    /// Frames with at least one occluded marker.
    pub occluded_frames: usize,
}

/// Builds [`ConvergeSetup`]. With `cache`, Stage 1's result is read from `cache` when it exists
/// and written there when it does not.
pub fn converge_setup(cache: Option<&Path>) -> Result<ConvergeSetup, Box<dyn std::error::Error>> {
    let work = tempfile::tempdir()?;
    let synth = synthesize_recording(work.path(), 100)?;
    let assets = assets(Infill::Shipped);
    let problem =
        lemo_fit::Problem::load(&synth.layout.recording_dir(), &assets, tch::Device::Cpu)?;
    let (stage1, stage1_seconds) = match cache {
        Some(c) if c.exists() => (lemo_fit::MotionParams::load(c, tch::Device::Cpu)?, 0.0),
        _ => {
            let t1 = std::time::Instant::now();
            let demo = lemo_fit::Preset::Demo.config()?;
            let init = lemo_fit::stage1::initial_params(&problem)?;
            let r = lemo_fit::stage1::run(&problem, &init, &demo.stage1, &mut |_| {})?;
            let seconds = t1.elapsed().as_secs_f64();
            if let Some(c) = cache {
                let mut w = lemo_io::NpzWriter::new();
                r.params.add_to(&mut w)?;
                w.write(c)?;
            }
            (r.params, seconds)
        }
    };
    // the recording has no marker masks: Stage 3's, as `lemo fit` makes them, from Stage 1
    let mask = lemo_fit::masks::marker_masks(
        &problem.rec,
        &problem.body,
        problem.pose_prior.as_ref(),
        &stage1,
    )?;
    let occluded_frames = mask.occluded_frames().iter().filter(|o| **o).count();
    problem.set_computed_mask(mask);
    let start = lemo_fit::temporal::with_mean_betas(&stage1);
    Ok(ConvergeSetup {
        work,
        assets,
        problem,
        start,
        stage1_seconds,
        occluded_frames,
    })
}
