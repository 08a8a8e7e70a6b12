//! Helpers shared by the integration tests: running the Python references with `$LEMO_PYTHON`.
#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::process::Command;

pub fn reference_script(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/reference").join(name)
}

/// Runs `tests/reference/<script>` with `$LEMO_PYTHON` and the given arguments; panics with the
/// script's output when it fails.
pub fn run_python(script: &str, args: &[&Path]) {
    run_python_file(&reference_script(script), args);
}

/// Runs a Python file with `$LEMO_PYTHON`; panics with its output when it fails.
pub fn run_python_file(script_path: &Path, args: &[&Path]) {
    let script = script_path.display().to_string();
    let python = std::env::var("LEMO_PYTHON")
        .expect("LEMO_PYTHON is not set: reference tests need the set-up venv's Python (run them with `cargo xtask test`)");
    let out = Command::new(&python)
        .arg(script_path)
        .args(args)
        .output()
        .unwrap_or_else(|e| panic!("cannot run {python}: {e}"));
    assert!(
        out.status.success(),
        "{script} failed:\nstdout:\n{}\nstderr:\n{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
}

/// A small deterministic generator (splitmix64) for test inputs.
pub struct Rng(pub u64);

impl Rng {
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    /// Uniform in [lo, hi).
    pub fn uniform(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }
}
