//! `py/convert_weights.py` (the `cargo xtask convert-weights` back end) on LEMO's real legacy pickles
//! and on a VPoser-style checkpoint; the converted files load into the Rust networks.

use std::path::{Path, PathBuf};
use std::process::Command;

use lemo_prior::checkpoint::{NamedTensors, load_var_store};
use lemo_prior::nets::{SmoothPrior, VPoserV1};
use tch::nn::VarStore;
use tch::Device;

fn python() -> String {
    std::env::var("LEMO_PYTHON").expect("LEMO_PYTHON must point to the set-up venv's python (torch + numpy)")
}

fn convert(src: &Path, dst: &Path) {
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("py/convert_weights.py");
    let st = Command::new(python()).arg(script).arg(src).arg(dst).status().expect("python");
    assert!(st.success(), "convert_weights.py failed on {}", src.display());
}

#[test]
fn converts_lemo_legacy_pickles_bit_exactly() {
    let wdir = std::env::var("LEMO_DATA").map(PathBuf::from).unwrap_or_else(|_| PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data/lemo")).join("weights/smooth_prior");
    let dir = tempfile::tempdir().expect("tempdir");
    let mut converted = Vec::new();
    for name in ["Enc_last_model", "Dec_last_model"] {
        let out = dir.path().join(format!("{name}.safetensors"));
        convert(&wdir.join(format!("{name}.pkl")), &out);
        let a = NamedTensors::read(&out).expect("converted");
        let b = NamedTensors::read(&wdir.join(format!("{name}.npz"))).expect("npz");
        assert_eq!(a.tensors.keys().collect::<Vec<_>>(), b.tensors.keys().collect::<Vec<_>>());
        for (k, t) in &a.tensors {
            assert!(t.equal(&b.tensors[k]), "{name}: {k} differs from the .npz");
        }
        converted.push(out);
    }
    let mut vs = VarStore::new(Device::Cpu);
    let _prior = SmoothPrior::new(&vs.root(), 64).expect("net");
    load_var_store(&mut vs, &converted, "smoothness prior").expect("load converted weights");
}

#[test]
fn converts_a_vposer_checkpoint() {
    let dir = tempfile::tempdir().expect("tempdir");
    let pt = dir.path().join("vposer.pt");
    let npz = dir.path().join("ref.npz");
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/reference/nets_ref.py");
    let st = Command::new(python()).arg(script).arg("vposer-ckpt").arg(&pt).arg(&npz).status().expect("python");
    assert!(st.success());
    let out = dir.path().join("vposer.safetensors");
    convert(&pt, &out);
    let mut vs = VarStore::new(Device::Cpu);
    let vp = VPoserV1::new(&vs.root());
    load_var_store(&mut vs, std::slice::from_ref(&out), "VPoser v1").expect("load");
    let r = NamedTensors::read(&npz).expect("ref");
    let d = tch::no_grad(|| vp.decode(r.get("z").expect("z"))).expect("decode");
    let err = (&d.matrot - r.get("matrot").expect("matrot")).abs().max().double_value(&[]);
    assert!(err < 1e-6, "decode after conversion differs by {err:e}");
    // a truncated file is reported, not a panic
    let bytes = std::fs::read(&out).expect("read");
    let bad = dir.path().join("cut.safetensors");
    std::fs::write(&bad, &bytes[..bytes.len() / 2]).expect("write");
    assert!(NamedTensors::read(&bad).is_err());
}
