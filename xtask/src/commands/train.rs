//! `cargo xtask train smooth|infill|pose`: a prior trained with its default recipe on the shipped
//! clips (or on `--data`); `cargo xtask train holden|kim|wang`: a regression denoiser of Table S2
//! on the training motions of `fixtures/motion/split.txt` (`lemo denoise train`).

use std::fs;

use crate::venv::Venv;
use crate::{lemo_fixtures, repo_root, run_lemo};

const USAGE: &str = "usage: cargo xtask train smooth|infill|pose [--data D.npz] [--out runs/NAME] [ARGS of `lemo prior train`]\n       cargo xtask train holden|kim|wang [--out runs/NAME.safetensors] [ARGS of `lemo denoise train`]";

/// The regression denoisers (`lemo denoise train`).
const DENOISERS: [&str; 3] = ["holden", "kim", "wang"];

/// The held-out test motion of `fixtures/motion/split.txt`: its 276 frames make 2 non-overlapping
/// clips of 120, so `--test-clips 2` with it last holds out every clip of it, and the strided
/// training clips that overlap them are dropped (no training clip holds a frame of it).
const TEST_CLIPS: &str = "2";

/// The shipped motion files as `fixtures/motion/split.txt` splits them: the training motions,
/// then the single test motion last (where `lemo prior dataset` takes its test split from).
pub fn split_motions() -> Result<Vec<String>, String> {
    let dir = repo_root().join("fixtures/motion");
    let path = dir.join("split.txt");
    let text = fs::read_to_string(&path).map_err(|e| format!("reading {}: {e}", path.display()))?;
    let (mut train, mut test) = (Vec::new(), Vec::new());
    for (n, line) in text.lines().enumerate() {
        let line = line.trim();
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        let file = dir.join(line.split_whitespace().nth(1).unwrap_or_default());
        match line.split_whitespace().next() {
            Some("train") => train.push(file.display().to_string()),
            Some("test") => test.push(file.display().to_string()),
            _ => {
                return Err(format!(
                    "{}:{}: expected `train NAME` or `test NAME`, got `{line}`",
                    path.display(),
                    n + 1
                ));
            }
        }
    }
    if test.len() != 1 || train.is_empty() {
        return Err(format!(
            "{}: expected training motions and exactly one test motion, got {} and {}",
            path.display(),
            train.len(),
            test.len()
        ));
    }
    train.extend(test);
    Ok(train)
}

/// `lemo prior dataset` on the shipped CMU clips on the Anny body, into `data`.
fn build_dataset(venv: &Venv, kind: &str, data: &str) -> Result<(), String> {
    let mut ds: Vec<String> = vec![
        "prior".into(),
        "dataset".into(),
        kind.into(),
        "--model".into(),
        "fixtures/anny/anny_smplx55_tpose.npz".into(),
    ];
    if kind != "pose" {
        let markers = if kind == "smooth" {
            "fixtures/anny/SSM2_withhand.json"
        } else {
            "fixtures/anny/SSM2.json"
        };
        ds.extend(["--markers".to_string(), markers.to_string()]);
    }
    // few shipped clips: overlapping training clips every 20 frames (issue 4 recipe)
    let stride = if kind == "pose" { "120" } else { "20" };
    ds.extend([
        "--test-clips".to_string(),
        TEST_CLIPS.to_string(),
        "--stride".to_string(),
        stride.to_string(),
        "--out".to_string(),
        data.to_string(),
        "--motion".to_string(),
    ]);
    ds.extend(split_motions()?);
    run_lemo(venv, &ds.iter().collect::<Vec<_>>())
}

/// The default recipes for the few shipped clips (47 overlapping training clips), each <= 10 min
/// on 2 cores; the weights in fixtures/priors were made by them (docs/priors.md).
fn default_recipe(kind: &str) -> Vec<(&'static str, String)> {
    let masks = lemo_fixtures()
        .join("mask_markers.npz")
        .display()
        .to_string();
    match kind {
        "pose" => vec![("--batch-size", "128".into()), ("--epochs", "300".into())],
        "infill" => vec![
            ("--batch-size", "5".into()),
            ("--epochs", "45".into()),
            ("--lr", "1e-3".into()),
            ("--random-mask-epochs", "10".into()),
            // chosen on a validation clip of the training motions (docs/priors.md): LEMO's 1
            // leaves the contact head at the base rate
            ("--contact-weight", "10".into()),
            ("--masks", masks),
        ],
        _ => vec![
            ("--batch-size", "10".into()),
            ("--epochs", "12".into()),
            ("--lr", "1e-3".into()),
        ],
    }
}

/// `lemo denoise train KIND` on the training motions of the split (the test motion left out),
/// posed on the Anny body; the weights go to `--out` (default `runs/<kind>.safetensors`).
fn train_denoiser(venv: &Venv, kind: &str, rest: &[String]) -> Result<(), String> {
    let mut motions = split_motions()?;
    motions.pop(); // the test motion
    let mut args: Vec<String> = vec![
        "denoise".into(),
        "train".into(),
        kind.into(),
        "--model".into(),
        "fixtures/anny/anny_smplx55_tpose.npz".into(),
    ];
    if !rest.iter().any(|a| a == "--out") {
        args.extend(["--out".to_string(), format!("runs/{kind}.safetensors")]);
    }
    args.extend(rest.iter().cloned());
    args.push("--motion".into());
    args.extend(motions);
    fs::create_dir_all(repo_root().join("runs")).map_err(|e| format!("creating runs/: {e}"))?;
    run_lemo(venv, &args.iter().collect::<Vec<_>>())
}

pub fn train(venv: &Venv, rest: &[String]) -> Result<(), String> {
    if let Some(kind) = rest.first().filter(|k| DENOISERS.contains(&k.as_str())) {
        return train_denoiser(venv, kind, &rest[1..]);
    }
    let Some(kind) = rest
        .first()
        .filter(|k| ["smooth", "infill", "pose"].contains(&k.as_str()))
    else {
        return Err(USAGE.into());
    };
    let mut args: Vec<String> = rest.to_vec();
    let out = match args.iter().position(|a| a == "--out") {
        Some(i) => args
            .get(i + 1)
            .cloned()
            .ok_or("train: --out needs a folder")?,
        None => {
            let o = format!("runs/{kind}");
            args.extend(["--out".to_string(), o.clone()]);
            o
        }
    };
    if !args.iter().any(|a| a == "--data") {
        let data = format!("{out}/data.npz");
        build_dataset(venv, kind, &data)?;
        args.extend(["--data".to_string(), data]);
        for (flag, value) in default_recipe(kind) {
            if !args.iter().any(|a| a == flag) {
                args.extend([flag.to_string(), value]);
            }
        }
    }
    let mut full: Vec<String> = vec!["prior".into(), "train".into()];
    full.extend(args);
    run_lemo(venv, &full.iter().collect::<Vec<_>>())
}
