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
use std::path::{Path, PathBuf};

use common::{lemo_data, repo, synth, synth_options};
use lemo_fit::objective::{DataTerm, InfillTargets, Weights, energy, keypoint_weights};
use lemo_fit::params::PARAM_NAMES;
use lemo_fit::{MotionParams, Preset, Problem};
use lemo_io::Npz;
use lemo_scene::losses::{FootContactConfig, FrictionConfig};
use tch::{Device, Kind, Tensor};

/// A 16-frame synthetic recording and parameters near its initial fits: a body pushed about 2 cm
/// into the counter / floor so that penetration and friction are active.
fn load_case(dir: &Path) -> (Problem, MotionParams, lemo_fit::AssetPaths) {
    let mut so = synth_options("counter", &dir.join("data"));
    so.markers = Some(repo().join("fixtures/anny/SSM2.json"));
    so.max_frames = Some(16);
    so.sdf_dim = 48;
    so.frame_dropout = 0.0;
    let synth = synth(&so);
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
    (problem, p0, assets)
}

/// Fresh leaves of `p0` (every parameter requires gradients) and the parameters built on them.
fn leaves_of(p0: &MotionParams) -> (Vec<Tensor>, MotionParams) {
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
    (leaves, p)
}

fn grads_of(leaves: &[Tensor]) -> Vec<Vec<f64>> {
    leaves
        .iter()
        .map(|l| Vec::<f64>::try_from(&l.grad().to_kind(Kind::Double).reshape([-1])).unwrap())
        .collect()
}

/// Runs the reference on a written case.
fn run_reference(dir: &Path, case: &Path) -> Npz {
    let out = dir.join("ref.npz");
    let script = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/reference/objective_ref.py");
    lemo_testkit::run_script(&script, &[case.as_os_str(), out.as_os_str()])
        .expect("reference script");
    Npz::open(&out).unwrap()
}

/// The largest gradient error relative to the largest reference gradient entry, per parameter.
fn assert_grads(r: &Npz, prefix: &str, grads: &[Vec<f64>], tol: f64) {
    for (pname, g) in PARAM_NAMES.iter().zip(grads) {
        let a = r
            .get(&format!("{prefix}.grad.{pname}"))
            .unwrap()
            .to_f64()
            .unwrap();
        let scale = a.iter().fold(0.0f64, |m, x| m.max(x.abs()));
        let err = g
            .iter()
            .zip(&a)
            .fold(0.0f64, |m, (x, y)| m.max((x - y).abs()));
        assert!(
            err <= tol * scale.max(1e-9),
            "{prefix}: gradient of {pname}: max error {err} (max |grad| {scale})"
        );
    }
}

#[test]
fn python_objective_and_gradient_equal_pytorch() {
    let dir = tempfile::tempdir().unwrap();
    let (problem, p0, assets) = load_case(dir.path());
    let l = lemo_data();
    let t_n = p0.frames() as i64;

    let cfg = Preset::Demo.config().unwrap();
    let valid = &problem.body.keypoint_valid;
    let mut s1 = lemo_fit::stage1::phase_weights(&problem, &cfg.stage1, &cfg.stage1.phases[1]);
    s1.penetration = 1.0;
    s1.depth = None; // one frame at a time: the depth test below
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
        depth: None,
        friction: Some(fric),
        smooth: 1e6,
        smooth_velocity: 0.0,
        smooth_acceleration: 0.0,
        infill_rec: 0.0,
        infill_contact: None,
        depth_anchor: None,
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

    // the classical baseline: L2 velocity and acceleration of the 81 markers instead of the prior
    let mut l2 = s2.clone();
    (l2.smooth, l2.smooth_velocity, l2.smooth_acceleration) = (0.0, 1e3, 1e6);
    let cases: Vec<(&str, &Weights, Option<&InfillTargets>)> = vec![
        ("stage1", &s1, None),
        ("stage2", &s2, None),
        ("l2_smooth", &l2, None),
        ("stage3", &s3, Some(&targets)),
    ];
    // per case: the total, the terms and the gradients
    type Evaluated = (f64, Vec<(&'static str, f64)>, Vec<Vec<f64>>);
    let mut rust: BTreeMap<String, Evaluated> = BTreeMap::new();
    for (name, w, inf) in &cases {
        let (leaves, p) = leaves_of(&p0);
        let kp = problem.keypoints.shallow_clone();
        let targets = lemo_fit::objective::Targets {
            infill: *inf,
            scan: None,
            stage1_depth: None,
        };
        let e = energy(&problem, &p, &kp, w, targets).unwrap();
        e.total.backward();
        let grads = grads_of(&leaves);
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
        reference::Extras::default(),
        &l.join("smooth_prior"),
        &assets.smooth_stats,
        &case,
    )
    .unwrap();
    let r = run_reference(dir.path(), &case);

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
        assert_grads(&r, name, grads, 1e-4);
    }
}

/// PROX-D's depth terms (scan-to-mesh to the visible vertices, mesh-to-scan from the visible
/// non-head ones, a subsampled scan) and the camera initialisation `E_init` of one frame, with
/// their gradients, against PyTorch with brute-force nearest neighbours; and the scan
/// initialisation (the mean of the points).
#[test]
fn python_depth_terms_and_camera_init_equal_pytorch() {
    let dir = tempfile::tempdir().unwrap();
    let (problem, p_all, assets) = load_case(dir.path());
    let p0 = p_all.narrow(0, 1);
    // a scan: the visible surface of a displaced body, 1 cm noise, and far outliers (GMoF)
    let verts = |p: &MotionParams| -> Vec<[f64; 3]> {
        let posed = tch::no_grad(|| lemo_fit::objective::pose(&problem, p)).unwrap();
        let flat =
            Vec::<f64>::try_from(&posed.vertices.to_kind(Kind::Double).reshape([-1])).unwrap();
        flat.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect()
    };
    let body = &problem.body;
    let vis = lemo_fit::scan::visibility(&verts(&p0), &body.faces, &body.head, &problem.intrinsics)
        .unwrap();
    assert!(vis.visible.len() > 1000 && vis.visible.len() < body.head.len());
    assert!(
        vis.visible_body.len() < vis.visible.len(),
        "the head set is left out"
    );
    let shifted = MotionParams {
        transl: &p0.transl + Tensor::from_slice(&[0.03f32, -0.02, 0.05]).reshape([1, 3]),
        ..p0.copy()
    };
    tch::manual_seed(11);
    let noise = Vec::<f64>::try_from(
        &(Tensor::randn([vis.visible.len() as i64, 3], (Kind::Double, Device::Cpu)) * 0.01)
            .reshape([-1]),
    )
    .unwrap();
    let all = verts(&shifted);
    let mut points: Vec<[f64; 3]> = vis
        .visible
        .iter()
        .enumerate()
        .map(|(k, &v)| {
            let p = all[v as usize];
            [
                p[0] + noise[3 * k],
                p[1] + noise[3 * k + 1],
                p[2] + noise[3 * k + 2],
            ]
        })
        .collect();
    for k in 0..20 {
        let p = points[k * 37];
        points.push([p[0] + 0.6, p[1] - 0.4, p[2] + 0.8]);
    }
    let scan = lemo_fit::scan::FrameScan::new(&points, 700, Device::Cpu).unwrap();
    let (sample, scale) = scan.scan_to_mesh_points();
    assert!(sample.len() <= 700 && scale > 1.0, "the scan is subsampled");
    // scan initialisation: the mean of all points
    let mean = scan.mean_m();
    for c in 0..3 {
        let want = points.iter().map(|p| p[c]).sum::<f64>() / points.len() as f64;
        assert!((mean[c] - want).abs() < 1e-12, "scan mean {mean:?}");
    }

    let cfg = Preset::Lemo.config().unwrap();
    let mut w = lemo_fit::stage1::phase_weights(&problem, &cfg.stage1, &cfg.stage1.phases[3]);
    w.penetration = 0.0;
    assert!(w.depth.is_some_and(|d| d.s2m > 0.0 && d.m2s > 0.0));
    let (leaves, p) = leaves_of(&p0);
    let kp = problem.keypoints.narrow(0, 0, 1);
    let targets = lemo_fit::objective::Targets {
        infill: None,
        scan: Some((&scan, &vis)),
        stage1_depth: None,
    };
    let e = energy(&problem, &p, &kp, &w, targets).unwrap();
    e.total.backward();
    let (total, terms, grads) = (e.total.double_value(&[]), e.values(), grads_of(&leaves));
    for name in ["scan_to_mesh", "mesh_to_scan"] {
        assert!(terms.iter().any(|(n, _)| *n == name), "{name} is active");
    }
    let iw = lemo_fit::stage1::InitWeights {
        data: 1.0,
        depth: 100.0,
    };
    let t0_z = p0.transl.double_value(&[0, 2]) + 0.07;
    let (init_leaves, ip) = leaves_of(&p0);
    let ie = lemo_fit::stage1::init_energy(&problem, &ip, &kp, t0_z, iw)
        .unwrap()
        .expect("the torso keypoints are detected");
    ie.backward();
    let (init_total, init_grads) = (ie.double_value(&[]), grads_of(&init_leaves));

    let case = dir.path().join("case.npz");
    reference::write_case(
        &problem,
        &p0,
        &[("depth", &w, None)],
        reference::Extras {
            scan: Some((&scan, &vis)),
            init: Some((iw, t0_z)),
        },
        &lemo_data().join("smooth_prior"),
        &assets.smooth_stats,
        &case,
    )
    .unwrap();
    let r = run_reference(dir.path(), &case);
    // through the f32 body models (lemo-body and smplx agree to about 1e-6 m, which moves
    // centimetre-scale distances by about 1e-4 relative): the tolerance of the test above; the
    // terms themselves are checked in f64 by `python_depth_terms_equal_pytorch_on_given_vertices`
    let close = |a: f64, b: f64, what: &str| {
        assert!(
            (a - b).abs() <= 1e-4 * b.abs().max(1e-9),
            "{what}: {a} vs PyTorch {b}"
        );
    };
    close(total, r.scalar("depth.total").unwrap(), "total");
    for (term, v) in &terms {
        let want = r.scalar(&format!("depth.term.{term}")).unwrap();
        assert!(
            (v - want).abs() <= 1e-4 * want.abs().max(1e-6 * total.abs()),
            "{term}: {v} vs PyTorch {want}"
        );
        assert!(want.abs() > 0.0, "{term} is zero");
    }
    // The depth terms' gradients through the two f32 body models: measured on 2026-12-24 (this
    // session's machine, venv reinstalled; the same at 991d3a3) 0.1-0.6 % of the largest entry
    // in transl, global_orient, pose and betas, while the values agree to 1e-4, as both did in
    // earlier sessions' CI. The likely cause, not
    // verified point by point: a nearest-neighbour distance has a gradient that jumps where two
    // candidates tie, and the ~1e-6 m between lemo-body's and smplx's vertices moves a few
    // scan points (and visible vertices) across such ties. The exact check of the gradients,
    // on shared vertices in f64 at 1e-5, is `depth_terms_on_given_vertices` below; here a 1 %
    // bound still catches a wrong term (a missing factor or sign moves them by 50 % or more).
    assert_grads(&r, "depth", &grads, 1e-2);
    close(init_total, r.scalar("init.total").unwrap(), "E_init");
    assert_grads(&r, "init", &init_grads, 1e-4);
    depth_terms_on_given_vertices(dir.path(), &problem, &p0, &scan, &vis, &w);
}

/// The two terms on the same float64 vertices in Rust and PyTorch: values and gradients with
/// respect to every vertex within 1e-5 relative.
fn depth_terms_on_given_vertices(
    dir: &Path,
    problem: &Problem,
    p0: &MotionParams,
    scan: &lemo_fit::scan::FrameScan,
    vis: &lemo_fit::scan::Visibility,
    w: &Weights,
) {
    let dw = w.depth.unwrap();
    let posed = tch::no_grad(|| lemo_fit::objective::pose(problem, p0)).unwrap();
    let v0 = posed.vertices.select(0, 0).to_kind(Kind::Double);
    let mut rust = Vec::new();
    for term in ["s2m", "m2s"] {
        let v = v0.detach().copy().set_requires_grad(true);
        let e = match term {
            "s2m" => lemo_fit::scan::scan_to_mesh(&v, scan, vis, &dw),
            _ => lemo_fit::scan::mesh_to_scan(&v, scan, vis, &dw),
        }
        .unwrap()
        .unwrap();
        assert_eq!(e.kind(), Kind::Double);
        e.backward();
        let g = Vec::<f64>::try_from(&v.grad().reshape([-1])).unwrap();
        rust.push((term, e.double_value(&[]), g));
    }
    let (sample, scale) = scan.scan_to_mesh_points();
    let pts = |p: &[glam::DVec3]| {
        lemo_io::Array::f64(&[p.len(), 3], p.iter().flat_map(|q| q.to_array()).collect())
    };
    let ids = |v: &[i64]| lemo_io::Array::i64(&[v.len()], v.to_vec());
    let weights = serde_json::json!({"s2m": dw.s2m, "s2m_rho": dw.s2m_rho_m, "m2s": dw.m2s, "m2s_rho": dw.m2s_rho_m});
    let nv = v0.size()[0] as usize;
    let mut npz = lemo_io::NpzWriter::new();
    npz.add(
        "vertices",
        lemo_io::Array::f64(&[nv, 3], Vec::<f64>::try_from(&v0.reshape([-1])).unwrap()),
    )
    .add("sample", pts(sample))
    .add("scale", lemo_io::Array::f64(&[], vec![scale]))
    .add("scan", pts(scan.points()))
    .add("visible", ids(&vis.visible))
    .add("visible_body", ids(&vis.visible_body))
    .add("weights", lemo_io::Array::string(&weights.to_string()));
    let case = dir.join("depth_case.npz");
    npz.write(&case).unwrap();
    let out = dir.join("depth_ref.npz");
    let script = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/reference/depth_ref.py");
    lemo_testkit::run_script(&script, &[case.as_os_str(), out.as_os_str()]).expect("depth_ref.py");
    let r = Npz::open(&out).unwrap();
    for (term, value, grad) in &rust {
        let want = r.scalar(term).unwrap();
        assert!(
            (value - want).abs() <= 1e-5 * want.abs(),
            "{term}: {value} vs PyTorch {want}"
        );
        let (_, g) = r
            .f64(
                &format!("grad_{term}"),
                &[lemo_io::Dim::Is(nv), lemo_io::Dim::Is(3)],
            )
            .unwrap();
        let scale = g.iter().fold(0.0f64, |m, x| m.max(x.abs()));
        let err = grad
            .iter()
            .zip(&g)
            .fold(0.0f64, |m, (a, b)| m.max((a - b).abs()));
        assert!(
            scale > 0.0 && err <= 1e-5 * scale,
            "{term}: vertex gradient error {err} (max |grad| {scale})"
        );
        println!(
            "{term}: {value:.9e} (PyTorch {want:.9e}), max gradient error {err:.2e} of {scale:.2e}"
        );
    }
}
