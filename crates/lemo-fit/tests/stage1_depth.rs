//! Stage 1 as PROX-D on a synthetic RGB-D recording (Kinect-like depth noise, no initial fits):
//! with its depth images it must land clearly closer to the ground truth than the same recording
//! fitted RGB-only (Depth/ removed), and the marker masks computed from its fit must agree with
//! the ones the recording ships.
#![allow(clippy::unwrap_used)]

mod common;

use common::{assets, repo, synth, synth_options};
use lemo_fit::{Preset, Problem};
use lemo_synth::InitialFits;
use tch::Device;

/// Stage 1 with the demo preset, then its MPJPE (mm, 22 body joints) against the ground truth.
fn stage1_mpjpe_mm(
    rec_dir: &std::path::Path,
    out: &std::path::Path,
) -> (f64, Problem, lemo_fit::MotionParams) {
    let problem = Problem::load(rec_dir, &assets(), Device::Cpu).unwrap();
    let cfg = Preset::Demo.config().unwrap();
    let init = lemo_fit::stage1::initial_params(&problem).unwrap();
    let r = lemo_fit::stage1::run(&problem, &init, &cfg.stage1, &mut |_| {}).unwrap();
    lemo_fit::output::write_stage(out, &problem, &r.params).unwrap();
    let gt = lemo_eval::GroundTruth::for_recording(&problem.rec, &assets().model)
        .unwrap()
        .expect("ground truth");
    let m = gt.evaluate_file(&out.join("motion.npz")).unwrap();
    (m.joints.mpjpe_mm, problem, r.params)
}

#[test]
fn depth_images_make_stage1_accurate_and_masks_follow() {
    let dir = tempfile::tempdir().unwrap();
    let mut so = synth_options("counter", &dir.path().join("data"));
    so.markers = Some(repo().join("fixtures/anny/SSM2.json"));
    so.initial_fits = InitialFits::Off;
    so.max_frames = Some(12);
    so.frame_dropout = 0.0;
    so.keypoint_noise_px = 4.0;
    so.sdf_dim = 48;
    let s = synth(&so);
    let rec_dir = s.layout.recording_dir();
    assert!(rec_dir.join("Depth").is_dir(), "synth writes depth images");
    assert!(s.fits.is_empty(), "no initial fits by default");

    let (with_depth, problem, params) = stage1_mpjpe_mm(&rec_dir, &dir.path().join("rgbd"));
    // masks from the Stage 1 fit against the recording's own (ground-truth) masks
    let mask = lemo_fit::masks::marker_masks(
        &problem.rec,
        &problem.body,
        problem.pose_prior.as_ref(),
        &params,
    )
    .unwrap();
    let agreement = mask.agreement(s.marker_mask.as_ref().unwrap()).unwrap();
    drop(problem);

    std::fs::rename(rec_dir.join("Depth"), dir.path().join("Depth.off")).unwrap();
    let (rgb_only, _, _) = stage1_mpjpe_mm(&rec_dir, &dir.path().join("rgb"));
    println!(
        "Stage 1 MPJPE: {with_depth:.1} mm with depth, {rgb_only:.1} mm RGB-only (ratio {:.3}); masks from Stage 1 agree on {:.2} % of the entries",
        with_depth / rgb_only,
        100.0 * agreement
    );
    assert!(
        with_depth <= 0.7 * rgb_only,
        "depth must help: {with_depth:.1} mm vs {rgb_only:.1} mm RGB-only"
    );
    assert!(agreement >= 0.95, "mask agreement {agreement}");
}
