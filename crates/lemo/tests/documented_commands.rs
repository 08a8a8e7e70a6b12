//! The commands that README.md and docs/*.md show work: every flag they use exists (checked
//! against `lemo … --help`), and README's `cargo xtask lemo -- …` lines run as written, with
//! their placeholders (P.npz, REC, …) filled in and small inputs (a 12-frame recording).
#![allow(clippy::unwrap_used)]

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use lemo_io::{Array, NpzWriter};

fn root() -> PathBuf {
    lemo_testkit::repo_root()
}

fn lemo_in(dir: &Path, args: &[String]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_lemo"))
        .current_dir(dir)
        .args(args)
        .output()
        .expect("run lemo")
}

/// The lines of the shell code blocks of `text` (fences without a language, or `sh` / `bash`;
/// `text` blocks are pictures), `\` continuations joined.
fn code_lines(text: &str) -> Vec<String> {
    let (mut out, mut block, mut pending): (Vec<String>, Option<bool>, String) =
        (Vec::new(), None, String::new());
    for line in text.lines() {
        if let Some(tag) = line.trim_start().strip_prefix("```") {
            block = match block {
                Some(_) => None,
                None => Some(matches!(tag.trim(), "" | "sh" | "bash")),
            };
            continue;
        }
        if block != Some(true) {
            continue;
        }
        let l = line.trim();
        match l.strip_suffix('\\') {
            Some(head) => pending.push_str(&format!("{head} ")),
            None => {
                pending.push_str(l);
                out.push(std::mem::take(&mut pending));
            }
        }
    }
    out
}

/// A command line's words, without a trailing `# comment` and without optional `[…]` parts.
fn words(line: &str) -> Vec<String> {
    let line = line.split(" #").next().unwrap_or(line);
    let mut out = Vec::new();
    let mut depth = 0;
    for w in line.split_whitespace() {
        let opens = w.matches('[').count();
        let closes = w.matches(']').count();
        if depth == 0 && opens == 0 {
            out.push(w.to_string());
        }
        depth = (depth + opens).saturating_sub(closes);
    }
    out
}

/// `cargo xtask lemo -- ARGS` lines of README.md, as ARGS.
fn readme_commands() -> Vec<Vec<String>> {
    let text = std::fs::read_to_string(root().join("README.md")).unwrap();
    code_lines(&text)
        .iter()
        .filter_map(|l| l.strip_prefix("cargo xtask lemo -- ").map(words))
        .collect()
}

/// `lemo ARGS` lines of the docs (and README's xtask lines), as (source, ARGS).
fn documented_commands() -> Vec<(String, Vec<String>)> {
    let mut out: Vec<(String, Vec<String>)> = readme_commands()
        .into_iter()
        .map(|c| ("README.md".to_string(), c))
        .collect();
    let docs = root().join("docs");
    let mut files: Vec<PathBuf> = std::fs::read_dir(&docs)
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    files.sort();
    for f in files
        .iter()
        .filter(|f| f.extension().is_some_and(|e| e == "md"))
    {
        let text = std::fs::read_to_string(f).unwrap();
        for l in code_lines(&text) {
            if let Some(rest) = l.strip_prefix("lemo ") {
                out.push((f.display().to_string(), words(rest)));
            }
        }
    }
    out
}

/// The subcommand words of a command (up to the first flag).
fn subcommand(args: &[String]) -> Vec<String> {
    args.iter()
        .take_while(|a| !a.starts_with('-'))
        .cloned()
        .collect()
}

#[test]
fn every_documented_flag_exists() {
    let commands = documented_commands();
    assert!(
        commands.len() >= 10,
        "{} documented commands found",
        commands.len()
    );
    for (source, args) in &commands {
        let sub = subcommand(args);
        let mut help_args = sub.clone();
        help_args.push("--help".into());
        let o = lemo_in(&root(), &help_args);
        let help = String::from_utf8_lossy(&o.stdout).into_owned();
        assert!(
            o.status.success(),
            "{source}: `lemo {}` is not a command",
            sub.join(" ")
        );
        for flag in args.iter().filter(|a| a.starts_with("--")) {
            let flag = flag.split('=').next().unwrap_or(flag);
            assert!(
                help.contains(flag),
                "{source}: `lemo {}` has no option {flag}",
                sub.join(" ")
            );
        }
    }
}

/// The files the README's placeholders stand for, written into `dir`.
struct Inputs {
    dir: PathBuf,
    names: BTreeMap<&'static str, String>,
}

fn write(path: &Path, arrays: Vec<(&str, Array)>) {
    let mut w = NpzWriter::new();
    for (k, a) in arrays {
        w.add(k, a);
    }
    w.write(path).unwrap();
}

impl Inputs {
    fn new(dir: &Path) -> Inputs {
        let p = |x: &str| dir.join(x).display().to_string();
        write(
            &dir.join("params.npz"),
            vec![("body_pose", Array::f64(&[2, 63], vec![0.1; 126]))],
        );
        let wave = |phase: f64| -> Vec<f64> {
            (0..2 * 30 * 5 * 3)
                .map(|i| (i as f64 * 0.37 + phase).sin() * 0.1)
                .collect()
        };
        write(
            &dir.join("a.npz"),
            vec![("positions", Array::f64(&[2, 30, 5, 3], wave(0.0)))],
        );
        write(
            &dir.join("b.npz"),
            vec![("positions", Array::f64(&[2, 30, 5, 3], wave(1.0)))],
        );
        let markers: Vec<f64> = (0..30 * 81 * 3)
            .map(|i| (i % 7) as f64 * 0.1 + (i / 243) as f64 * 0.02)
            .collect();
        lemo_io::write_npy(dir.join("markers.npy"), &Array::f64(&[30, 81, 3], markers)).unwrap();
        let joints: Vec<f64> = (0..30)
            .flat_map(|t| {
                let x = t as f64 * 0.02;
                [x, 0.0, 1.0, x + 0.1, 0.0, 0.9, x - 0.1, 0.0, 0.9]
            })
            .collect();
        lemo_io::write_npy(dir.join("joints.npy"), &Array::f64(&[30, 3, 3], joints)).unwrap();
        let lemo = lemo_testkit::lemo_fixtures();
        let names = BTreeMap::from([
            (
                "$M",
                root()
                    .join("fixtures/anny/anny_smplx55_tpose.npz")
                    .display()
                    .to_string(),
            ),
            ("O.npz", p("o.npz")),
            ("walk.npz", p("walk.npz")),
            ("rec/", p("rec")),
            ("fit/", p("fit")),
            ("metrics.json", p("metrics.json")),
            ("A.npz", p("a.npz")),
            ("B.npz", p("b.npz")),
            (
                "W",
                lemo.join("smooth_prior/Enc_last_model.safetensors")
                    .display()
                    .to_string(),
            ),
            (
                "S.npz",
                lemo.join("preprocess_stats/preprocess_stats_smooth_withHand_global_markers.npz")
                    .display()
                    .to_string(),
            ),
            ("M.npy", p("markers.npy")),
            ("J.npy", p("joints.npy")),
        ]);
        Inputs {
            dir: dir.to_path_buf(),
            names,
        }
    }

    /// `args` with its placeholders filled in (`P.npz` and `G.npz` depend on the command).
    fn fill(&self, args: &[String]) -> Vec<String> {
        let sub = subcommand(args).join(" ");
        let rec_name = std::fs::read_dir(self.dir.join("rec/recordings"))
            .ok()
            .and_then(|mut d| d.next())
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .unwrap_or_default();
        args.iter()
            .map(|a| match (a.as_str(), sub.as_str()) {
                ("P.npz", "body eval") => self.dir.join("params.npz").display().to_string(),
                ("P.npz", "eval") => self.dir.join("fit/fit.npz").display().to_string(),
                ("G.npz", _) => self
                    .dir
                    .join(format!("rec/ground_truth/{rec_name}/motion.npz"))
                    .display()
                    .to_string(),
                ("rec/recordings/REC", _) => self
                    .dir
                    .join(format!("rec/recordings/{rec_name}"))
                    .display()
                    .to_string(),
                (x, _) => self.names.get(x).cloned().unwrap_or_else(|| x.to_string()),
            })
            .collect()
    }
}

/// Extra arguments that keep a command small (the README's commands run on full clips).
fn small(sub: &str) -> Vec<String> {
    match sub {
        "synth" => [
            "--max-frames",
            "12",
            "--sdf-dim",
            "32",
            "--initial-fits",
            "noisy",
        ]
        .iter()
        .map(|s| s.to_string())
        .collect(),
        "fit" => vec!["--quiet".into()],
        _ => Vec::new(),
    }
}

#[test]
fn readme_commands_run_as_written() {
    let commands = readme_commands();
    let order = [
        "synth",
        "body eval",
        "motion import",
        "fit",
        "eval",
        "metrics pskl",
        "prior smooth-energy",
    ];
    let subs: Vec<String> = commands.iter().map(|c| subcommand(c).join(" ")).collect();
    let mut sorted_subs = subs.clone();
    sorted_subs.sort();
    let mut known: Vec<String> = order.iter().map(|s| s.to_string()).collect();
    known.sort();
    assert_eq!(
        sorted_subs, known,
        "README's commands changed: give the new ones their inputs here"
    );
    let dir = tempfile::tempdir().unwrap();
    let inputs = Inputs::new(dir.path());
    for sub in order {
        let args = &commands[subs.iter().position(|s| s == sub).unwrap()];
        let mut filled = inputs.fill(args);
        filled.extend(small(sub));
        let o = lemo_in(&root(), &filled);
        assert!(
            o.status.success(),
            "README's `lemo {sub}` failed: {filled:?}\n{}",
            String::from_utf8_lossy(&o.stderr)
        );
    }
    for out in [
        "o.npz",
        "walk.npz",
        "fit/fit.npz",
        "fit/report.md",
        "metrics.json",
    ] {
        assert!(dir.path().join(out).exists(), "{out} was not written");
    }
}
