//! The objective and its gradient against a PyTorch reference of the same terms with the real
//! `smplx` body model (tests/reference/objective_ref.py), for a Stage 1 phase (robust 2D term,
//! priors, penetration), a Stage 2 window (L1 2D term, priors, penetration, friction, E_smooth)
//! and a Stage 3 window (Stage 2's terms and the infilling terms against given targets).
#![allow(clippy::unwrap_used)]
// Scenario tests and benchmark drivers read top to bottom; their length is not split up.
#![allow(clippy::too_many_lines)]

mod common;
#[path = "common/reference.rs"]
mod reference;

use std::collections::BTreeMap;
use std::path::PathBuf;

use common::{lemo_data, repo, synth, synth_options};
use lemo_fit::objective::{DataTerm, InfillTargets, Weights, energy, keypoint_weights};
use lemo_fit::params::PARAM_NAMES;
use lemo_fit::{MotionParams, Preset, Problem};
use lemo_io::Npz;
use lemo_scene::losses::{FootContactConfig, FrictionConfig};
use tch::{Device, Kind, Tensor};

#[test]
fn python_objective_and_gradient_equal_pytorch() {
    let dir = tempfile::tempdir().unwrap();
    let mut so = synth_options("counter", &dir.path().join("data"));
    so.markers = Some(repo().join("fixtures/anny/SSM2.json"));
    so.max_frames = Some(16);
    so.sdf_dim = 48;
    so.frame_dropout = 0.0;
    let synth = synth(&so);
    let l = lemo_data();
    // axis-angle body poses (the reference has no pose prior), no infilling prior
    let assets = lemo_fit::AssetPaths {
        pose_prior: None,
        infill_weights: None,
        infill_stats: None,
        ..common::assets()
    };
    let problem = Problem::load(&synth.layout.recording_dir(), &assets, Device::Cpu).unwrap();
    let p0 = lemo_fit::stage1::initial_params(&problem).unwrap();
    let t_n = p0.frames() as i64;
    // a body pushed 2 cm into the counter / floor so that penetration and friction are active
    tch::manual_seed(7);
    let p0 = MotionParams {
        transl: &p0.transl + Tensor::randn([t_n, 3], (Kind::Float, Device::Cpu)) * 0.01,
        pose: &p0.pose + Tensor::randn([t_n, 63], (Kind::Float, Device::Cpu)) * 0.05,
        expression: Tensor::randn([t_n, 10], (Kind::Float, Device::Cpu)) * 0.1,
        left_hand_pose: &p0.left_hand_pose
            + Tensor::randn([t_n, 45], (Kind::Float, Device::Cpu)) * 0.1,
        right_hand_pose: &p0.right_hand_pose
            + Tensor::randn([t_n, 45], (Kind::Float, Device::Cpu)) * 0.1,
        jaw_pose: &p0.jaw_pose + Tensor::randn([t_n, 3], (Kind::Float, Device::Cpu)) * 0.05,
        ..p0.copy()
    };

    let cfg = Preset::Demo.config().unwrap();
    let valid = &problem.body.keypoint_valid;
    let mut s1 = lemo_fit::stage1::phase_weights(&problem, &cfg.stage1, &cfg.stage1.phases[1]);
    s1.penetration = 1.0;
    let temporal = |fric: FrictionConfig| Weights {
        data: 1.0,
        data_term: DataTerm::L1Mean,
        keypoint_weights: keypoint_weights(2.0, 2.0, &[1, 9, 12], valid),
        pose: 4.78e-3,
        shape: 0.0,
        hand: 4.78e-3,
        expression: 0.03,
        jaw: [0.03; 3],
        bend: 1.5e-2,
        penetration: 0.3,
        contact: None,
        friction: Some(fric),
        smooth: 1e6,
        infill_rec: 0.0,
        infill_contact: None,
    };
    let s2 = temporal(FrictionConfig {
        contact_threshold_m: 0.05,
        ..FrictionConfig::lemo_s2()
    });
    let mut s3 = temporal(FrictionConfig {
        contact_threshold_m: 0.05,
        ..FrictionConfig::lemo_s3()
    });
    s3.infill_rec = 2.0;
    s3.infill_contact = Some(FootContactConfig {
        weight: 0.1,
        speed_threshold_mps: 0.1,
        fps: 30.0,
    });
    // infilling targets: the current markers moved by noise, a random occlusion, random contacts
    let posed = tch::no_grad(|| lemo_fit::objective::pose(&problem, &p0)).unwrap();
    let m67 = posed
        .vertices_world
        .index_select(1, &problem.body.markers67)
        .narrow(0, 0, t_n - 1);
    let targets = InfillTargets {
        markers: &m67 + Tensor::randn(m67.size(), (Kind::Float, Device::Cpu)) * 0.03,
        occluded: Tensor::rand([t_n - 1, 67], (Kind::Float, Device::Cpu)).lt(0.3),
        contacts: Tensor::rand([t_n - 1, 4], (Kind::Float, Device::Cpu))
            .lt(0.5)
            .to_kind(Kind::Float),
    };

    let cases: Vec<(&str, &Weights, Option<&InfillTargets>)> = vec![
        ("stage1", &s1, None),
        ("stage2", &s2, None),
        ("stage3", &s3, Some(&targets)),
    ];
    // per case: the total, the terms and the gradients
    type Evaluated = (f64, Vec<(&'static str, f64)>, Vec<Vec<f64>>);
    let mut rust: BTreeMap<String, Evaluated> = BTreeMap::new();
    for (name, w, inf) in &cases {
        let leaves: Vec<Tensor> = p0
            .tensors()
            .iter()
            .map(|t| t.detach().copy().set_requires_grad(true))
            .collect();
        let [tr, go, po, lh, rh, ja, le, re, ex, be] =
            <[Tensor; 10]>::try_from(leaves.iter().map(Tensor::shallow_clone).collect::<Vec<_>>())
                .unwrap();
        let p = MotionParams {
            pose_param: p0.pose_param,
            transl: tr,
            global_orient: go,
            pose: po,
            left_hand_pose: lh,
            right_hand_pose: rh,
            jaw_pose: ja,
            leye_pose: le,
            reye_pose: re,
            expression: ex,
            betas: be,
        };
        let kp = problem.keypoints.shallow_clone();
        let e = energy(&problem, &p, &kp, w, *inf).unwrap();
        e.total.backward();
        let grads = leaves
            .iter()
            .map(|l| Vec::<f64>::try_from(&l.grad().to_kind(Kind::Double).reshape([-1])).unwrap())
            .collect();
        rust.insert(
            name.to_string(),
            (e.total.double_value(&[]), e.values(), grads),
        );
    }

    let case = dir.path().join("case.npz");
    reference::write_case(
        &problem,
        &p0,
        &cases,
        &l.join("smooth_prior"),
        &assets.smooth_stats,
        &case,
    )
    .unwrap();
    let out = dir.path().join("ref.npz");
    let script = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/reference/objective_ref.py");
    lemo_testkit::run_script(&script, &[case.as_os_str(), out.as_os_str()])
        .expect("reference script");
    let r = Npz::open(&out).unwrap();

    let rel = |a: f64, b: f64| (a - b).abs() / b.abs().max(1e-12);
    for (name, (total, terms, grads)) in &rust {
        let want = r.scalar(&format!("{name}.total")).unwrap();
        assert!(
            rel(*total, want) < 1e-4,
            "{name}: total {total} vs PyTorch {want}"
        );
        for (term, v) in terms {
            let key = format!("{name}.term.{term}");
            let want = r.scalar(&key).unwrap_or_else(|e| panic!("{key}: {e}"));
            assert!(
                (v - want).abs() <= 1e-4 * want.abs().max(1e-6 * total.abs()),
                "{key}: {v} vs PyTorch {want}"
            );
            // every term must be active, or the comparison proves nothing
            assert!(
                want.abs() > 0.0,
                "{key} is zero: the case does not exercise it"
            );
        }
        for (pname, g) in PARAM_NAMES.iter().zip(grads) {
            let a = r
                .get(&format!("{name}.grad.{pname}"))
                .unwrap()
                .to_f64()
                .unwrap();
            let scale = a.iter().fold(0.0f64, |m, x| m.max(x.abs()));
            let err = g
                .iter()
                .zip(&a)
                .fold(0.0f64, |m, (x, y)| m.max((x - y).abs()));
            assert!(
                err <= 1e-4 * scale.max(1e-9),
                "{name}: gradient of {pname}: max error {err} (max |grad| {scale})"
            );
        }
    }
}
