//! The whole pipeline on a short synthetic recording (a shipped CMU walk on the Anny body behind a
//! counter that hides the legs part of the time): each stage must do its job.
#![allow(clippy::unwrap_used)]
// Scenario tests and benchmark drivers read top to bottom; their length is not split up.
#![allow(clippy::too_many_lines)]

mod common;

use std::path::Path;

use common::{assets, pose, repo, synth, synth_options};
use lemo_body::{BodyModel, LoadOptions};
use lemo_fit::config::{OptimizerConfig, WindowConfig};
use lemo_fit::pipeline::{self, PipelineOptions};
use lemo_fit::{FitConfig, FitError, Preset, Problem, Stage};
use lemo_metrics as m;
use tch::{Device, Kind};

struct Scores {
    mpjpe_occluded: f64,
    accel_error: f64,
    pskl: f64,
    non_collision: f64,
}

#[test]
fn each_stage_does_its_job() {
    let dir = tempfile::tempdir().unwrap();
    let mut so = synth_options("counter", &dir.path().join("data"));
    so.markers = Some(repo().join("fixtures/anny/SSM2.json"));
    so.max_frames = Some(45);
    so.keypoint_noise_px = 4.0;
    so.sdf_dim = 64;
    let synth = synth(&so);
    assert!(
        synth.frames_with_occluded_markers > 0.2,
        "the scene must occlude: {}",
        synth.frames_with_occluded_markers
    );
    let rec_dir = synth.layout.recording_dir();

    let mut cfg = Preset::Demo.config().unwrap();
    let win = WindowConfig {
        frames: 30,
        stride: 21,
        frozen: 5,
    };
    cfg.stage2.window = win.clone();
    cfg.stage3.window = win;
    cfg.stage2.optimizer = OptimizerConfig::Adam {
        lr: 0.005,
        iterations: 40,
        lr_steps: vec![],
        cosine: None,
        lr_scale: Default::default(),
        beta2: lemo_fit::config::ADAM_BETA2,
    };
    cfg.stage3.optimizer = OptimizerConfig::Adam {
        lr: 0.005,
        iterations: 40,
        lr_steps: vec![],
        cosine: None,
        lr_scale: Default::default(),
        beta2: lemo_fit::config::ADAM_BETA2,
    };
    cfg.stage3.infill.finetune_steps = 5;
    // Stage 1 with a third of the demo's L-BFGS calls: this test is about the temporal stages
    cfg.stage1.optimizer = OptimizerConfig::Lbfgs {
        lr: 1.0,
        max_iter: 30,
        steps: 10,
        tolerance_grad: 1e-5,
        tolerance_change: 1e-9,
        history_size: 100,
    };

    let problem = Problem::load(&rec_dir, &assets(), Device::Cpu).unwrap();
    let out = dir.path().join("fit");
    let opts = PipelineOptions {
        out: out.clone(),
        stages: Stage::ALL.to_vec(),
        resume: false,
    };
    let results = pipeline::run(&problem, &cfg, &opts, &mut |_| {}).unwrap();
    assert_eq!(
        results.iter().map(|r| r.stage).collect::<Vec<_>>(),
        Stage::ALL.to_vec()
    );
    assert!(
        results[2].windows.iter().any(|w| !w.finetune.is_empty()),
        "stage 3 must have fine-tuned the infiller in a window with occlusion"
    );

    // scores against the ground truth
    let model = BodyModel::load(
        repo().join("fixtures/anny/anny_smplx55_tpose.npz"),
        &LoadOptions {
            flat_hand_mean: true,
            ..Default::default()
        },
    )
    .unwrap();
    let gt_path = problem.rec.ground_truth().unwrap();
    let (gj, _) = pose(&model, &lemo_motion::amass::read_amass(&gt_path).unwrap());
    let frames = problem.frames;
    assert_eq!(gj.len(), frames * 22 * 3);
    let vis = problem.visibility(0, frames);
    let occluded: Vec<bool> = (0..frames)
        .map(|t| vis[t * 67..(t + 1) * 67].iter().any(|v| !v))
        .collect();
    let grid = problem.rec.scene_sdf().unwrap();
    let score = |path: &Path| -> Scores {
        let (pj, pv) = pose(&model, &lemo_motion::amass::read_amass(path).unwrap());
        let (n, nv) = (frames, model.num_vertices());
        assert_eq!(pj.len(), n * 22 * 3);
        let p = m::Track::new("fit", &pj, &[n, 22, 3], 3).unwrap();
        let g = m::Track::new("gt", &gj, &[n, 22, 3], 3).unwrap();
        let e = m::mpjpe(&p, &g).unwrap();
        let occ: Vec<f64> = e
            .per_frame_m
            .iter()
            .zip(&occluded)
            .filter(|(_, o)| **o)
            .map(|(x, _)| *x)
            .collect();
        let sp = m::Sequences::new("fit", p.data(), &p.shape()).unwrap();
        let sg = m::Sequences::new("gt", g.data(), &g.shape()).unwrap();
        let sdf: Vec<f64> = pv
            .chunks_exact(3)
            .map(|c| grid.sample([c[0], c[1], c[2]]))
            .collect();
        Scores {
            mpjpe_occluded: occ.iter().sum::<f64>() / occ.len() as f64,
            accel_error: m::acceleration_error(&p, &g, 30.0).unwrap().mean,
            pskl: m::pskl(
                &sp,
                &sg,
                &m::PsklConfig {
                    fps: 30.0,
                    ..Default::default()
                },
            )
            .unwrap()
            .pskl_ab,
            non_collision: m::non_collision("fit", &sdf, n, nv).unwrap().score,
        }
    };
    let s: Vec<Scores> = results
        .iter()
        .map(|r| score(&r.dir.join("motion.npz")))
        .collect();
    let table: Vec<String> = s
        .iter()
        .enumerate()
        .map(|(i, x)| {
            format!(
                "S{}: occl {:.4} m, accel {:.3}, pskl {:.4}, noncoll {:.4}",
                i + 1,
                x.mpjpe_occluded,
                x.accel_error,
                x.pskl,
                x.non_collision
            )
        })
        .collect();
    let table = table.join("; ");
    assert!(
        s[1].accel_error < s[0].accel_error,
        "stage 2 must lower the acceleration error: {table}"
    );
    assert!(
        s[1].pskl < s[0].pskl,
        "stage 2 must lower PSKL to the ground truth: {table}"
    );
    // Whether the infilling helps is an experiment with its control (the same steps with
    // infilling off), not this test's claim. Measured here (2026-12-15):
    // occluded-frame MPJPE 20.7 / 16.6 / 18.3 mm for Stages 1 / 2 / 3 (on the demo, Stage 3 with
    // infilling off is worse still: the rise is Stage 3's own optimisation, docs/fitting.md).
    // Stage 3 must still not undo the temporal fit's gain over Stage 1.
    assert!(
        s[2].mpjpe_occluded < s[0].mpjpe_occluded,
        "stage 3 must stay below Stage 1's joint error on occluded frames: {table}"
    );
    for (k, x) in s.iter().enumerate().skip(1) {
        assert!(
            x.non_collision >= s[0].non_collision - 1e-9,
            "stage {} non-collision worse than stage 1: {table}",
            k + 1
        );
    }
    eprintln!("{table}");

    // resume: everything is reused; a changed configuration is refused for the windows
    let again = pipeline::run(
        &problem,
        &cfg,
        &PipelineOptions {
            resume: true,
            ..opts.clone()
        },
        &mut |_| {},
    )
    .unwrap();
    assert!(again.iter().all(|r| r.reused));
    let a =
        Vec::<f64>::try_from(&again[2].params.transl.reshape([-1]).to_kind(Kind::Double)).unwrap();
    let b = Vec::<f64>::try_from(&results[2].params.transl.reshape([-1]).to_kind(Kind::Double))
        .unwrap();
    assert_eq!(a, b);
    // an interrupted stage 3: drop its result and the last window; resume recomputes only that
    std::fs::remove_file(out.join("stage3/params.npz")).unwrap();
    std::fs::remove_file(out.join("stage3/signature.json")).unwrap();
    let last = results[2].windows.len() - 1;
    std::fs::remove_file(out.join(format!("stage3/windows/w{last:04}.json"))).unwrap();
    let resumed = pipeline::run(
        &problem,
        &cfg,
        &PipelineOptions {
            stages: vec![Stage::Three],
            resume: true,
            ..opts.clone()
        },
        &mut |_| {},
    )
    .unwrap();
    let w = &resumed[0].windows;
    assert!(w[..last].iter().all(|x| x.resumed) && !w[last].resumed);
    let c = Vec::<f64>::try_from(&resumed[0].params.transl.reshape([-1]).to_kind(Kind::Double))
        .unwrap();
    let diff = a
        .iter()
        .zip(&c)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f64::max);
    assert!(diff < 1e-5, "resumed stage 3 differs by {diff} m");

    stages_run_in_the_given_order(&problem, &cfg, &out, &dir.path().join("swap"));
    depth_anchor_holds_stage1_depth(&problem, &cfg, &results, &dir.path().join("anchor"));
}

/// Mean over frames of |pelvis camera z of `p` − that of `q`| (metres).
fn pelvis_depth_gap(
    problem: &Problem,
    p: &lemo_fit::MotionParams,
    q: &lemo_fit::MotionParams,
) -> f64 {
    let z = |x: &lemo_fit::MotionParams| -> Vec<f64> {
        let posed = tch::no_grad(|| lemo_fit::objective::pose(problem, x)).unwrap();
        Vec::<f64>::try_from(&posed.pelvis_depth().to_kind(Kind::Double)).unwrap()
    };
    let (a, b) = (z(p), z(q));
    a.iter().zip(&b).map(|(x, y)| (x - y).abs()).sum::<f64>() / a.len() as f64
}

/// Stage 2 with the depth anchor (an extension, off in the presets) on the same Stage 1 keeps
/// the pelvis depth closer to Stage 1's than Stage 2 without it; its signature records the
/// anchor's target.
fn depth_anchor_holds_stage1_depth(
    problem: &Problem,
    cfg: &FitConfig,
    results: &[pipeline::StageResult],
    out: &Path,
) {
    let mut anchored = cfg.clone();
    anchored.stage2.depth_anchor = Some(lemo_fit::config::DepthAnchorConfig {
        weight: 3000.0,
        rho_m: 0.05,
    });
    std::fs::create_dir_all(out.join("stage1")).unwrap();
    for f in std::fs::read_dir(results[0].dir.clone()).unwrap().flatten() {
        if f.path().is_file() {
            std::fs::copy(f.path(), out.join("stage1").join(f.file_name())).unwrap();
        }
    }
    let r = pipeline::run(
        problem,
        &anchored,
        &PipelineOptions {
            out: out.to_path_buf(),
            stages: vec![Stage::Two],
            resume: false,
        },
        &mut |_| {},
    )
    .unwrap();
    assert!(
        r[0].windows
            .iter()
            .all(|w| w.terms.iter().any(|t| t == "depth_anchor")),
        "every window must have the depth anchor term"
    );
    let (s1, free, held) = (&results[0].params, &results[1].params, &r[0].params);
    let (gap_free, gap_held) = (
        pelvis_depth_gap(problem, free, s1),
        pelvis_depth_gap(problem, held, s1),
    );
    eprintln!(
        "pelvis depth from Stage 1's: {gap_free:.4} m without the anchor, {gap_held:.4} m with it"
    );
    // measured (2026-12-25): 0.0074 m without, 0.0037 m with the anchor (weight 3000, ρ 5 cm)
    assert!(
        gap_held < 0.7 * gap_free,
        "the anchor must hold the depth: {gap_held} m from Stage 1's with it, {gap_free} m without"
    );
    let sig = std::fs::read_to_string(out.join("stage2/signature.json")).unwrap();
    assert!(sig.contains("stage1_depth"), "{sig}");
}

/// `--stages 1,3,2` (Table S1's swap) runs Stage 3 on Stage 1's result, then Stage 2 on Stage
/// 3's, in that order; Stage 1 is reused from `fitted` (copied in).
fn stages_run_in_the_given_order(problem: &Problem, cfg: &FitConfig, fitted: &Path, swap: &Path) {
    let mut cfg = cfg.clone();
    for o in [&mut cfg.stage2.optimizer, &mut cfg.stage3.optimizer] {
        *o = OptimizerConfig::Adam {
            lr: 0.005,
            iterations: 5,
            lr_steps: vec![],
            cosine: None,
            lr_scale: Default::default(),
            beta2: lemo_fit::config::ADAM_BETA2,
        };
    }
    std::fs::create_dir_all(swap.join("stage1")).unwrap();
    for f in std::fs::read_dir(fitted.join("stage1")).unwrap().flatten() {
        if f.path().is_file() {
            std::fs::copy(f.path(), swap.join("stage1").join(f.file_name())).unwrap();
        }
    }
    let mut order = Vec::new();
    let results = pipeline::run(
        problem,
        &cfg,
        &PipelineOptions {
            out: swap.to_path_buf(),
            stages: vec![Stage::One, Stage::Three, Stage::Two],
            resume: true,
        },
        &mut |p| {
            if let lemo_fit::Progress::StageDone { stage, .. } = p {
                order.push(stage);
            }
        },
    )
    .unwrap();
    assert_eq!(order, vec![Stage::One, Stage::Three, Stage::Two]);
    assert!(results[0].reused && !results[1].reused && !results[2].reused);
    let start = |stage: &str| -> String {
        let sig = std::fs::read_to_string(swap.join(stage).join("signature.json")).unwrap();
        let v: serde_json::Value = serde_json::from_str(&sig).unwrap();
        v["start"].as_str().unwrap().to_string()
    };
    let sum = |i: usize| lemo_fit::output::params_checksum(&results[i].params).unwrap();
    assert_eq!(start("stage3"), sum(0), "stage 3 must start from stage 1");
    assert_eq!(start("stage2"), sum(1), "stage 2 must start from stage 3");
    // both folders are there: running stage 2 did not remove the stage 3 it started from
    assert!(swap.join("stage3/params.npz").exists() && swap.join("stage2/params.npz").exists());
    // Stage 1 can only come first, and a stage only once
    for bad in [
        vec![Stage::Two, Stage::One],
        vec![Stage::One, Stage::Two, Stage::Two],
    ] {
        let e = pipeline::run(
            problem,
            &cfg,
            &PipelineOptions {
                out: swap.to_path_buf(),
                stages: bad,
                resume: true,
            },
            &mut |_| {},
        )
        .map(|_| ())
        .unwrap_err()
        .to_string();
        assert!(e.contains("--stages"), "{e}");
    }
}

#[test]
fn bad_inputs_name_the_file() {
    let dir = tempfile::tempdir().unwrap();
    // not a recording
    let e = Problem::load(
        &dir.path().join("recordings/Nope_00001_01"),
        &assets(),
        Device::Cpu,
    )
    .unwrap_err();
    assert!(e.to_string().contains("Nope_00001_01"), "{e}");
    // a recording with a body-assets folder that lacks the marker sets
    let mut so = synth_options("floor", &dir.path().join("data"));
    so.max_frames = Some(12);
    so.sdf_dim = 16;
    let synth = synth(&so);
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
    let opts = PipelineOptions {
        out: dir.path().join("fit"),
        stages: vec![Stage::Two],
        resume: false,
    };
    let e = pipeline::run(&problem, &cfg, &opts, &mut |_| {}).unwrap_err();
    assert!(
        matches!(e, FitError::Input { .. }) && e.to_string().contains("stage1"),
        "{e}"
    );
    let mut a = assets();
    a.infill_stats = None;
    let e = Problem::load(&rec, &a, Device::Cpu).unwrap_err();
    assert!(
        e.to_string().contains("infill_prior.safetensors") && e.to_string().contains("statistics"),
        "{e}"
    );
}

/// `lemo-fast`'s temporal schedule against LEMO's on a short Stage 2 window, both compressed to
/// the same 60 Adam steps (so the same time: every step costs one evaluation of the same
/// objective), from the same start (Stage 1's initial guess, the mean pose): the warm-up and
/// cosine decay must end lower. LEMO's constant lr 0.005 in its place ties and fails.
#[test]
fn lemo_fast_beats_lemo_adam_in_the_same_steps() {
    let dir = tempfile::tempdir().unwrap();
    let mut so = synth_options("counter", &dir.path().join("data"));
    so.max_frames = Some(30);
    so.sdf_dim = 64;
    let synth = synth(&so);
    let problem = Problem::load(&synth.layout.recording_dir(), &assets(), Device::Cpu).unwrap();
    let start =
        lemo_fit::temporal::with_mean_betas(&lemo_fit::stage1::initial_params(&problem).unwrap());
    let steps = 60;
    let objective_after = |preset: Preset| {
        let cfg = preset.config().unwrap();
        let mut stage = pipeline::temporal_stage(&cfg, Stage::Two);
        let OptimizerConfig::Adam { iterations, .. } = &mut stage.optimizer else {
            panic!("{}: the temporal stages run Adam", preset.name());
        };
        *iterations = steps;
        let weights = stage.objective_weights(&problem);
        let win = lemo_fit::windows::plan_windows(problem.frames, &stage.window).unwrap()[0];
        let obj = lemo_fit::temporal::WindowObjective::new(
            &problem,
            &stage,
            &weights,
            win,
            &start.narrow(win.start, win.len),
        )
        .unwrap();
        let lr_at = |it: usize| stage.optimizer.lr_at(it);
        lemo_fit::optim::adam_with_rollback(
            stage.optimizer.adam().unwrap(),
            &obj.named,
            steps,
            &lr_at,
            &mut |_| Ok(obj.evaluate()?.total.double_value(&[])),
            &mut |_| {},
            &|it| format!("{} step {it}", preset.name()),
        )
        .unwrap();
        tch::no_grad(|| obj.energy())
            .unwrap()
            .total
            .double_value(&[])
    };
    let (lemo, fast) = (
        objective_after(Preset::Lemo),
        objective_after(Preset::LemoFast),
    );
    eprintln!("objective after {steps} steps: lemo {lemo:.5}, lemo-fast {fast:.5}");
    assert!(fast < lemo, "lemo-fast {fast} is not below lemo {lemo}");
}
