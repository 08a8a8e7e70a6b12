//! Test support for the lemo crates, used only as a dev-dependency: the set-up venv's Python and
//! the reference scripts run with it, paths of the shipped fixtures, and a small seeded generator.
//! It depends on nothing but std, so that every crate's tests can use it.
//!
//! ```
//! let anny = lemo_testkit::fixtures().join("anny/anny_smplx55_tpose.npz");
//! assert!(anny.exists());
//! let mut rng = lemo_testkit::Rng(7);
//! let x = rng.uniform();
//! assert!((0.0..1.0).contains(&x));
//! ```

use std::ffi::OsStr;
use std::path::{Path, PathBuf};
use std::process::Command;

/// The repository root (this crate lives in `crates/lemo-testkit`).
pub fn repo_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

/// `fixtures/`: the open data shipped with the project (NOTICE lists the sources and licences).
pub fn fixtures() -> PathBuf {
    repo_root().join("fixtures")
}

/// `fixtures/lemo/`: LEMO's MIT files the project vendors (smoothness-prior weights, statistics,
/// marker sets, body segments, foot vertex masks, stage presets, PROX occlusion masks).
pub fn lemo_fixtures() -> PathBuf {
    fixtures().join("lemo")
}

/// A user's own copy of LEMO's data folder, when `$LEMO_DATA` names one (e.g. for the original
/// legacy pickles, which are not shipped). Tests that need it say so when it is absent.
pub fn lemo_data_dir() -> Option<PathBuf> {
    std::env::var_os("LEMO_DATA")
        .map(PathBuf::from)
        .filter(|p| p.is_dir())
}

/// The Python interpreter of the set-up venv: `$LEMO_PYTHON` (set by `cargo xtask`), else the
/// default venv that `cargo xtask setup` creates (`$LEMO_CACHE_DIR/venv`,
/// `$XDG_CACHE_HOME/lemo/venv` or `~/.cache/lemo/venv`).
pub fn python() -> Result<PathBuf, String> {
    if let Some(p) = std::env::var_os("LEMO_PYTHON") {
        return Ok(PathBuf::from(p));
    }
    let cache = std::env::var_os("LEMO_CACHE_DIR")
        .map(PathBuf::from)
        .or_else(|| {
            std::env::var_os("XDG_CACHE_HOME")
                .filter(|d| !d.is_empty())
                .map(|d| PathBuf::from(d).join("lemo"))
        });
    let cache =
        cache.or_else(|| std::env::var_os("HOME").map(|h| PathBuf::from(h).join(".cache/lemo")));
    match cache.map(|c| c.join("venv/bin/python")) {
        Some(p) if p.exists() => Ok(p),
        _ => Err(
            "no reference Python: run the tests with `cargo xtask test` \
                  (or `cargo xtask setup` first)"
                .into(),
        ),
    }
}

/// Runs `script` with the reference Python and `args`; returns its stdout, or an error holding
/// its stderr.
pub fn run_script(script: &Path, args: &[&OsStr]) -> Result<String, String> {
    let py = python()?;
    let out = Command::new(&py)
        .arg(script)
        .args(args)
        .output()
        .map_err(|e| format!("could not run {}: {e}", py.display()))?;
    if !out.status.success() {
        return Err(format!(
            "{} failed ({}):\nstdout:\n{}\nstderr:\n{}",
            script.display(),
            out.status,
            String::from_utf8_lossy(&out.stdout),
            String::from_utf8_lossy(&out.stderr)
        ));
    }
    Ok(String::from_utf8_lossy(&out.stdout).into_owned())
}

/// [`run_script`] with string arguments; panics with the script's output when it fails (for
/// tests, where a failing reference is a failing test).
pub fn run_py(script: &Path, args: &[&str]) -> String {
    let args: Vec<&OsStr> = args.iter().map(OsStr::new).collect();
    run_script(script, &args).unwrap_or_else(|e| panic!("{e}"))
}

/// [`run_py`] with path arguments.
pub fn run_py_paths(script: &Path, args: &[&Path]) -> String {
    let args: Vec<&OsStr> = args.iter().map(|p| p.as_os_str()).collect();
    run_script(script, &args).unwrap_or_else(|e| panic!("{e}"))
}

/// A small deterministic generator (SplitMix64) for test inputs.
#[derive(Debug, Clone)]
pub struct Rng(pub u64);

impl Rng {
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// Uniform in [0, 1).
    pub fn uniform(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }

    /// Uniform in [lo, hi).
    pub fn uniform_in(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.uniform()
    }

    /// Standard normal (Box–Muller).
    pub fn normal(&mut self) -> f64 {
        let u = self.uniform().max(1e-300);
        let v = self.uniform();
        (-2.0 * u.ln()).sqrt() * (2.0 * std::f64::consts::PI * v).cos()
    }
}

/// The path of the calling crate's reference script `tests/reference/<name>` (the project's
/// Python references are kept beside the tests that run them).
#[macro_export]
macro_rules! reference_script {
    ($name:expr) => {
        ::std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("tests/reference")
            .join($name)
    };
}
