//! `cargo xtask test` (every test, release) and `cargo xtask check` (fmt, clippy, rustdoc).

use crate::status;
use crate::venv::Venv;

/// Tests that run the reference Python are named `python_*`; `--fast` skips them.
const PYTHON_TESTS: &str = "python_";

/// `cargo test --workspace --release [ARGS]`, or with `--fast` the tests that need no Python in
/// the dev profile (dependencies optimised, see the workspace's `profile.dev.package`).
pub fn test(venv: &Venv, args: &[String]) -> Result<(), String> {
    let fast = args.iter().any(|a| a == "--fast");
    let rest: Vec<&String> = args.iter().filter(|a| a.as_str() != "--fast").collect();
    let mut c = venv.cargo();
    c.args(["test", "--workspace"]);
    if fast {
        let (cargo_args, test_args): (Vec<&String>, Vec<&String>) =
            match rest.iter().position(|a| a.as_str() == "--") {
                Some(i) => (rest[..i].to_vec(), rest[i + 1..].to_vec()),
                None => (rest.clone(), Vec::new()),
            };
        c.args(cargo_args)
            .arg("--")
            .args(["--skip", PYTHON_TESTS])
            .args(test_args);
        return status(c, "cargo test (fast)");
    }
    c.arg("--release").args(rest);
    status(c, "cargo test")?;
    // xtask's own tests (outside the workspace, std only)
    let mut c = venv.cargo();
    c.args([
        "test",
        "--quiet",
        "--manifest-path",
        "xtask/Cargo.toml",
        "--target-dir",
        "target/xtask",
    ]);
    status(c, "cargo test (xtask)")
}

/// `cargo fmt --check`, `cargo clippy -D warnings` and `cargo doc` with rustdoc warnings denied.
pub fn check(venv: &Venv) -> Result<(), String> {
    let mut c = venv.cargo();
    c.args(["fmt", "--all", "--", "--check"]);
    status(c, "cargo fmt --check (run `cargo fmt --all`)")?;
    let mut c = venv.cargo();
    c.args([
        "fmt",
        "--manifest-path",
        "xtask/Cargo.toml",
        "--",
        "--check",
    ]);
    status(c, "cargo fmt --check of xtask")?;
    let mut c = venv.cargo();
    c.args([
        "clippy",
        "--workspace",
        "--all-targets",
        "--",
        "-D",
        "warnings",
    ]);
    status(c, "cargo clippy")?;
    let mut c = venv.cargo();
    c.args(["doc", "--workspace", "--no-deps", "--lib"])
        .env("RUSTDOCFLAGS", "-D warnings");
    status(c, "cargo doc")?;
    // xtask itself (outside the workspace)
    let mut c = venv.cargo();
    c.args([
        "clippy",
        "--manifest-path",
        "xtask/Cargo.toml",
        "--target-dir",
        "target/xtask",
        "--",
        "-D",
        "warnings",
    ]);
    status(c, "cargo clippy (xtask)")
}
