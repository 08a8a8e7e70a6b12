//! `py/convert_weights.py` (the `cargo xtask convert-weights` back end) on LEMO-style legacy pickles
//! and on a VPoser-style checkpoint; the converted files load into the Rust networks.
#![allow(clippy::unwrap_used)]

use std::path::{Path, PathBuf};
use std::process::Command;

use lemo_prior::checkpoint::{NamedTensors, load_var_store};
use lemo_prior::nets::{SmoothPrior, VPoserV1};
use tch::Device;
use tch::nn::VarStore;

fn python() -> PathBuf {
    lemo_testkit::python().expect("the set-up venv's python (torch + numpy)")
}

fn convert(src: &Path, dst: &Path) {
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("py/convert_weights.py");
    let st = Command::new(python())
        .arg(script)
        .arg(src)
        .arg(dst)
        .status()
        .expect("python");
    assert!(
        st.success(),
        "convert_weights.py failed on {}",
        src.display()
    );
}

/// Converts LEMO-style legacy pickles of `names` in `dir` and checks them against `expected`
/// (name → the file whose tensors they must equal bit for bit); the result loads into the network.
fn check_legacy_conversion(dir: &Path, expected: &[(&str, PathBuf)]) {
    let tmp = tempfile::tempdir().expect("tempdir");
    let mut converted = Vec::new();
    for (name, want) in expected {
        let out = tmp.path().join(format!("{name}.safetensors"));
        convert(&dir.join(format!("{name}.pkl")), &out);
        let a = NamedTensors::read(&out).expect("converted");
        let b = NamedTensors::read(want).expect("expected tensors");
        assert_eq!(
            a.tensors.keys().collect::<Vec<_>>(),
            b.tensors.keys().collect::<Vec<_>>()
        );
        for (k, t) in &a.tensors {
            assert!(
                t.equal(&b.tensors[k]),
                "{name}: {k} differs from {}",
                want.display()
            );
        }
        converted.push(out);
    }
    let mut vs = VarStore::new(Device::Cpu);
    let _prior = SmoothPrior::new(&vs.root(), 64).expect("net");
    load_var_store(&mut vs, &converted, "smoothness prior").expect("load converted weights");
}

#[test]
fn python_converts_legacy_pickles_bit_exactly() {
    // legacy pickles written by torch from the vendored LEMO weights (fixtures/lemo)
    let vendored = lemo_testkit::lemo_fixtures().join("smooth_prior");
    let dir = tempfile::tempdir().expect("tempdir");
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/reference/nets_ref.py");
    let mut expected = Vec::new();
    for name in ["Enc_last_model", "Dec_last_model"] {
        let st = vendored.join(format!("{name}.safetensors"));
        let pkl = dir.path().join(format!("{name}.pkl"));
        lemo_testkit::run_py_paths(&script, &[Path::new("legacy-pickle"), &st, &pkl]);
        expected.push((name, st));
    }
    check_legacy_conversion(dir.path(), &expected);
    // and LEMO's released pickles themselves, when $LEMO_DATA names a copy of LEMO's data
    match lemo_testkit::lemo_data_dir() {
        Some(d) => {
            let w = d.join("weights/smooth_prior");
            let expected: Vec<(&str, PathBuf)> = ["Enc_last_model", "Dec_last_model"]
                .iter()
                .map(|n| (*n, vendored.join(format!("{n}.safetensors"))))
                .collect();
            check_legacy_conversion(&w, &expected);
        }
        None => eprintln!(
            "LEMO_DATA is not set: LEMO's released pickles are not checked (the generated ones are)"
        ),
    }
}

#[test]
fn python_converts_a_vposer_checkpoint() {
    let dir = tempfile::tempdir().expect("tempdir");
    let pt = dir.path().join("vposer.pt");
    let npz = dir.path().join("ref.npz");
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/reference/nets_ref.py");
    let st = Command::new(python())
        .arg(script)
        .arg("vposer-ckpt")
        .arg(&pt)
        .arg(&npz)
        .status()
        .expect("python");
    assert!(st.success());
    let out = dir.path().join("vposer.safetensors");
    convert(&pt, &out);
    let mut vs = VarStore::new(Device::Cpu);
    let vp = VPoserV1::new(&vs.root());
    load_var_store(&mut vs, std::slice::from_ref(&out), "VPoser v1").expect("load");
    let r = NamedTensors::read(&npz).expect("ref");
    let d = tch::no_grad(|| vp.decode(r.get("z").expect("z"))).expect("decode");
    let err = (&d.matrot - r.get("matrot").expect("matrot"))
        .abs()
        .max()
        .double_value(&[]);
    assert!(err < 1e-6, "decode after conversion differs by {err:e}");
    // a truncated file is reported, not a panic
    let bytes = std::fs::read(&out).expect("read");
    let bad = dir.path().join("cut.safetensors");
    std::fs::write(&bad, &bytes[..bytes.len() / 2]).expect("write");
    assert!(NamedTensors::read(&bad).is_err());
}
