//! Project automation (`cargo xtask …`).
//!
//! xtask never links libtorch. It prepares the environment (a Python venv holding the PyPI torch
//! wheel, whose bundled libtorch the Rust crates link against, plus numpy and `smplx` for the
//! reference tests) and then runs `cargo` or the `lemo` binary with that environment.

use std::env;
use std::ffi::OsString;
use std::fs;
use std::path::{Path, PathBuf};
use std::process::{Command, ExitCode};

/// Wheels installed `--no-deps` into the venv. tch 0.26 needs libtorch 2.13.0; PyPI's torch wheel
/// is the only source reachable here, and `--no-deps` keeps pip from pulling the rest of the CUDA
/// stack. The nvidia-* wheels are what `import torch` needs to load.
const REQUIREMENTS: &[&str] = &[
    "torch==2.13.0",
    "nvidia-cuda-runtime==13.0.96",
    "nvidia-cuda-cupti==13.0.85",
    "nvidia-cudnn-cu13==9.20.0.48",
    "nvidia-cublas==13.1.1.3",
    "nvidia-nccl-cu13==2.29.7",
    "nvidia-cufft==12.0.0.61",
    "nvidia-cusparse==12.6.3.3",
    "nvidia-nvjitlink==13.5.79",
    "nvidia-cusparselt-cu13==0.8.1",
    "nvidia-curand==10.4.0.35",
    "nvidia-cuda-nvrtc==13.0.88",
    "nvidia-nvshmem-cu13==3.4.5",
    "nvidia-cufile==1.15.1.6",
    "numpy==2.4.6",
    "filelock",
    "typing-extensions",
    "sympy",
    "mpmath",
    "networkx",
    "jinja2",
    "MarkupSafe",
    "fsspec",
    "smplx==0.1.28",
];

const USAGE: &str = "\
usage: cargo xtask <command> [args]

commands:
  setup                         create or check the libtorch/Python venv (idempotent)
  test [CARGO TEST ARGS]        every test, PyTorch/smplx reference checks included
  lemo -- ARGS                  build (release) and run the `lemo` binary
  bench body|metrics|scene|motion|prior|fit
                                benchmarks against the Python reference (docs/performance.md)
  train smooth|infill|pose [--data D.npz] [--out runs/NAME] [ARGS]
                                train a prior (`lemo prior train --help`); without --data, on
                                the shipped CMU clips posed on the Anny body
  convert-model IN.pkl OUT.npz  convert an SMPL-X .pkl model file to .npz (no chumpy needed)
  convert-weights IN.pkl OUT.safetensors
                                convert LEMO / VPoser torch checkpoints to safetensors
  convert-prox DIR [--force]    write .npz beside every PROX-D fit .pkl under DIR
  fit [--out DIR] [--motion F.npz] [--scene NAME] [--frames N] [--viz] [-- ARGS of `lemo fit`]
                                the demo: synthesise a recording (a shipped CMU clip on the Anny
                                body, a scene that occludes the legs part of the time), run
                                Stages 1-3 with the shipped priors, print metrics after each
                                stage, write out/demo/ (fit.npz, metrics.json, report.md, PNGs);
                                --viz also builds rerun (~11 min once) and writes fit.rrd
  env                           print the environment variables the other commands set
";

fn main() -> ExitCode {
    let args: Vec<String> = env::args().skip(1).collect();
    match run(&args) {
        Ok(()) => ExitCode::SUCCESS,
        Err(msg) => {
            eprintln!("xtask: {msg}");
            ExitCode::FAILURE
        }
    }
}

fn run(args: &[String]) -> Result<(), String> {
    let Some(cmd) = args.first() else {
        eprint!("{USAGE}");
        return Err("no command given".into());
    };
    let rest = &args[1..];
    match cmd.as_str() {
        "setup" => setup().map(|_| ()),
        "env" => {
            let venv = setup()?;
            for (k, v) in venv.env_vars() {
                println!("export {}={}", k, v.to_string_lossy());
            }
            Ok(())
        }
        "test" => {
            let venv = setup()?;
            let mut c = venv.cargo();
            c.args(["test", "--workspace", "--release"]).args(rest);
            status(c, "cargo test")
        }
        "lemo" => {
            let venv = setup()?;
            let rest: Vec<&String> = rest.iter().skip_while(|a| a.as_str() == "--").collect();
            run_lemo(&venv, &rest)
        }
        "bench" => {
            let venv = setup()?;
            match rest.first().map(String::as_str) {
                Some("body") => {
                    let bin = build_lemo(&venv)?;
                    let mut args: Vec<String> = vec!["--lemo".into(), bin.display().to_string()];
                    args.extend(rest[1..].iter().cloned());
                    python_script(&venv, "crates/lemo-body/bench/bench_body.py", &args)
                }
                Some("metrics") => python_script(&venv, "crates/lemo-metrics/bench/bench_pskl.py", &rest[1..]),
                Some("scene") => {
                    let mut c = venv.cargo();
                    c.args(["build", "--release", "-p", "lemo-scene", "--example", "bench_scene"]);
                    status(c, "cargo build --example bench_scene")?;
                    let bin = repo_root().join("target/release/examples/bench_scene");
                    let mut args: Vec<String> = vec!["--bin".into(), bin.display().to_string()];
                    args.extend(rest[1..].iter().cloned());
                    python_script(&venv, "crates/lemo-scene/bench/bench_scene.py", &args)
                }
                Some("motion") => cargo_example(&venv, "lemo-motion", "bench_repr", &rest[1..]),
                Some("prior") => cargo_example(&venv, "lemo-prior", "bench_prior", &rest[1..]),
                Some("fit") => cargo_example(&venv, "lemo-fit", "bench_stage2", &rest[1..]),
                other => Err(format!("unknown benchmark {other:?}; available: body, metrics, scene, motion, prior, fit")),
            }
        }
        "train" => {
            let venv = setup()?;
            let Some(kind) = rest.first().filter(|k| ["smooth", "infill", "pose"].contains(&k.as_str())) else {
                return Err("usage: cargo xtask train smooth|infill|pose [--data D.npz] [--out runs/NAME] [ARGS of `lemo prior train`]".into());
            };
            let mut args: Vec<String> = rest.to_vec();
            let out = match args.iter().position(|a| a == "--out") {
                Some(i) => args.get(i + 1).cloned().ok_or("train: --out needs a folder")?,
                None => {
                    let o = format!("runs/{kind}");
                    args.extend(["--out".to_string(), o.clone()]);
                    o
                }
            };
            if !args.iter().any(|a| a == "--data") {
                // the shipped CMU clips on the Anny body
                let data = format!("{out}/data.npz");
                let mut ds: Vec<String> = vec!["prior".into(), "dataset".into(), kind.clone(), "--model".into(), "fixtures/anny/anny_smplx55_tpose.npz".into()];
                if kind != "pose" {
                    let markers = if kind == "smooth" { "fixtures/anny/SSM2_withhand.json" } else { "fixtures/anny/SSM2.json" };
                    ds.extend(["--markers".to_string(), markers.to_string()]);
                }
                // few shipped clips: overlapping training clips every 20 frames (issue 4 recipe)
                let stride = if kind == "pose" { "120" } else { "20" };
                ds.extend(["--stride".to_string(), stride.to_string()]);
                ds.extend(["--out".to_string(), data.clone(), "--motion".to_string()]);
                let mut motions: Vec<String> = fs::read_dir(repo_root().join("fixtures/motion"))
                    .map_err(|e| format!("reading fixtures/motion: {e}"))?
                    .flatten()
                    .map(|e| e.path())
                    .filter(|p| p.extension().is_some_and(|x| x == "npz"))
                    .map(|p| p.display().to_string())
                    .collect();
                motions.sort();
                ds.extend(motions);
                let ds_refs: Vec<&String> = ds.iter().collect();
                run_lemo(&venv, &ds_refs)?;
                args.extend(["--data".to_string(), data]);
                // the default recipes for the few shipped clips (47 overlapping training clips),
                // each <= 10 min on 2 cores; the weights in fixtures/priors were made by them
                // (docs/priors.md)
                let masks = lemo_data().join("mask_markers").display().to_string();
                let recipe: Vec<(&str, String)> = match kind.as_str() {
                    "pose" => vec![("--batch-size", "128".into()), ("--epochs", "300".into())],
                    "infill" => vec![
                        ("--batch-size", "5".into()),
                        ("--epochs", "45".into()),
                        ("--lr", "1e-3".into()),
                        ("--random-mask-epochs", "10".into()),
                        ("--masks", masks),
                    ],
                    _ => vec![("--batch-size", "10".into()), ("--epochs", "12".into()), ("--lr", "1e-3".into())],
                };
                for (flag, value) in recipe {
                    if !args.iter().any(|a| a == flag) {
                        args.extend([flag.to_string(), value]);
                    }
                }
            }
            let mut full: Vec<String> = vec!["prior".into(), "train".into()];
            full.extend(args);
            let refs: Vec<&String> = full.iter().collect();
            run_lemo(&venv, &refs)
        }
        "fit" => {
            let venv = setup()?;
            fit_demo(&venv, rest)
        }
        "convert-model" => {
            let [input, output] = rest else {
                return Err("usage: cargo xtask convert-model IN.pkl OUT.npz".into());
            };
            let venv = setup()?;
            python_script(&venv, "xtask/py/convert_model.py", &[input.clone(), output.clone()])
        }
        "convert-weights" => {
            let [input, output] = rest else {
                return Err("usage: cargo xtask convert-weights IN.pkl OUT.safetensors".into());
            };
            let venv = setup()?;
            python_script(&venv, "crates/lemo-prior/py/convert_weights.py", &[input.clone(), output.clone()])
        }
        "convert-prox" => {
            if rest.is_empty() {
                return Err("usage: cargo xtask convert-prox DIR [--force]".into());
            }
            let venv = setup()?;
            python_script(&venv, "crates/lemo-scene/py/convert_prox.py", rest)
        }
        "help" | "--help" | "-h" => {
            print!("{USAGE}");
            Ok(())
        }
        other => {
            eprint!("{USAGE}");
            Err(format!("unknown command `{other}`"))
        }
    }
}

/// The set-up venv and the environment derived from it.
struct Venv {
    dir: PathBuf,
}

impl Venv {
    fn python(&self) -> PathBuf {
        self.dir.join("bin/python")
    }

    fn site_packages(&self) -> Result<PathBuf, String> {
        let lib = self.dir.join("lib");
        let entries = fs::read_dir(&lib).map_err(|e| format!("reading {}: {e}", lib.display()))?;
        for entry in entries.flatten() {
            let p = entry.path().join("site-packages");
            if entry.file_name().to_string_lossy().starts_with("python") && p.is_dir() {
                return Ok(p);
            }
        }
        Err(format!("no python*/site-packages under {}", lib.display()))
    }

    fn libtorch(&self) -> PathBuf {
        // `site_packages` has been checked by `setup` before any Venv is handed out.
        self.site_packages().unwrap_or_default().join("torch")
    }

    /// Variables for building and running the Rust crates. They are kept byte-for-byte stable,
    /// because a change rebuilds torch-sys.
    fn env_vars(&self) -> Vec<(&'static str, OsString)> {
        vec![
            ("LIBTORCH", self.libtorch().into_os_string()),
            ("LEMO_PYTHON", self.python().into_os_string()),
        ]
    }

    fn cargo(&self) -> Command {
        let mut c = Command::new(env::var_os("CARGO").unwrap_or_else(|| "cargo".into()));
        c.current_dir(repo_root());
        for (k, v) in self.env_vars() {
            c.env(k, v);
        }
        // torch-sys would otherwise try to find a Python torch on its own.
        c.env_remove("LIBTORCH_USE_PYTORCH");
        c
    }
}

/// LEMO's MIT data files: `$LEMO_DATA`, else `../shared/data/lemo` beside the checkout.
fn lemo_data() -> PathBuf {
    env::var_os("LEMO_DATA").map(PathBuf::from).unwrap_or_else(|| repo_root().join("../shared/data/lemo"))
}

/// `cargo xtask fit`: the end-to-end demo on shipped data.
fn fit_demo(venv: &Venv, args: &[String]) -> Result<(), String> {
    let (own, extra): (&[String], &[String]) = match args.iter().position(|a| a == "--") {
        Some(i) => (&args[..i], &args[i + 1..]),
        None => (args, &[]),
    };
    let mut out = "out/demo".to_string();
    let mut motion = "fixtures/motion/cmu_131_02_walk.npz".to_string();
    let mut scene = "counter".to_string();
    let mut frames = "150".to_string();
    let viz = own.iter().any(|a| a == "--viz");
    let own: Vec<&String> = own.iter().filter(|a| a.as_str() != "--viz").collect();
    let mut it = own.into_iter();
    while let Some(flag) = it.next() {
        let value = it.next().ok_or_else(|| format!("fit: {flag} needs a value"))?.clone();
        match flag.as_str() {
            "--out" => out = value,
            "--motion" => motion = value,
            "--scene" => scene = value,
            "--frames" => frames = value,
            other => return Err(format!("fit: unknown option {other} (options of `lemo fit` go after `--`)")),
        }
    }
    let data = lemo_data();
    let smooth = data.join("weights/smooth_prior/Enc_last_model.npz");
    if !smooth.exists() {
        return Err(format!("{} not found: the demo uses LEMO's smoothness-prior weights from ../shared/data/lemo (or set LEMO_DATA)", smooth.display()));
    }
    let root = repo_root();
    let out_dir = root.join(&out);
    let rec_base = out_dir.join("recording");
    if rec_base.exists() {
        fs::remove_dir_all(&rec_base).map_err(|e| format!("removing {}: {e}", rec_base.display()))?;
    }
    let s = |x: &str| x.to_string();
    let p = |x: PathBuf| x.display().to_string();
    let synth = vec![
        s("synth"), s("--motion"), p(root.join(&motion)), s("--model"), s("fixtures/anny/anny_smplx55_tpose.npz"),
        s("--scene"), scene, s("--markers"), s("fixtures/anny/SSM2.json"), s("--max-frames"), frames,
        s("--keypoint-noise"), s("4"), s("--out"), p(rec_base.clone()),
    ];
    let recordings = rec_base.join("recordings");
    let synth_refs: Vec<&String> = synth.iter().collect();
    let bin = if viz { build_lemo_with(venv, &["--features", "viz"])? } else { build_lemo(venv)? };
    let mut c = Command::new(&bin);
    c.current_dir(&root).args(&synth_refs);
    status(c, "lemo synth")?;
    let rec = fs::read_dir(&recordings)
        .map_err(|e| format!("reading {}: {e}", recordings.display()))?
        .flatten()
        .map(|e| e.path())
        .find(|p| p.is_dir())
        .ok_or_else(|| format!("lemo synth wrote no recording under {}", recordings.display()))?;
    let mut fit = vec![
        s("fit"), s("--recording"), p(rec), s("--model"), s("fixtures/anny/anny_smplx55_tpose.npz"),
        s("--preset"), s("demo"), s("--smooth-weights"), p(smooth),
        s("--smooth-stats"), p(data.join("preprocess_stats/preprocess_stats_smooth_withHand_global_markers.npz")),
        s("--pose-prior"), s("fixtures/priors/pose_prior.safetensors"),
        s("--infill-weights"), s("fixtures/priors/infill_prior.safetensors"),
        s("--infill-stats"), s("fixtures/priors/infill_prior_stats.npz"),
        s("--out"), p(out_dir.clone()),
    ];
    if viz {
        fit.extend([s("--rrd"), p(out_dir.join("fit.rrd"))]);
    }
    fit.extend(extra.iter().cloned());
    let mut c = Command::new(&bin);
    c.current_dir(&root).args(&fit);
    status(c, "lemo fit")?;
    eprintln!("xtask: the demo's results are in {} (report.md, metrics.json, fit.npz)", out_dir.display());
    Ok(())
}

fn repo_root() -> PathBuf {
    let manifest = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    manifest.parent().map(Path::to_path_buf).unwrap_or(manifest)
}

/// `$LEMO_CACHE_DIR`, else `$XDG_CACHE_HOME/lemo`, else `~/.cache/lemo`: one per user, shared by
/// every clone and CI run.
fn cache_dir() -> Result<PathBuf, String> {
    if let Some(d) = env::var_os("LEMO_CACHE_DIR") {
        return Ok(PathBuf::from(d));
    }
    if let Some(d) = env::var_os("XDG_CACHE_HOME").filter(|d| !d.is_empty()) {
        return Ok(PathBuf::from(d).join("lemo"));
    }
    let home = env::var_os("HOME").ok_or("neither LEMO_CACHE_DIR, XDG_CACHE_HOME nor HOME is set")?;
    Ok(PathBuf::from(home).join(".cache/lemo"))
}

fn setup() -> Result<Venv, String> {
    let dir = cache_dir()?.join("venv");
    let venv = Venv { dir };
    let stamp = venv.dir.join("lemo-setup.txt");
    let wanted = REQUIREMENTS.join("\n") + "\n";
    if fs::read_to_string(&stamp).ok().as_deref() == Some(wanted.as_str()) && venv.python().exists() {
        venv.site_packages()?;
        return Ok(venv);
    }
    eprintln!("xtask: setting up the libtorch/Python venv at {} (one time, ~1 GB download)", venv.dir.display());
    if !venv.python().exists() {
        fs::create_dir_all(&venv.dir).map_err(|e| format!("creating {}: {e}", venv.dir.display()))?;
        let python = find_system_python()?;
        let mut c = Command::new(&python);
        c.args(["-m", "venv"]).arg(&venv.dir);
        status(c, "python -m venv")?;
    }
    let mut c = Command::new(venv.python());
    c.args(["-m", "pip", "install", "--no-deps", "--disable-pip-version-check", "-q"]);
    c.args(REQUIREMENTS);
    status(c, "pip install")?;
    let mut c = Command::new(venv.python());
    c.args(["-c", "import torch, numpy, smplx; assert torch.__version__.startswith('2.13.0'), torch.__version__"]);
    status(c, "checking the venv (import torch, numpy, smplx)")?;
    venv.site_packages()?;
    let tmp = stamp.with_extension("tmp");
    fs::write(&tmp, &wanted).map_err(|e| format!("writing {}: {e}", tmp.display()))?;
    fs::rename(&tmp, &stamp).map_err(|e| format!("writing {}: {e}", stamp.display()))?;
    Ok(venv)
}

fn find_system_python() -> Result<PathBuf, String> {
    for name in ["python3.11", "python3", "python"] {
        let ok = Command::new(name)
            .args(["-c", "import sys, venv; assert sys.version_info >= (3, 10)"])
            .status()
            .map(|s| s.success())
            .unwrap_or(false);
        if ok {
            return Ok(PathBuf::from(name));
        }
    }
    Err("no Python >= 3.10 with the venv module found on PATH".into())
}

fn status(mut c: Command, what: &str) -> Result<(), String> {
    let st = c.status().map_err(|e| format!("{what}: could not start: {e}"))?;
    if st.success() { Ok(()) } else { Err(format!("{what} failed ({st})")) }
}

fn build_lemo(venv: &Venv) -> Result<PathBuf, String> {
    build_lemo_with(venv, &[])
}

fn build_lemo_with(venv: &Venv, extra: &[&str]) -> Result<PathBuf, String> {
    let mut c = venv.cargo();
    c.args(["build", "--release", "-p", "lemo", "--bin", "lemo"]).args(extra);
    status(c, "cargo build -p lemo")?;
    Ok(repo_root().join("target/release/lemo"))
}

fn run_lemo(venv: &Venv, args: &[&String]) -> Result<(), String> {
    let bin = build_lemo(venv)?;
    let mut c = Command::new(bin);
    c.args(args);
    status(c, "lemo")
}

/// Builds and runs a crate's example (release) with the set-up environment.
fn cargo_example(venv: &Venv, package: &str, example: &str, args: &[String]) -> Result<(), String> {
    let mut c = venv.cargo();
    c.args(["run", "--release", "-p", package, "--example", example, "--"]).args(args);
    status(c, &format!("cargo run --example {example}"))
}

/// Runs one of the project's Python scripts (path relative to the repository root) with the
/// venv's interpreter and the same environment as the cargo commands.
fn python_script(venv: &Venv, script: &str, args: &[String]) -> Result<(), String> {
    let mut c = Command::new(venv.python());
    c.current_dir(repo_root()).arg(repo_root().join(script)).args(args);
    for (k, v) in venv.env_vars() {
        c.env(k, v);
    }
    c.env_remove("LIBTORCH_USE_PYTORCH");
    status(c, script)
}
