//! Shared by the integration tests: paths, the assets of the Anny body, short synthetic recordings
//! and posing a motion file.
#![allow(clippy::unwrap_used, dead_code)]

use std::path::{Path, PathBuf};

use lemo_body::BodyModel;
use lemo_fit::AssetPaths;
use lemo_synth::{InitialFits, SceneSource, SynthOptions, SynthRecording, synthesize};
use tch::{Kind, Tensor};

pub fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..")
}

/// LEMO's vendored files (fixtures/lemo).
pub fn lemo_data() -> PathBuf {
    lemo_testkit::lemo_fixtures()
}

/// Anny with its assets, LEMO's smoothness prior and the shipped pose and infilling priors.
pub fn assets() -> AssetPaths {
    let l = lemo_data();
    AssetPaths {
        model: repo().join("fixtures/anny/anny_smplx55_tpose.npz"),
        body_assets: repo().join("fixtures/anny"),
        smooth_weights: vec![l.join("smooth_prior/Enc_last_model.safetensors")],
        smooth_stats: l
            .join("preprocess_stats/preprocess_stats_smooth_withHand_global_markers.npz"),
        pose_prior: Some(repo().join("fixtures/priors/pose_prior.safetensors")),
        infill_weights: Some(repo().join("fixtures/priors/infill_prior.safetensors")),
        infill_stats: Some(repo().join("fixtures/priors/infill_prior_stats.npz")),
    }
}

/// Options for a synthetic recording of the shipped walk on Anny in `scene`, under `out`, with
/// noisy initial per-frame fits and the ground truth's marker masks in the recording (Stage 3
/// tests that run no Stage 1 read them).
pub fn synth_options(scene: &str, out: &Path) -> SynthOptions {
    let mut o = SynthOptions::new(
        repo().join("fixtures/motion/cmu_131_02_walk.npz"),
        repo().join("fixtures/anny/anny_smplx55_tpose.npz"),
        SceneSource::Named(scene.into()),
        out.to_path_buf(),
    );
    o.initial_fits = InitialFits::Noisy;
    o.marker_masks = lemo_synth::MarkerMasks::Recording;
    o
}

pub fn synth(opts: &SynthOptions) -> SynthRecording {
    synthesize(opts).unwrap()
}

/// Body joints 0..22 (flat `[T, 22, 3]`) and vertices (flat `[T, V, 3]`) of `m`.
pub fn pose(model: &BodyModel, m: &lemo_motion::SmplxMotion) -> (Vec<f64>, Vec<f64>) {
    let out = lemo_motion::posed::forward_motion(model, m).unwrap();
    let flat = |x: &Tensor| Vec::<f64>::try_from(&x.to_kind(Kind::Double).reshape([-1])).unwrap();
    (flat(&out.joints.narrow(1, 0, 22)), flat(&out.vertices))
}
