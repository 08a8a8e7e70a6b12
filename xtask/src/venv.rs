//! The set-up environment: a Python venv at a fixed per-user cache path holding PyPI's torch wheel
//! (whose bundled libtorch the Rust crates link against), numpy and `smplx`.

use std::env;
use std::ffi::OsString;
use std::fs;
use std::path::{Path, PathBuf};
use std::process::Command;

use crate::{repo_root, status};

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

/// The set-up venv and the environment derived from it.
pub struct Venv {
    dir: PathBuf,
}

impl Venv {
    pub fn python(&self) -> PathBuf {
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
    pub fn env_vars(&self) -> Vec<(&'static str, OsString)> {
        vec![
            ("LIBTORCH", self.libtorch().into_os_string()),
            ("LEMO_PYTHON", self.python().into_os_string()),
        ]
    }

    /// `cargo` in the repository with the environment.
    pub fn cargo(&self) -> Command {
        let mut c = Command::new(env::var_os("CARGO").unwrap_or_else(|| "cargo".into()));
        c.current_dir(repo_root());
        self.apply(&mut c);
        c
    }

    /// Sets the environment on `c` (torch-sys would otherwise try to find a Python torch on its
    /// own).
    pub fn apply(&self, c: &mut Command) {
        for (k, v) in self.env_vars() {
            c.env(k, v);
        }
        c.env_remove("LIBTORCH_USE_PYTORCH");
    }

    /// Runs one of the project's Python scripts (path relative to the repository root).
    pub fn python_script(&self, script: &str, args: &[String]) -> Result<(), String> {
        let mut c = Command::new(self.python());
        c.current_dir(repo_root())
            .arg(repo_root().join(script))
            .args(args);
        self.apply(&mut c);
        status(c, script)
    }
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
    let home =
        env::var_os("HOME").ok_or("neither LEMO_CACHE_DIR, XDG_CACHE_HOME nor HOME is set")?;
    Ok(PathBuf::from(home).join(".cache/lemo"))
}

/// Creates or checks the venv (idempotent: a stamp file lists what was installed).
pub fn setup() -> Result<Venv, String> {
    let venv = Venv {
        dir: cache_dir()?.join("venv"),
    };
    let stamp = venv.dir.join("lemo-setup.txt");
    let wanted = REQUIREMENTS.join("\n") + "\n";
    if fs::read_to_string(&stamp).ok().as_deref() == Some(wanted.as_str()) && venv.python().exists()
    {
        venv.site_packages()?;
        return Ok(venv);
    }
    eprintln!(
        "xtask: setting up the libtorch/Python venv at {} (one time, ~1 GB download)",
        venv.dir.display()
    );
    if !venv.python().exists() {
        fs::create_dir_all(&venv.dir)
            .map_err(|e| format!("creating {}: {e}", venv.dir.display()))?;
        let mut c = Command::new(find_system_python()?);
        c.args(["-m", "venv"]).arg(&venv.dir);
        status(c, "python -m venv")?;
    }
    let mut c = Command::new(venv.python());
    c.args([
        "-m",
        "pip",
        "install",
        "--no-deps",
        "--disable-pip-version-check",
        "-q",
    ]);
    c.args(REQUIREMENTS);
    status(c, "pip install")?;
    let mut c = Command::new(venv.python());
    c.args(["-c", "import torch, numpy, smplx; assert torch.__version__.startswith('2.13.0'), torch.__version__"]);
    status(c, "checking the venv (import torch, numpy, smplx)")?;
    venv.site_packages()?;
    write_stamp(&stamp, &wanted)?;
    Ok(venv)
}

fn write_stamp(stamp: &Path, wanted: &str) -> Result<(), String> {
    let tmp = stamp.with_extension("tmp");
    fs::write(&tmp, wanted).map_err(|e| format!("writing {}: {e}", tmp.display()))?;
    fs::rename(&tmp, stamp).map_err(|e| format!("writing {}: {e}", stamp.display()))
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
