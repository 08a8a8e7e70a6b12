//! `cargo xtask fuzz [--seconds N] [--cli M]`: the fuzz targets of `crates/lemo-fuzz` for a time
//! budget (the same tests `cargo xtask test` runs with a fixed number of cases), then the totals;
//! with `--cli M`, also M hostile cases per command against the release `lemo` binary
//! (`crates/lemo/tests/hostile_cli.rs`).

use std::path::Path;

use crate::venv::Venv;
use crate::{repo_root, status};

/// The budget without `--seconds`.
const DEFAULT_SECONDS: u64 = 300;

/// The counts a target's summary file holds, in report order.
const COUNTS: [(&str, &str); 9] = [
    ("tried", "tried"),
    ("accepted", "accepted"),
    ("refused", "clear error"),
    ("unclear", "unclear error"),
    ("wrong", "silent wrong"),
    ("panic", "panic"),
    ("crash", "crash"),
    ("hang", "hang"),
    ("slowest_ms", "slowest case ms"),
];

/// The number after `"key":` in a one-line JSON object (the summaries are flat for these keys).
fn json_count(text: &str, key: &str) -> u64 {
    let pat = format!("\"{key}\":");
    text.find(&pat)
        .map(|i| &text[i + pat.len()..])
        .map(|rest| {
            rest.trim_start()
                .chars()
                .take_while(char::is_ascii_digit)
                .collect::<String>()
        })
        .and_then(|d| d.parse().ok())
        .unwrap_or(0)
}

/// The positive whole number after `flag`, if the flag is given.
fn parse_count(args: &[String], flag: &str) -> Result<Option<u64>, String> {
    match args.iter().position(|a| a == flag) {
        None => Ok(None),
        Some(i) => args
            .get(i + 1)
            .and_then(|s| s.parse().ok())
            .filter(|&s| s > 0)
            .map(Some)
            .ok_or_else(|| format!("{flag} needs a positive whole number")),
    }
}

fn parse_seconds(args: &[String]) -> Result<u64, String> {
    Ok(parse_count(args, "--seconds")?.unwrap_or(DEFAULT_SECONDS))
}

/// Prints one row per target and the totals from the summaries in `dir`.
fn report(dir: &Path) -> Result<(), String> {
    let mut rows: Vec<(String, Vec<u64>)> = Vec::new();
    let rd = std::fs::read_dir(dir).map_err(|e| format!("{}: {e}", dir.display()))?;
    for e in rd.flatten() {
        let name = e.file_name().to_string_lossy().into_owned();
        let Some(target) = name.strip_suffix(".summary.json") else {
            continue;
        };
        let text = std::fs::read_to_string(e.path()).unwrap_or_default();
        rows.push((
            target.to_string(),
            COUNTS.iter().map(|(k, _)| json_count(&text, k)).collect(),
        ));
    }
    rows.sort();
    let header: Vec<&str> = COUNTS.iter().map(|(_, h)| *h).collect();
    println!("| target | {} |", header.join(" | "));
    println!("|---|{}", "---|".repeat(header.len()));
    let mut total = vec![0u64; COUNTS.len()];
    for (t, v) in &rows {
        for (k, x) in v.iter().enumerate() {
            total[k] = if COUNTS[k].0 == "slowest_ms" {
                total[k].max(*x)
            } else {
                total[k] + x
            };
        }
        let cells: Vec<String> = v.iter().map(u64::to_string).collect();
        println!("| {t} | {} |", cells.join(" | "));
    }
    let cells: Vec<String> = total.iter().map(u64::to_string).collect();
    println!("| **all** | {} |", cells.join(" | "));
    Ok(())
}

/// `fuzz [--seconds N] [--cli M]`.
pub fn fuzz(venv: &Venv, args: &[String]) -> Result<(), String> {
    let seconds = parse_seconds(args)?;
    let cli = parse_count(args, "--cli")?;
    let dir = repo_root().join("target/tmp/lemo-fuzz");
    let _ = std::fs::remove_dir_all(&dir);
    let mut c = venv.cargo();
    c.args([
        "test",
        "--release",
        "-p",
        "lemo-fuzz",
        "--test",
        "fuzz",
        "--",
        "--test-threads",
        "1",
    ])
    .env("LEMO_FUZZ_SECONDS", seconds.to_string());
    let result = status(c, "cargo test -p lemo-fuzz (fuzz budget)");
    report(&dir)?;
    result?;
    if let Some(cases) = cli {
        let mut c = venv.cargo();
        c.args([
            "test",
            "--release",
            "-p",
            "lemo",
            "--test",
            "hostile_cli",
            "--",
            "--nocapture",
        ])
        .env("LEMO_FUZZ_CLI_CASES", cases.to_string());
        status(c, "cargo test -p lemo --test hostile_cli")?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn counts_are_read_from_summaries() {
        let t = r#"{"target":"bvh","tried":120,"accepted":3,"failures":[]}"#;
        assert_eq!(json_count(t, "tried"), 120);
        assert_eq!(json_count(t, "accepted"), 3);
        assert_eq!(json_count(t, "hang"), 0);
        assert_eq!(parse_seconds(&["--seconds".into(), "60".into()]), Ok(60));
        assert!(parse_seconds(&["--seconds".into(), "x".into()]).is_err());
        assert_eq!(parse_seconds(&[]), Ok(DEFAULT_SECONDS));
        assert_eq!(
            parse_count(&["--cli".into(), "5".into()], "--cli"),
            Ok(Some(5))
        );
        assert_eq!(parse_count(&[], "--cli"), Ok(None));
    }
}
