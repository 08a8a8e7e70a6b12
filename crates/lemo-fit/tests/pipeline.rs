//! The whole pipeline on a short synthetic recording (a shipped CMU walk on the Anny body behind a
//! counter that hides the legs part of the time): each stage must do its job.
#![allow(clippy::unwrap_used)]

use std::path::{Path, PathBuf};

use lemo_body::{BodyModel, BodyParams, LoadOptions};
use lemo_fit::config::{OptimizerConfig, WindowConfig};
use lemo_fit::pipeline::{self, PipelineOptions};
use lemo_fit::{AssetPaths, FitError, Preset, Problem};
use lemo_io::{Dim, Npz};
use lemo_metrics as m;
use lemo_scene::synth::{synthesize, SceneSource, SynthOptions};
use tch::{Device, Kind, Tensor};

fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn lemo_data() -> PathBuf {
    std::env::var("LEMO_DATA").map(PathBuf::from).unwrap_or_else(|_| repo().join("../shared/data/lemo"))
}

fn assets() -> AssetPaths {
    let l = lemo_data();
    AssetPaths {
        model: repo().join("fixtures/anny/anny_smplx55_tpose.npz"),
        body_assets: repo().join("fixtures/anny"),
        smooth_weights: vec![l.join("weights/smooth_prior/Enc_last_model.npz")],
        smooth_stats: l.join("preprocess_stats/preprocess_stats_smooth_withHand_global_markers.npz"),
        pose_prior: Some(repo().join("fixtures/priors/pose_prior.safetensors")),
        infill_weights: Some(repo().join("fixtures/priors/infill_prior.safetensors")),
        infill_stats: Some(repo().join("fixtures/priors/infill_prior_stats.npz")),
    }
}

/// Body joints [T, 22, 3] and vertices [T, V, 3] of an AMASS SMPL-X G file.
fn pose_file(model: &BodyModel, path: &Path) -> (Vec<f64>, Vec<f64>, usize, usize) {
    let npz = Npz::open(path).unwrap();
    let (s, poses) = npz.f64("poses", &[Dim::Any, Dim::Is(165)]).unwrap();
    let (_, trans) = npz.f64("trans", &[Dim::Is(s[0]), Dim::Is(3)]).unwrap();
    let (_, betas) = npz.f64("betas", &[Dim::Any]).unwrap();
    let t = s[0] as i64;
    let p = Tensor::from_slice(&poses).reshape([t, 165]).to_kind(Kind::Float);
    let nb = betas.len().min(model.num_betas()) as i64;
    let out = tch::no_grad(|| {
        model.forward(&BodyParams {
            betas: Some(Tensor::from_slice(&betas[..nb as usize]).reshape([1, nb]).to_kind(Kind::Float)),
            global_orient: Some(p.narrow(1, 0, 3)),
            body_pose: Some(p.narrow(1, 3, 63)),
            jaw_pose: Some(p.narrow(1, 66, 3)),
            leye_pose: Some(p.narrow(1, 69, 3)),
            reye_pose: Some(p.narrow(1, 72, 3)),
            left_hand_pose: Some(p.narrow(1, 75, 45)),
            right_hand_pose: Some(p.narrow(1, 120, 45)),
            transl: Some(Tensor::from_slice(&trans).reshape([t, 3]).to_kind(Kind::Float)),
            ..Default::default()
        })
    })
    .unwrap();
    let flat = |x: &Tensor| Vec::<f64>::try_from(&x.to_kind(Kind::Double).reshape([-1])).unwrap();
    let nv = out.vertices.size()[1] as usize;
    (flat(&out.joints.narrow(1, 0, 22)), flat(&out.vertices), s[0], nv)
}

struct Scores {
    mpjpe_occluded: f64,
    accel_error: f64,
    pskl: f64,
    non_collision: f64,
}

#[test]
fn each_stage_does_its_job() {
    let dir = tempfile::tempdir().unwrap();
    let mut so = SynthOptions::new(
        repo().join("fixtures/motion/cmu_131_02_walk.npz"),
        repo().join("fixtures/anny/anny_smplx55_tpose.npz"),
        SceneSource::Named("counter".into()),
        dir.path().join("data"),
    );
    so.markers = Some(repo().join("fixtures/anny/SSM2.json"));
    so.max_frames = Some(45);
    so.keypoint_noise_px = 4.0;
    so.sdf_dim = 64;
    let synth = synthesize(&so).unwrap();
    assert!(synth.frames_with_occluded_markers > 0.2, "the scene must occlude: {}", synth.frames_with_occluded_markers);
    let rec_dir = synth.layout.recording_dir();

    let mut cfg = Preset::Demo.config().unwrap();
    let win = WindowConfig { frames: 30, stride: 21, frozen: 5 };
    cfg.stage2.window = win.clone();
    cfg.stage3.window = win;
    cfg.stage2.optimizer = OptimizerConfig::Adam { lr: 0.005, iterations: 40, lr_steps: vec![] };
    cfg.stage3.optimizer = OptimizerConfig::Adam { lr: 0.005, iterations: 40, lr_steps: vec![] };
    cfg.stage3.infill.finetune_steps = 5;

    let problem = Problem::load(&rec_dir, &assets(), Device::Cpu).unwrap();
    let out = dir.path().join("fit");
    let opts = PipelineOptions { out: out.clone(), stages: vec![1, 2, 3], resume: false };
    let results = pipeline::run(&problem, &cfg, &opts, &mut |_| {}).unwrap();
    assert_eq!(results.iter().map(|r| r.stage).collect::<Vec<_>>(), vec![1, 2, 3]);
    assert!(results[2].windows.iter().any(|w| !w.finetune.is_empty()), "stage 3 must have fine-tuned the infiller in a window with occlusion");

    // scores against the ground truth
    let model = BodyModel::load(repo().join("fixtures/anny/anny_smplx55_tpose.npz"), &LoadOptions { flat_hand_mean: true, ..Default::default() }).unwrap();
    let gt_path = problem.rec.ground_truth().unwrap();
    let (gj, _, frames, _) = pose_file(&model, &gt_path);
    let vis = problem.visibility(0, frames);
    let occluded: Vec<bool> = (0..frames).map(|t| vis[t * 67..(t + 1) * 67].iter().any(|v| !v)).collect();
    let grid = problem.rec.scene_sdf().unwrap();
    let score = |path: &Path| -> Scores {
        let (pj, pv, n, nv) = pose_file(&model, path);
        assert_eq!(n, frames);
        let p = m::Track::new("fit", &pj, &[n, 22, 3], 3).unwrap();
        let g = m::Track::new("gt", &gj, &[n, 22, 3], 3).unwrap();
        let e = m::mpjpe(&p, &g).unwrap();
        let occ: Vec<f64> = e.per_frame_m.iter().zip(&occluded).filter(|(_, o)| **o).map(|(x, _)| *x).collect();
        let sp = m::Sequences::new("fit", p.data(), &p.shape()).unwrap();
        let sg = m::Sequences::new("gt", g.data(), &g.shape()).unwrap();
        let sdf: Vec<f64> = pv.chunks_exact(3).map(|c| grid.sample([c[0], c[1], c[2]])).collect();
        Scores {
            mpjpe_occluded: occ.iter().sum::<f64>() / occ.len() as f64,
            accel_error: m::acceleration_error(&p, &g, 30.0).unwrap().mean,
            pskl: m::pskl(&sp, &sg, &m::PsklConfig { fps: 30.0, ..Default::default() }).unwrap().pskl_ab,
            non_collision: m::non_collision("fit", &sdf, n, nv).unwrap().score,
        }
    };
    let s: Vec<Scores> = results.iter().map(|r| score(&r.dir.join("motion.npz"))).collect();
    let table: Vec<String> = s.iter().enumerate().map(|(i, x)| format!("S{}: occl {:.4} m, accel {:.3}, pskl {:.4}, noncoll {:.4}", i + 1, x.mpjpe_occluded, x.accel_error, x.pskl, x.non_collision)).collect();
    let table = table.join("; ");
    assert!(s[1].accel_error < s[0].accel_error, "stage 2 must lower the acceleration error: {table}");
    assert!(s[1].pskl < s[0].pskl, "stage 2 must lower PSKL to the ground truth: {table}");
    assert!(s[2].mpjpe_occluded < s[1].mpjpe_occluded, "stage 3 must lower the joint error on occluded frames: {table}");
    for (k, x) in s.iter().enumerate().skip(1) {
        assert!(x.non_collision >= s[0].non_collision - 1e-9, "stage {} non-collision worse than stage 1: {table}", k + 1);
    }
    eprintln!("{table}");

    // resume: everything is reused; a changed configuration is refused for the windows
    let again = pipeline::run(&problem, &cfg, &PipelineOptions { resume: true, ..opts.clone() }, &mut |_| {}).unwrap();
    assert!(again.iter().all(|r| r.reused));
    let a = Vec::<f64>::try_from(&again[2].params.transl.reshape([-1]).to_kind(Kind::Double)).unwrap();
    let b = Vec::<f64>::try_from(&results[2].params.transl.reshape([-1]).to_kind(Kind::Double)).unwrap();
    assert_eq!(a, b);
    // an interrupted stage 3: drop its result and the last window; resume recomputes only that
    std::fs::remove_file(out.join("stage3/params.npz")).unwrap();
    std::fs::remove_file(out.join("stage3/signature.json")).unwrap();
    let last = results[2].windows.len() - 1;
    std::fs::remove_file(out.join(format!("stage3/windows/w{last:04}.json"))).unwrap();
    let resumed = pipeline::run(&problem, &cfg, &PipelineOptions { stages: vec![3], resume: true, ..opts.clone() }, &mut |_| {}).unwrap();
    let w = &resumed[0].windows;
    assert!(w[..last].iter().all(|x| x.resumed) && !w[last].resumed);
    let c = Vec::<f64>::try_from(&resumed[0].params.transl.reshape([-1]).to_kind(Kind::Double)).unwrap();
    let diff = a.iter().zip(&c).map(|(x, y)| (x - y).abs()).fold(0.0, f64::max);
    assert!(diff < 1e-5, "resumed stage 3 differs by {diff} m");
}

#[test]
fn bad_inputs_name_the_file() {
    let dir = tempfile::tempdir().unwrap();
    // not a recording
    let e = Problem::load(&dir.path().join("recordings/Nope_00001_01"), &assets(), Device::Cpu).unwrap_err();
    assert!(e.to_string().contains("Nope_00001_01"), "{e}");
    // a recording with a body-assets folder that lacks the marker sets
    let mut so = SynthOptions::new(
        repo().join("fixtures/motion/cmu_131_02_walk.npz"),
        repo().join("fixtures/anny/anny_smplx55_tpose.npz"),
        SceneSource::Named("floor".into()),
        dir.path().join("data"),
    );
    so.max_frames = Some(12);
    so.sdf_dim = 16;
    let synth = synthesize(&so).unwrap();
    let rec = synth.layout.recording_dir();
    let mut a = assets();
    a.body_assets = dir.path().to_path_buf();
    let e = Problem::load(&rec, &a, Device::Cpu).unwrap_err();
    assert!(e.to_string().contains("SSM2_withhand.json"), "{e}");
    // a stage whose start is missing; infilling weights without their statistics
    let mut a = assets();
    a.infill_weights = None;
    a.infill_stats = None;
    let problem = Problem::load(&rec, &a, Device::Cpu).unwrap();
    let cfg = Preset::Demo.config().unwrap();
    let opts = PipelineOptions { out: dir.path().join("fit"), stages: vec![2], resume: false };
    let e = pipeline::run(&problem, &cfg, &opts, &mut |_| {}).unwrap_err();
    assert!(matches!(e, FitError::Input { .. }) && e.to_string().contains("stage1"), "{e}");
    let mut a = assets();
    a.infill_stats = None;
    let e = Problem::load(&rec, &a, Device::Cpu).unwrap_err();
    assert!(e.to_string().contains("infill_prior.safetensors") && e.to_string().contains("statistics"), "{e}");
}
