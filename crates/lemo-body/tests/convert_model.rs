//! `xtask/py/convert_model.py` turns an official-layout .pkl (chumpy arrays, a scipy sparse
//! J_regressor) into an .npz that loads and evaluates exactly like the original arrays.
#![allow(clippy::unwrap_used)]

use std::path::PathBuf;

use lemo_body::{BodyModel, BodyParams, LoadOptions};
use tch::{Kind, Tensor};

#[test]
fn python_pkl_converts_to_an_equivalent_npz() {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let dir = tempfile::tempdir().unwrap();
    let src = root.join("../../fixtures/anny/anny_smplx55_tpose.npz");
    let pkl = dir.path().join("model.pkl");
    let npz = dir.path().join("model.npz");
    lemo_testkit::run_script(
        &root.join("tests/reference/make_pkl.py"),
        &[src.as_os_str(), pkl.as_os_str()],
    )
    .unwrap();
    // loading the .pkl directly points to the converter
    let e = BodyModel::load(&pkl, &LoadOptions::default())
        .unwrap_err()
        .to_string();
    assert!(e.contains("cargo xtask convert-model"), "{e}");
    let out = lemo_testkit::run_script(
        &root.join("../../xtask/py/convert_model.py"),
        &[pkl.as_os_str(), npz.as_os_str()],
    )
    .unwrap();
    assert!(
        out.contains("dropped non-array entries: joint2num"),
        "{out}"
    );
    let opts = LoadOptions {
        kind: Kind::Double,
        ..LoadOptions::default()
    };
    let a = BodyModel::load(&src, &opts).unwrap();
    let b = BodyModel::load(&npz, &opts).unwrap();
    tch::manual_seed(3);
    let params = || BodyParams {
        betas: Some(Tensor::randn([2, 10], (Kind::Double, tch::Device::Cpu))),
        body_pose: Some(Tensor::randn([2, 63], (Kind::Double, tch::Device::Cpu)) * 0.3),
        ..BodyParams::default()
    };
    let p = params();
    let pb = BodyParams {
        betas: p.betas.as_ref().map(Tensor::copy),
        body_pose: p.body_pose.as_ref().map(Tensor::copy),
        ..BodyParams::default()
    };
    let (oa, ob) = (a.forward(&p).unwrap(), b.forward(&pb).unwrap());
    let err = (oa.vertices - ob.vertices).abs().max().double_value(&[]);
    assert!(err < 1e-12, "{err}");
}

#[test]
fn python_converter_rejects_a_pickle_without_model_arrays() {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let dir = tempfile::tempdir().unwrap();
    let bad = dir.path().join("bad.pkl");
    std::fs::write(&bad, b"garbage").unwrap();
    let e = lemo_testkit::run_script(
        &root.join("../../xtask/py/convert_model.py"),
        &[bad.as_os_str(), dir.path().join("o.npz").as_os_str()],
    )
    .unwrap_err();
    assert!(
        e.contains("bad.pkl") && e.contains("cannot read the pickle"),
        "{e}"
    );
    assert!(!dir.path().join("o.npz").exists());
}
