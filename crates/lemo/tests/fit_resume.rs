//! `lemo fit` interrupted and resumed (issue 12): the process is aborted at each of its atomic
//! writes in turn (`LEMO_TEST_ABORT_AT_WRITE`, before or after the rename), then `--resume`
//! finishes the fit, and every output must be bit-identical to an uninterrupted run's. And the
//! output folder is never mixed: a folder of another recording, or of another configuration under
//! `--resume`, is refused before anything is written.
#![allow(clippy::unwrap_used)]

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn s(x: impl AsRef<std::ffi::OsStr>) -> String {
    x.as_ref().to_string_lossy().into_owned()
}

fn lemo(args: &[String], abort_at: Option<&str>) -> Output {
    let mut c = Command::new(env!("CARGO_BIN_EXE_lemo"));
    c.args(args).env("LEMO_LOG", "error");
    match abort_at {
        Some(k) => c.env(lemo_io::ABORT_AT_WRITE_ENV, k),
        None => c.env_remove(lemo_io::ABORT_AT_WRITE_ENV),
    };
    c.output().expect("run lemo")
}

/// A synthetic recording of `frames` frames named `name` under `base`.
fn synth(base: &Path, name: &str, frames: usize, seed: u64) -> PathBuf {
    let o = lemo(
        &[
            s("synth"),
            s("--motion"),
            s(root().join("fixtures/motion/cmu_131_01_walk.npz")),
            s("--model"),
            s(root().join("fixtures/anny/anny_smplx55_tpose.npz")),
            s("--scene"),
            s("floor"),
            s("--out"),
            s(base),
            s("--name"),
            s(name),
            s("--max-frames"),
            s(frames.to_string()),
            s("--sdf-dim"),
            s("16"),
            s("--seed"),
            s(seed.to_string()),
            // Stage 1 imports them (the quick configuration below)
            s("--initial-fits"),
            s("noisy"),
        ],
        None,
    );
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    base.join("recordings").join(name)
}

/// The demo preset cut to the least work: the recording's own fits as Stage 1, one Adam step
/// per window, no fine-tuning of the infiller, 10-frame windows; `max_iter` only tells two
/// configurations apart.
fn quick_config(dir: &Path, max_iter: usize) -> PathBuf {
    let cfg = lemo_fit::Preset::Demo
        .toml()
        .replacen("source = \"fit\"", "source = \"import\"", 1)
        .replacen(
            "max_iter = 30\nsteps = 30",
            &format!("max_iter = {max_iter}\nsteps = 1"),
            1,
        )
        .replace(
            "frames = 100\nstride = 70\nfrozen = 15",
            "frames = 10\nstride = 7\nfrozen = 1",
        )
        .replace("iterations = 60", "iterations = 1")
        .replace("iterations = 30", "iterations = 1")
        .replace("finetune_steps = 10", "finetune_steps = 0");
    assert!(
        cfg.contains("source = \"import\"")
            && cfg.contains(&format!("max_iter = {max_iter}\nsteps = 1"))
            && cfg.contains("iterations = 1")
            && cfg.contains("finetune_steps = 0")
            && cfg.contains("frames = 10"),
        "the demo preset changed: update this test"
    );
    let p = dir.join(format!("quick{max_iter}.toml"));
    std::fs::write(&p, cfg).unwrap();
    p
}

fn fit_args(rec: &Path, cfg: &Path, out: &Path) -> Vec<String> {
    let l = lemo_testkit::lemo_fixtures();
    let p = root().join("fixtures/priors");
    vec![
        s("fit"),
        s("--recording"),
        s(rec),
        s("--model"),
        s(root().join("fixtures/anny/anny_smplx55_tpose.npz")),
        s("--smooth-weights"),
        s(l.join("smooth_prior/Enc_last_model.safetensors")),
        s("--smooth-stats"),
        s(l.join("preprocess_stats/preprocess_stats_smooth_withHand_global_markers.npz")),
        s("--pose-prior"),
        s(p.join("pose_prior.safetensors")),
        s("--infill-weights"),
        s(p.join("infill_prior.safetensors")),
        s("--infill-stats"),
        s(p.join("infill_prior_stats.npz")),
        s("--config"),
        s(cfg),
        s("--out"),
        s(out),
        s("--no-eval"),
        s("--quiet"),
    ]
}

/// Every file under `dir` (relative path → bytes), `metadata.json` (its run time and reuse
/// flags differ by design) left out.
fn files(dir: &Path) -> BTreeMap<String, Vec<u8>> {
    let mut out = BTreeMap::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap().flatten() {
            let p = e.path();
            if p.is_dir() {
                stack.push(p);
            } else {
                let rel = p.strip_prefix(dir).unwrap().to_string_lossy().into_owned();
                if rel != "metadata.json" {
                    out.insert(rel, std::fs::read(&p).unwrap());
                }
            }
        }
    }
    out
}

fn aborted(o: &Output) -> bool {
    use std::os::unix::process::ExitStatusExt;
    o.status.signal() == Some(6)
}

/// Interrupts a fresh fit at write `k` (odd: before its rename, even: after it), resumes it, and
/// returns the files; `None` when the fit has fewer than `k` writes.
fn interrupt_and_resume(
    rec: &Path,
    cfg: &Path,
    out: &Path,
    k: usize,
) -> Option<BTreeMap<String, Vec<u8>>> {
    let point = if k.is_multiple_of(2) {
        format!("{k}:after-rename")
    } else {
        k.to_string()
    };
    let o = lemo(&fit_args(rec, cfg, out), Some(&point));
    if o.status.success() {
        return None;
    }
    assert!(
        aborted(&o),
        "write {point}: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    let mut args = fit_args(rec, cfg, out);
    args.push(s("--resume"));
    let o = lemo(&args, None);
    assert!(
        o.status.success(),
        "resume after write {point}: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    let got = files(out);
    std::fs::remove_dir_all(out).unwrap();
    Some(got)
}

#[test]
fn killed_at_every_write_then_resumed_gives_the_same_files() {
    let dir = tempfile::tempdir().unwrap();
    let rec = synth(&dir.path().join("data"), "SynthF_00001_01", 10, 1);
    let cfg = quick_config(dir.path(), 3);
    // the uninterrupted run, twice: the fit is deterministic
    let reference = dir.path().join("ref");
    let o = lemo(&fit_args(&rec, &cfg, &reference), None);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let want = files(&reference);
    let again = dir.path().join("again");
    assert!(lemo(&fit_args(&rec, &cfg, &again), None).status.success());
    assert_eq!(files(&again), want, "two uninterrupted runs differ");
    // every write interrupted once, two fits at a time
    let done = std::sync::atomic::AtomicBool::new(false);
    let interrupted = std::sync::atomic::AtomicUsize::new(0);
    std::thread::scope(|sc| {
        for worker in 0..2 {
            let (rec, cfg, want, done, interrupted) = (&rec, &cfg, &want, &done, &interrupted);
            let dir = dir.path();
            sc.spawn(move || {
                for k in (1 + worker..).step_by(2) {
                    if done.load(std::sync::atomic::Ordering::SeqCst) {
                        return;
                    }
                    let Some(got) = interrupt_and_resume(rec, cfg, &dir.join(format!("k{k}")), k)
                    else {
                        done.store(true, std::sync::atomic::Ordering::SeqCst);
                        return;
                    };
                    interrupted.fetch_add(1, std::sync::atomic::Ordering::SeqCst);
                    let names =
                        |m: &BTreeMap<String, Vec<u8>>| m.keys().cloned().collect::<Vec<_>>();
                    assert_eq!(names(&got), names(want), "files after write {k}");
                    for (name, bytes) in want {
                        assert!(&got[name] == bytes, "{name} differs after write {k}");
                    }
                }
            });
        }
    });
    let n = interrupted.load(std::sync::atomic::Ordering::SeqCst);
    assert!(n > 10, "only {n} writes were interrupted");
}

#[test]
fn a_folder_is_never_mixed() {
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("data");
    let a = synth(&data, "SynthA_00001_01", 10, 1);
    let b = synth(&data, "SynthB_00001_01", 10, 2);
    let cfg = quick_config(dir.path(), 3);
    let out = dir.path().join("fit");
    let mut args = fit_args(&a, &cfg, &out);
    args.extend([s("--stages"), s("1,2")]);
    assert!(lemo(&args, None).status.success());
    let before = files(&out);
    let meta = std::fs::read(out.join("metadata.json")).unwrap();
    // another recording into A's folder, with and without --resume: refused, nothing touched
    for resume in [true, false] {
        let mut args = fit_args(&b, &cfg, &out);
        args.extend([s("--stages"), s("1,2")]);
        if resume {
            args.push(s("--resume"));
        }
        let o = lemo(&args, None);
        let e = String::from_utf8_lossy(&o.stderr);
        assert!(
            !o.status.success() && e.contains("SynthA_00001_01") && e.contains("another --out"),
            "{e}"
        );
        assert_eq!(files(&out), before);
        assert_eq!(std::fs::read(out.join("metadata.json")).unwrap(), meta);
    }
    // --resume with another configuration: refused before anything is removed
    let other = quick_config(dir.path(), 4);
    let mut args = fit_args(&a, &other, &out);
    args.extend([s("--stages"), s("1,2"), s("--resume")]);
    let o = lemo(&args, None);
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(
        !o.status.success() && e.contains("another stage 1 configuration"),
        "{e}"
    );
    assert_eq!(files(&out), before);
    assert!(out.join("stage1/signature.json").exists());
    // a temporary file of a dead writer is gone after a successful resume
    let stale = out.join("stage1/.motion.npz.tmp-0");
    std::fs::write(&stale, b"torn").unwrap();
    let mut args = fit_args(&a, &cfg, &out);
    args.extend([s("--stages"), s("1,2"), s("--resume")]);
    let o = lemo(&args, None);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(!stale.exists());
    assert_eq!(files(&out), before);
    // starting over with --stages 1 drops stage 2, which derived from the old stage 1
    let mut args = fit_args(&a, &other, &out);
    args.extend([s("--stages"), s("1")]);
    assert!(lemo(&args, None).status.success());
    assert!(!out.join("stage2").exists());
}

#[test]
fn recordings_too_short_for_the_temporal_stages_are_refused_before_stage_1() {
    let dir = tempfile::tempdir().unwrap();
    let rec = synth(&dir.path().join("data"), "SynthS_00001_01", 8, 1);
    let cfg = quick_config(dir.path(), 3);
    let out = dir.path().join("fit");
    let o = lemo(&fit_args(&rec, &cfg, &out), None);
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(
        !o.status.success() && e.contains("8 frames") && e.contains("at least 10"),
        "{e}"
    );
    assert!(!out.exists(), "nothing may be written");
}

/// One missing initial fit keeps the recording's other fits as the `input fits` row (held at
/// the previous frame there, as Stage 1 starts from them), named and warned about; it used to
/// drop the row silently.
#[test]
fn a_missing_initial_fit_is_held_and_named() {
    let dir = tempfile::tempdir().unwrap();
    let rec = synth(&dir.path().join("data"), "SynthM_00001_01", 10, 1);
    let fits = dir.path().join("data/PROXD/SynthM_00001_01/results");
    let first_frame = std::fs::read_dir(&fits)
        .unwrap()
        .flatten()
        .map(|e| e.path())
        .min_by_key(|p| p.file_name().map(|n| n.to_os_string()))
        .unwrap();
    std::fs::remove_file(first_frame.join("000.npz")).unwrap();
    // Stage 1 fits (the import needs every frame's fit): one phase of one iteration
    let text = std::fs::read_to_string(quick_config(dir.path(), 1)).unwrap();
    let text = text
        .replacen("source = \"import\"", "source = \"fit\"", 1)
        .replacen("warm_start_phase = 4", "warm_start_phase = 0", 1);
    let first = text.find("[[stage1.phases]]").unwrap();
    let second = text[first + 1..].find("[[stage1.phases]]").unwrap() + first + 1;
    let end = text.find("[stage2").unwrap();
    let cfg = dir.path().join("one_phase.toml");
    std::fs::write(&cfg, format!("{}{}", &text[..second], &text[end..])).unwrap();
    let out = dir.path().join("fit");
    let mut args: Vec<String> = fit_args(&rec, &cfg, &out)
        .into_iter()
        .filter(|a| a != "--no-eval")
        .collect();
    args.extend([s("--stages"), s("1")]);
    let o = Command::new(env!("CARGO_BIN_EXE_lemo"))
        .args(&args)
        .env("LEMO_LOG", "warn")
        .output()
        .unwrap();
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{e}");
    assert!(
        e.contains("1 of 10 frames have no initial fit") && e.contains("000.npz"),
        "{e}"
    );
    let m: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("metrics.json")).unwrap()).unwrap();
    assert_eq!(
        m["stages"][0]["name"], "input fits (1 of 10 frames held)",
        "{m}"
    );
}
