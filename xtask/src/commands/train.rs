//! `cargo xtask train smooth|infill|pose`: a prior trained with its default recipe on the shipped
//! clips (or on `--data`); with `--recipe ship`, the same run also replaces the prior's shipped
//! files in fixtures/priors/; `cargo xtask train holden|kim|wang`: a regression denoiser of Table S2
//! on the training motions of `fixtures/motion/split.txt` (`lemo denoise train`).

use std::fs;
use std::path::PathBuf;

use crate::venv::Venv;
use crate::{lemo_fixtures, repo_root, run_lemo};

const USAGE: &str = "usage: cargo xtask train smooth|infill|pose [--data D.npz] [--out runs/NAME] [--recipe ship] [ARGS of `lemo prior train`]\n       cargo xtask train holden|kim|wang [--out runs/NAME.safetensors] [ARGS of `lemo denoise train`]";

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

/// The default recipe for the shipped clips: `lemo prior train --recipe ship` (the values are
/// `lemo_prior::train::TrainConfig::recipe`'s), with LEMO's PROX masks for the infilling prior.
/// The weights in fixtures/priors were made by it (docs/priors.md).
fn default_recipe(kind: &str) -> Vec<(&'static str, String)> {
    let mut flags = vec![("--recipe", "ship".to_string())];
    if kind == "infill" {
        let masks = lemo_fixtures().join("mask_markers.npz");
        flags.push(("--masks", masks.display().to_string()));
    }
    flags
}

/// The shipped files of prior `kind` in fixtures/priors/: the weights, and the statistics for the
/// priors that have them (the pose prior reads axis-angle poses, unnormalised).
fn shipped_files(kind: &str) -> (PathBuf, Option<PathBuf>) {
    let dir = repo_root().join("fixtures/priors");
    let stats = (kind != "pose").then(|| dir.join(format!("{kind}_prior_stats.npz")));
    (dir.join(format!("{kind}_prior.safetensors")), stats)
}

/// `--recipe ship`: the run's weights as float16 and its dataset's statistics become the
/// shipped files of fixtures/priors/.
fn install_shipped(venv: &Venv, kind: &str, out: &str, data: &str) -> Result<(), String> {
    let (weights, stats) = shipped_files(kind);
    let export: Vec<String> = vec![
        "prior".into(),
        "export".into(),
        "--weights".into(),
        format!("{out}/weights.safetensors"),
        "--out".into(),
        weights.display().to_string(),
        "--half".into(),
    ];
    run_lemo(venv, &export.iter().collect::<Vec<_>>())?;
    println!("wrote {}", weights.display());
    if let Some(stats) = stats {
        let from = format!("{}_stats.npz", data.trim_end_matches(".npz"));
        fs::copy(&from, &stats)
            .map_err(|e| format!("copying {from} to {}: {e}", stats.display()))?;
        println!("wrote {}", stats.display());
    }
    Ok(())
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
    let ship = args
        .windows(2)
        .any(|w| w[0] == "--recipe" && w[1] == "ship");
    if ship && args.iter().any(|a| a == "--data") {
        return Err("train --recipe ship: the shipped weights are trained on the shipped clips; drop --data".into());
    }
    let out = match args.iter().position(|a| a == "--out") {
        Some(i) => args
            .get(i + 1)
            .cloned()
            .ok_or("train: --out needs a folder")?,
        None => {
            let o = if ship {
                format!("runs/ship-{kind}")
            } else {
                format!("runs/{kind}")
            };
            args.extend(["--out".to_string(), o.clone()]);
            o
        }
    };
    let data = format!("{out}/data.npz");
    if !args.iter().any(|a| a == "--data") {
        build_dataset(venv, kind, &data)?;
        args.extend(["--data".to_string(), data.clone()]);
        for (flag, value) in default_recipe(kind) {
            if !args.iter().any(|a| a == flag) {
                args.extend([flag.to_string(), value]);
            }
        }
    }
    let mut full: Vec<String> = vec!["prior".into(), "train".into()];
    full.extend(args);
    run_lemo(venv, &full.iter().collect::<Vec<_>>())?;
    if ship {
        install_shipped(venv, kind, &out, &data)?;
    }
    Ok(())
}
