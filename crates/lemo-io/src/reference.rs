//! Support for the reference tests: locating the set-up venv's Python and running a reference
//! script with it.

use std::path::{Path, PathBuf};
use std::process::Command;

/// The Python interpreter of the set-up venv: `$LEMO_PYTHON` (set by `cargo xtask`), else the
/// default venv location that `cargo xtask setup` creates.
pub fn python() -> Result<PathBuf, String> {
    if let Some(p) = std::env::var_os("LEMO_PYTHON") {
        return Ok(PathBuf::from(p));
    }
    let cache = std::env::var_os("LEMO_CACHE_DIR").map(PathBuf::from).or_else(|| {
        std::env::var_os("XDG_CACHE_HOME").filter(|d| !d.is_empty()).map(|d| PathBuf::from(d).join("lemo"))
    });
    let cache = cache.or_else(|| std::env::var_os("HOME").map(|h| PathBuf::from(h).join(".cache/lemo")));
    match cache.map(|c| c.join("venv/bin/python")) {
        Some(p) if p.exists() => Ok(p),
        _ => Err("no reference Python: run the tests with `cargo xtask test` (or `cargo xtask setup` first)".into()),
    }
}

/// Runs `script` with the reference Python and `args`; returns stdout, or an error with stderr.
pub fn run_script(script: &Path, args: &[&std::ffi::OsStr]) -> Result<String, String> {
    let py = python()?;
    let out = Command::new(&py)
        .arg(script)
        .args(args)
        .output()
        .map_err(|e| format!("could not run {}: {e}", py.display()))?;
    if !out.status.success() {
        return Err(format!("{} failed ({}):\n{}", script.display(), out.status, String::from_utf8_lossy(&out.stderr)));
    }
    Ok(String::from_utf8_lossy(&out.stdout).into_owned())
}
