//! Hostile inputs against the `lemo` binary (issue 12): each command is run on damaged files made
//! by the fuzz mutators (`lemo-fuzz`), in a shell with a 2 GiB address-space cap, and every run
//! must end in a clear error naming the damaged file (exit 1) or in a result that passes the
//! command's check (exit 0) — never a panic, a crash (signal), a hang or a silently wrong result.
//! `cargo xtask test` runs a few cases per command; `cargo xtask fuzz --cli N` runs N each and
//! prints the totals (docs/reliability.md).
#![allow(clippy::unwrap_used)]

use std::os::unix::process::ExitStatusExt;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use lemo_fuzz::mutate::{NpyParts, mutate_binary, mutate_json, mutate_npz, mutate_text};
use lemo_fuzz::seeds::{Seeds, npy_parts};
use lemo_io::{Array, Npz};
use lemo_testkit::Rng;

/// Cases per command without `LEMO_FUZZ_CLI_CASES`.
const DEFAULT_CASES: u64 = 3;
/// A run that takes longer is a hang.
const HANG_SECONDS: u64 = 120;

fn root() -> PathBuf {
    lemo_testkit::repo_root()
}

fn anny() -> String {
    root()
        .join("fixtures/anny/anny_smplx55_tpose.npz")
        .display()
        .to_string()
}

fn s(p: impl AsRef<std::ffi::OsStr>) -> String {
    p.as_ref().to_string_lossy().into_owned()
}

/// How a run ended.
#[derive(Debug, Default, Clone, Copy)]
struct Counts {
    tried: u64,
    ok: u64,
    clear_error: u64,
    unclear_error: u64,
    silent_wrong: u64,
    panic: u64,
    crash: u64,
    hang: u64,
}

/// Runs `lemo args` under the memory cap; returns (exit status or None on a hang, stderr).
fn run_capped(args: &[String]) -> (Option<std::process::ExitStatus>, String) {
    let err_path = std::env::temp_dir().join(format!("lemo-hostile-{}.err", std::process::id()));
    let mut child = Command::new("sh")
        .arg("-c")
        .arg(format!("ulimit -v {} && exec \"$0\" \"$@\"", 2u64 << 20))
        .arg(env!("CARGO_BIN_EXE_lemo"))
        .args(args)
        .env("LEMO_LOG", "warn")
        .stdout(Stdio::null())
        .stderr(Stdio::from(std::fs::File::create(&err_path).unwrap()))
        .spawn()
        .unwrap();
    let started = Instant::now();
    let status = loop {
        if let Some(st) = child.try_wait().unwrap() {
            break Some(st);
        }
        if started.elapsed() > Duration::from_secs(HANG_SECONDS) {
            let _ = child.kill();
            let _ = child.wait();
            break None;
        }
        std::thread::sleep(Duration::from_millis(20));
    };
    let err = std::fs::read_to_string(&err_path).unwrap_or_default();
    let _ = std::fs::remove_file(&err_path);
    (status, err)
}

/// One hostile case: the arguments, the damaged files' names (an error must name one), and the
/// check of a successful run's output.
struct Case {
    args: Vec<String>,
    damaged: Vec<String>,
    check: Box<dyn Fn() -> Result<(), String>>,
}

fn classify(c: &mut Counts, case: &Case, failures: &mut Vec<String>) {
    let (status, err) = run_capped(&case.args);
    c.tried += 1;
    let what = |kind: &str, detail: &str| {
        format!(
            "{kind}: lemo {} :: {}",
            case.args.join(" "),
            detail.chars().take(400).collect::<String>()
        )
    };
    match status {
        None => {
            c.hang += 1;
            failures.push(what("hang", ""));
        }
        Some(st) if st.signal().is_some() => {
            c.crash += 1;
            failures.push(what("crash", &err));
        }
        Some(_) if err.contains("panicked") => {
            c.panic += 1;
            failures.push(what("panic", &err));
        }
        Some(st) if st.success() => match (case.check)() {
            Ok(()) => c.ok += 1,
            Err(e) => {
                c.silent_wrong += 1;
                failures.push(what("silent wrong", &e));
            }
        },
        Some(_) => {
            if err.contains("error:") && case.damaged.iter().any(|d| err.contains(d.as_str())) {
                c.clear_error += 1;
            } else {
                c.unclear_error += 1;
                failures.push(what("unclear error", &err));
            }
        }
    }
}

/// A check that an output `.npz` holds finite float arrays.
fn finite_npz(path: PathBuf) -> Box<dyn Fn() -> Result<(), String>> {
    Box::new(move || {
        let z = Npz::open(&path).map_err(|e| e.to_string())?;
        for (k, a) in &z.arrays {
            if let Some(v) = a.to_f64()
                && v.iter().any(|x| !x.is_finite())
            {
                return Err(format!("{}: `{k}` has non-finite values", path.display()));
            }
        }
        Ok(())
    })
}

fn params_seed() -> Vec<(String, NpyParts)> {
    let mut r = Rng(5);
    let mut rows = |n: usize, w: usize, scale: f64| {
        Array::f64(
            &[n, w],
            (0..n * w).map(|_| r.uniform_in(-scale, scale)).collect(),
        )
    };
    vec![
        ("betas".to_string(), npy_parts(&rows(1, 10, 1.0))),
        ("body_pose".to_string(), npy_parts(&rows(2, 63, 0.3))),
        ("transl".to_string(), npy_parts(&rows(2, 3, 1.0))),
    ]
}

/// Turns string slices into owned arguments.
fn args<S: AsRef<std::ffi::OsStr>>(xs: &[S]) -> Vec<String> {
    xs.iter().map(s).collect()
}

/// Writes `bytes` to `dir/name`, returning the path.
fn write_in(dir: &Path, name: &str, bytes: &[u8]) -> String {
    let p = dir.join(name);
    std::fs::write(&p, bytes).unwrap();
    s(&p)
}

/// The case `k` of command `cmd`, its files in `dir`.
fn make_case(cmd: &str, k: u64, dir: &Path, seeds: &Seeds, rec: &Path) -> Case {
    let mut r = Rng(k.wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ cmd.len() as u64);
    let out = dir.join("out.npz");
    let _ = std::fs::remove_file(&out);
    match cmd {
        "body eval" => {
            let p = write_in(dir, "params.npz", &mutate_npz(&mut r, &params_seed()));
            Case {
                args: args(&["body", "eval", "--model", &anny(), "--params", &p])
                    .into_iter()
                    .chain([s("--out"), s(&out)])
                    .collect(),
                damaged: vec!["params.npz".into()],
                check: finite_npz(out),
            }
        }
        "motion info" => {
            let p = write_in(dir, "motion.npz", &mutate_npz(&mut r, &seeds.amass));
            Case {
                args: args(&["motion", "info", "--motion", &p]),
                damaged: vec!["motion.npz".into()],
                check: Box::new(|| Ok(())),
            }
        }
        "motion import bvh" => {
            let p = write_in(dir, "walk.bvh", mutate_text(&mut r, &seeds.bvh).as_bytes());
            import_case(&[s("--from"), p], "walk.bvh", out)
        }
        "motion import amc" => {
            let asf = write_in(dir, "skel.asf", seeds.asf.as_bytes());
            let p = write_in(dir, "take.amc", mutate_text(&mut r, &seeds.amc).as_bytes());
            import_case(&[s("--from"), asf, s("--amc"), p], "take.amc", out)
        }
        "scene sdf" => sdf_case(&mut r, dir, seeds),
        "fit config" => fit_config_case(&mut r, dir, seeds, rec),
        _ => recording_case(cmd, &mut r, seeds, rec),
    }
}

/// `lemo motion import` of the damaged file `damaged`, given by `from`.
fn import_case(from: &[String], damaged: &str, out: PathBuf) -> Case {
    let mut a = args(&["motion", "import"]);
    a.extend_from_slice(from);
    a.extend([s("--model"), anny(), s("--out"), s(&out)]);
    Case {
        args: a,
        damaged: vec![damaged.into()],
        check: finite_npz(out),
    }
}

/// `lemo scene sdf` of a damaged PLY mesh.
fn sdf_case(r: &mut Rng, dir: &Path, seeds: &Seeds) -> Case {
    let p = write_in(
        dir,
        "mesh.ply",
        &mutate_binary(r, seeds.ply_ascii.as_bytes(), 0),
    );
    let o = dir.join("sdf");
    Case {
        args: args(&["scene", "sdf", "--mesh", &p, "--out", &s(&o), "--dim", "8"]),
        damaged: vec!["mesh.ply".into()],
        check: Box::new(move || {
            lemo_scene::SdfGrid::load_prox(&o, "mesh")
                .map(|_| ())
                .map_err(|e| e.to_string())
        }),
    }
}

/// `lemo fit --stages 1` with a damaged stage config.
fn fit_config_case(r: &mut Rng, dir: &Path, seeds: &Seeds, rec: &Path) -> Case {
    let cfg = seeds
        .config_toml
        .replacen("source = \"fit\"", "source = \"import\"", 1);
    let p = write_in(dir, "stages.toml", mutate_text(r, &cfg).as_bytes());
    let l = lemo_testkit::lemo_fixtures();
    let o = dir.join("fit");
    let weights = l.join("smooth_prior/Enc_last_model.safetensors");
    let stats = l.join("preprocess_stats/preprocess_stats_smooth_withHand_global_markers.npz");
    let mut a = args(&["fit", "--recording", &s(rec), "--model", &anny()]);
    a.extend(args(&["--config", &p, "--smooth-weights", &s(weights)]));
    a.extend(args(&["--smooth-stats", &s(stats), "--stages", "1"]));
    a.extend(args(&["--no-eval", "--quiet", "--out", &s(&o)]));
    Case {
        args: a,
        damaged: vec!["stages.toml".into()],
        check: finite_npz(o.join("fit.npz")),
    }
}

/// A recording file damaged in place (restored after the run by the caller).
fn recording_case(cmd: &str, r: &mut Rng, seeds: &Seeds, rec: &Path) -> Case {
    let base = rec.parent().and_then(Path::parent).unwrap();
    let first_kp = std::fs::read_dir(base.join("keypoints/SynthH_00001_01"))
        .unwrap()
        .flatten()
        .map(|e| e.path())
        .min()
        .unwrap();
    let (file, bytes): (PathBuf, Vec<u8>) = match cmd {
        "scene info calibration" => (
            base.join("calibration/Color.json"),
            mutate_json(r, &seeds.calibration).into_bytes(),
        ),
        "scene info cam2world" => (
            base.join("cam2world/SynthH.json"),
            mutate_json(r, &seeds.cam2world).into_bytes(),
        ),
        "scene info keypoints" => (
            first_kp.clone(),
            mutate_json(r, &std::fs::read_to_string(&first_kp).unwrap()).into_bytes(),
        ),
        "scene info fit" => {
            let fit = std::fs::read_dir(base.join("PROXD/SynthH_00001_01/results"))
                .unwrap()
                .flatten()
                .map(|e| e.path().join("000.npz"))
                .min()
                .unwrap();
            (fit, mutate_npz(r, &seeds.prox_fit))
        }
        _ => (
            base.join("mask_markers/SynthH_00001_01/mask_markers.npy"),
            lemo_fuzz::mutate::mutate_npy(
                r,
                &npy_parts(
                    &lemo_io::read_npy(base.join("mask_markers/SynthH_00001_01/mask_markers.npy"))
                        .unwrap(),
                ),
            ),
        ),
    };
    std::fs::write(&file, &bytes).unwrap();
    let name = file.file_name().unwrap().to_string_lossy().into_owned();
    Case {
        args: vec![s("scene"), s("info"), s(rec)],
        damaged: vec![name],
        check: Box::new(|| Ok(())),
    }
}

const COMMANDS: &[&str] = &[
    "body eval",
    "motion info",
    "motion import bvh",
    "motion import amc",
    "scene sdf",
    "fit config",
    "scene info calibration",
    "scene info cam2world",
    "scene info keypoints",
    "scene info fit",
    "scene info mask",
];

/// A copy of every file of the recording's base folder, to restore after a damaged run.
fn snapshot(base: &Path) -> Vec<(PathBuf, Vec<u8>)> {
    let mut out = Vec::new();
    let mut stack = vec![base.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap().flatten() {
            let p = e.path();
            if p.is_dir() {
                stack.push(p);
            } else {
                out.push((p.clone(), std::fs::read(&p).unwrap()));
            }
        }
    }
    out
}

#[test]
fn hostile_inputs_end_in_clear_errors_or_checked_results() {
    let cases: u64 = std::env::var("LEMO_FUZZ_CLI_CASES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(DEFAULT_CASES);
    let dir = tempfile::tempdir().unwrap();
    let seeds = Seeds::build(&dir.path().join("seeds"));
    let base = dir.path().join("data");
    let (st, err) = run_capped(&[
        s("synth"),
        s("--motion"),
        s(root().join("fixtures/motion/cmu_131_01_walk.npz")),
        s("--model"),
        anny(),
        s("--scene"),
        s("floor"),
        s("--out"),
        s(&base),
        s("--name"),
        s("SynthH_00001_01"),
        s("--max-frames"),
        s("10"),
        s("--sdf-dim"),
        s("16"),
        s("--markers"),
        s(root().join("fixtures/anny/SSM2.json")),
        // `scene info fit` mutates a per-frame fit
        s("--initial-fits"),
        s("noisy"),
        // and `scene info mask` the recording's marker masks
        s("--marker-masks"),
        s("recording"),
    ]);
    assert!(st.is_some_and(|s| s.success()), "{err}");
    let rec = base.join("recordings/SynthH_00001_01");
    let pristine = snapshot(&base);
    let mut failures = Vec::new();
    let mut total = Counts::default();
    for cmd in COMMANDS {
        let mut c = Counts::default();
        for k in 0..cases {
            let case_dir = dir.path().join("case");
            let _ = std::fs::remove_dir_all(&case_dir);
            std::fs::create_dir_all(&case_dir).unwrap();
            let case = make_case(cmd, k, &case_dir, &seeds, &rec);
            classify(&mut c, &case, &mut failures);
            for (p, b) in &pristine {
                std::fs::write(p, b).unwrap();
            }
        }
        eprintln!("hostile {cmd}: {c:?}");
        for (t, x) in [
            (&mut total.tried, c.tried),
            (&mut total.ok, c.ok),
            (&mut total.clear_error, c.clear_error),
            (&mut total.unclear_error, c.unclear_error),
            (&mut total.silent_wrong, c.silent_wrong),
            (&mut total.panic, c.panic),
            (&mut total.crash, c.crash),
            (&mut total.hang, c.hang),
        ] {
            *t += x;
        }
    }
    eprintln!("hostile total: {total:?}");
    assert!(failures.is_empty(), "{total:?}\n{}", failures.join("\n"));
}
