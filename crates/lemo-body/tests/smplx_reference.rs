//! The Rust body model against the real `smplx` package (reference script
//! `tests/reference/smplx_ref.py`, run with the set-up venv's Python): vertices, joints and
//! gradients with respect to every parameter, on random SMPL-X-format models (v1.0 and v1.1
//! layouts) and on the shipped Anny body.
#![allow(clippy::unwrap_used)]

use std::path::{Path, PathBuf};

use lemo_body::{BodyModel, BodyParams, LoadOptions};
use lemo_io::{Dim, Npz};
use tch::{Kind, Tensor};

fn tensor(npz: &Npz, key: &str, kind: Kind) -> Tensor {
    let a = npz.get(key).unwrap();
    let shape: Vec<i64> = a.shape.iter().map(|&d| d as i64).collect();
    Tensor::from_slice(&a.to_f64().unwrap())
        .reshape(shape)
        .to_kind(kind)
}

fn rel_err(a: &Tensor, b: &Tensor) -> f64 {
    let scale = b.abs().max().double_value(&[]).max(1e-12);
    (a - b).abs().max().double_value(&[]) / scale
}

fn abs_err(a: &Tensor, b: &Tensor) -> f64 {
    (a - b).abs().max().double_value(&[])
}

const PARAMS: [&str; 10] = [
    "betas",
    "expression",
    "global_orient",
    "body_pose",
    "jaw_pose",
    "leye_pose",
    "reye_pose",
    "left_hand_pose",
    "right_hand_pose",
    "transl",
];

fn run_reference(dir: &Path) {
    let script = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/reference/smplx_ref.py");
    let anny = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../../fixtures/anny/anny_smplx55_tpose.npz");
    lemo_testkit::run_script(
        &script,
        &[dir.as_os_str(), "--anny".as_ref(), anny.as_os_str()],
    )
    .expect("reference script");
}

#[test]
fn python_forward_and_gradients_match_smplx() {
    tch::set_num_threads(2);
    let dir = tempfile::tempdir().unwrap();
    run_reference(dir.path());
    let index: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.path().join("index.json")).unwrap())
            .unwrap();
    let cases = index.as_array().unwrap();
    assert!(cases.len() >= 10, "expected the random and the Anny cases");
    let mut checked_anny = false;
    for case in cases {
        let model_path = PathBuf::from(case["model"].as_str().unwrap());
        let data = Npz::open(case["case"].as_str().unwrap()).unwrap();
        let cfg: serde_json::Value = serde_json::from_str(&data.string("config").unwrap()).unwrap();
        let f64_mode = cfg["dtype"] == "f64";
        let kind = if f64_mode { Kind::Double } else { Kind::Float };
        let opts = LoadOptions {
            kind,
            num_betas: cfg["num_betas"].as_u64().map(|n| n as usize),
            num_expression: Some(cfg["num_expression"].as_u64().unwrap() as usize),
            hand_pca: cfg["pca"].as_u64().map(|n| n as usize),
            flat_hand_mean: cfg["flat_hand_mean"].as_bool().unwrap(),
            ..LoadOptions::default()
        };
        let model = BodyModel::load(&model_path, &opts).unwrap();
        checked_anny |= model_path.ends_with("anny_smplx55_tpose.npz")
            || model_path.ends_with("anny_f32exact.npz");
        let inputs: Vec<Tensor> = PARAMS
            .iter()
            .map(|k| tensor(&data, &format!("param_{k}"), kind).set_requires_grad(true))
            .collect();
        let p = |i: usize| Some(inputs[i].shallow_clone());
        let params = BodyParams {
            betas: p(0),
            expression: p(1),
            global_orient: p(2),
            body_pose: p(3),
            jaw_pose: p(4),
            leye_pose: p(5),
            reye_pose: p(6),
            left_hand_pose: p(7),
            right_hand_pose: p(8),
            transl: p(9),
        };
        let out = model.forward(&params).unwrap();
        let want_v = tensor(&data, "vertices", kind);
        let want_j = tensor(&data, "joints", kind);
        assert_eq!(
            out.vertices.size(),
            want_v.size(),
            "vertices shape, case {cfg}"
        );
        assert_eq!(out.joints.size(), want_j.size(), "joints shape, case {cfg}");
        let tol = if f64_mode { 1e-9 } else { 1e-5 };
        let (ev, ej) = (
            abs_err(&out.vertices, &want_v),
            abs_err(&out.joints, &want_j),
        );
        assert!(
            ev < tol && ej < tol,
            "case {cfg}: vertex error {ev:e}, joint error {ej:e} (tolerance {tol:e})"
        );
        let loss = (&out.vertices * tensor(&data, "w_vertices", kind)).sum(kind)
            + (&out.joints * tensor(&data, "w_joints", kind)).sum(kind);
        loss.backward();
        for (k, input) in PARAMS.iter().zip(&inputs) {
            let g = input.grad();
            let want = tensor(&data, &format!("grad_{k}"), kind);
            let e = rel_err(&g, &want);
            assert!(e < 1e-4, "case {cfg}: gradient of {k} relative error {e:e}");
        }
    }
    assert!(checked_anny);
    // the random v1.1 file keeps its key count; object arrays (joint2num) were skipped, not fatal
    let m = Npz::open(dir.path().join("model_v10.npz")).unwrap();
    assert_eq!(m.skipped, vec!["joint2num".to_string()]);
    assert!(
        m.f64("shapedirs", &[Dim::Any, Dim::Is(3), Dim::Is(20)])
            .is_ok()
    );
}
