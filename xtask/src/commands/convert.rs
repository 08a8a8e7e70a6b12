//! `cargo xtask convert-model|convert-weights|convert-prox` (file conversions with the venv's
//! Python) and `cargo xtask assets` (the Anny assets and motion fixtures).

use crate::venv::Venv;
use crate::{repo_root, status};

pub fn convert(venv: &Venv, cmd: &str, rest: &[String]) -> Result<(), String> {
    match cmd {
        "convert-model" => {
            let [input, output] = rest else {
                return Err("usage: cargo xtask convert-model IN.pkl OUT.npz".into());
            };
            venv.python_script(
                "xtask/py/convert_model.py",
                &[input.clone(), output.clone()],
            )
        }
        "convert-weights" => {
            let [input, output] = rest else {
                return Err("usage: cargo xtask convert-weights IN.pkl OUT.safetensors".into());
            };
            venv.python_script(
                "crates/lemo-prior/py/convert_weights.py",
                &[input.clone(), output.clone()],
            )
        }
        _ => {
            if rest.is_empty() {
                return Err("usage: cargo xtask convert-prox DIR [--force]".into());
            }
            venv.python_script("crates/lemo-scene/py/convert_prox.py", rest)
        }
    }
}

/// Regenerates `fixtures/anny/` (markers, foot sets, contact segments), `fixtures/motion/` (the CMU
/// clips of `fixtures/cmu/` retargeted onto Anny) and `docs/images/anny_markers.png`.
pub fn assets(venv: &Venv) -> Result<(), String> {
    let root = repo_root();
    let mut c = venv.cargo();
    c.args([
        "run",
        "--release",
        "-p",
        "lemo-assets",
        "--bin",
        "make_fixtures",
        "--",
    ])
    .arg("--data")
    .arg(root.join("fixtures"))
    .arg("--model")
    .arg(root.join("fixtures/anny/anny_smplx55_tpose.npz"))
    .arg("--fixtures")
    .arg(root.join("fixtures"))
    .arg("--docs")
    .arg(root.join("docs"));
    status(c, "make_fixtures")
}
