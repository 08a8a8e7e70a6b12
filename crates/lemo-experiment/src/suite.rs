//! A benchmark suite: one versioned TOML file (`suites/quick.toml`, `suites/full.toml`) naming the
//! split, the fitting preset, the methods, the assets, the PSKL reference set, the synthesis
//! settings and the recordings. Relative paths are relative to the suite file. Unknown keys are
//! refused; so are recordings of a motion the priors are trained on.

use std::path::{Path, PathBuf};

use lemo_fit::{AssetPaths, FitConfig, Preset};
use serde::{Deserialize, Serialize};

use crate::error::{Result, suite_err};
use crate::method::Method;
use crate::split::{Side, Split};

/// The suite file format's version.
pub const SUITE_VERSION: u32 = 1;

/// The body model and the priors the methods fit with.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AssetsSpec {
    pub model: PathBuf,
    /// The folder of the model's vertex sets (markers, feet, contact parts).
    pub body_assets: PathBuf,
    /// The 67 `SSM2` markers: the occlusion masks and PSKL-M.
    pub markers: PathBuf,
    pub smooth_weights: Vec<PathBuf>,
    pub smooth_stats: PathBuf,
    pub pose_prior: Option<PathBuf>,
    pub infill_weights: PathBuf,
    pub infill_stats: PathBuf,
    /// The folder of the regression denoisers' weights (`holden.safetensors`, `kim.safetensors`,
    /// `wang.safetensors`, as `cargo xtask train holden|kim|wang` writes them); needed only by the
    /// methods `holden`, `kim` and `wang`.
    #[serde(default)]
    pub denoisers: Option<PathBuf>,
}

/// The reference motion set of PSKL (the paper: AMASS): motion files posed on the suite's model,
/// cut into non-overlapping clips of `clip_frames` (30 fps), as are the fitted motions.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ReferenceSpec {
    pub motions: Vec<PathBuf>,
    pub clip_frames: usize,
}

/// Settings of every synthetic recording (`lemo synth`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SynthSpec {
    pub keypoint_noise_px: f64,
    pub sdf_dim: usize,
}

/// One recording: a test motion's frames `start_frame..start_frame + frames` (30 fps), optionally
/// mirrored, in a synthetic scene, with a seed, and detection dropout as its occlusion level
/// beyond the scene's own.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RecordingSpec {
    /// A short name (letters, digits, `-`), unique in the suite.
    pub id: String,
    /// A `test` motion of the split, by file name.
    pub motion: String,
    /// One of `lemo_scene::scenes::SCENE_NAMES`.
    pub scene: String,
    #[serde(default)]
    pub start_frame: usize,
    pub frames: usize,
    #[serde(default)]
    pub mirror: bool,
    pub seed: u64,
    /// Probability that a visible keypoint is dropped (default: `lemo synth`'s, 0.02).
    #[serde(default)]
    pub keypoint_dropout: Option<f64>,
    /// Probability that a whole frame has no detection (default: `lemo synth`'s, 0.02).
    #[serde(default)]
    pub frame_dropout: Option<f64>,
    /// The camera's distance behind the area the person covers, metres (default: `lemo
    /// synth`'s, 2.8): closer for motions that walk away beyond the depth sensor's range.
    #[serde(default)]
    pub camera_back_m: Option<f64>,
}

/// The file as written.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SuiteFile {
    pub version: u32,
    pub name: String,
    #[serde(default)]
    pub description: String,
    /// The split file of the motions (`fixtures/motion/split.txt`).
    pub split: PathBuf,
    /// A `lemo fit` preset name (`demo`, `lemo`, `lemo-fast`), or a configuration file with `config`.
    pub preset: String,
    #[serde(default)]
    pub config: Option<PathBuf>,
    /// The methods run when none are asked for.
    pub methods: Vec<String>,
    pub assets: AssetsSpec,
    pub reference: ReferenceSpec,
    pub synth: SynthSpec,
    #[serde(rename = "recording")]
    pub recordings: Vec<RecordingSpec>,
}

/// A loaded, checked suite with absolute paths.
#[derive(Clone, Debug)]
pub struct Suite {
    pub path: PathBuf,
    pub file: SuiteFile,
    pub split: Split,
    pub methods: Vec<Method>,
    pub config: FitConfig,
    pub assets: AssetPaths,
    /// The SSM2 marker set file.
    pub markers: PathBuf,
    pub reference: Vec<PathBuf>,
    /// The folder of the denoisers' weights.
    pub denoisers: Option<PathBuf>,
    /// FNV-1a of the suite's canonical JSON: results of another suite are never mixed in.
    pub hash: String,
}

impl Suite {
    /// Reads and checks a suite file.
    pub fn load(path: &Path) -> Result<Suite> {
        let text = std::fs::read_to_string(path)
            .map_err(|e| suite_err(path, format!("reading the suite: {e}")))?;
        Suite::from_toml(&text, path)
    }

    /// [`Suite::load`] from text (`path` resolves relative paths and names errors).
    pub fn from_toml(text: &str, path: &Path) -> Result<Suite> {
        let file: SuiteFile = toml::from_str(text).map_err(|e| suite_err(path, e.to_string()))?;
        if file.version != SUITE_VERSION {
            return Err(suite_err(
                path,
                format!(
                    "version {}: this program reads version {SUITE_VERSION}",
                    file.version
                ),
            ));
        }
        let dir = path.parent().unwrap_or(Path::new("."));
        let abs = |p: &Path| dir.join(p);
        let split = Split::load(&abs(&file.split))?;
        let methods = file
            .methods
            .iter()
            .map(|m| m.parse::<Method>())
            .collect::<Result<Vec<_>>>()
            .map_err(|e| suite_err(path, format!("methods: {e}")))?;
        let config = match &file.config {
            Some(c) => FitConfig::load(&abs(c))?,
            None => Preset::from_name(&file.preset)
                .ok_or_else(|| {
                    suite_err(
                        path,
                        format!(
                            "preset `{}`: expected one of {:?}",
                            file.preset,
                            Preset::ALL.map(Preset::name)
                        ),
                    )
                })?
                .config()?,
        };
        let a = &file.assets;
        let assets = AssetPaths {
            model: abs(&a.model),
            body_assets: abs(&a.body_assets),
            smooth_weights: a.smooth_weights.iter().map(|p| abs(p)).collect(),
            smooth_stats: abs(&a.smooth_stats),
            pose_prior: a.pose_prior.as_deref().map(abs),
            infill_weights: Some(abs(&a.infill_weights)),
            infill_stats: Some(abs(&a.infill_stats)),
        };
        let reference: Vec<PathBuf> = file.reference.motions.iter().map(|p| abs(p)).collect();
        let hash =
            lemo_fit::output::fnv1a64(serde_json::to_string(&file).unwrap_or_default().as_bytes());
        let suite = Suite {
            path: path.to_path_buf(),
            markers: abs(&a.markers),
            denoisers: a.denoisers.as_deref().map(abs),
            file,
            split,
            methods,
            config,
            assets,
            reference,
            hash,
        };
        suite.check()?;
        Ok(suite)
    }

    /// The weight file of a denoiser (`<denoisers>/<kind>.safetensors`).
    pub fn denoiser_weights(&self, kind: lemo_denoise::nets::DenoiserKind) -> Result<PathBuf> {
        let dir = self.denoisers.as_ref().ok_or_else(|| {
            suite_err(
                &self.path,
                format!("the method `{kind}` needs `denoisers` (a folder of weights) in [assets]"),
            )
        })?;
        let path = dir.join(format!("{}.safetensors", kind.name()));
        if !path.is_file() {
            return Err(suite_err(
                &self.path,
                format!(
                    "{} does not exist (train it: cargo xtask train {})",
                    path.display(),
                    kind.name()
                ),
            ));
        }
        Ok(path)
    }

    /// The motion file of a recording.
    pub fn motion_path(&self, r: &RecordingSpec) -> PathBuf {
        self.split.folder().join(&r.motion)
    }

    fn check(&self) -> Result<()> {
        let p = &self.path;
        let a = &self.assets;
        let mut files: Vec<&Path> = vec![&a.model, &a.smooth_stats, &self.markers];
        files.extend(a.smooth_weights.iter().map(PathBuf::as_path));
        files.extend(a.pose_prior.as_deref());
        files.extend(a.infill_weights.as_deref());
        files.extend(a.infill_stats.as_deref());
        files.extend(self.reference.iter().map(PathBuf::as_path));
        if let Some(f) = files.iter().find(|f| !f.is_file()) {
            return Err(suite_err(p, format!("{} does not exist", f.display())));
        }
        if self.reference.is_empty() || self.file.reference.clip_frames < 3 {
            return Err(suite_err(
                p,
                "reference: give motions and clip_frames >= 3 (PSKL needs accelerations)",
            ));
        }
        if self.file.recordings.is_empty() {
            return Err(suite_err(p, "no [[recording]]"));
        }
        for (i, r) in self.file.recordings.iter().enumerate() {
            self.check_recording(i, r)?;
        }
        Ok(())
    }

    fn check_recording(&self, i: usize, r: &RecordingSpec) -> Result<()> {
        let bad = |m: String| suite_err(&self.path, format!("recording `{}`: {m}", r.id));
        let id_ok = !r.id.is_empty()
            && r.id.len() <= 64
            && r.id.chars().all(|c| c.is_ascii_alphanumeric() || c == '-');
        if !id_ok {
            return Err(bad("the id must be 1 to 64 letters, digits or `-`".into()));
        }
        if self.file.recordings[..i].iter().any(|o| o.id == r.id) {
            return Err(bad("the id is used twice".into()));
        }
        match self.split.side(&r.motion) {
            Some(Side::Test) => {}
            Some(Side::Train) => {
                return Err(bad(format!(
                    "`{}` is a training motion of the priors ({}): a suite records test motions only",
                    r.motion,
                    self.split.path.display()
                )));
            }
            None => {
                return Err(bad(format!(
                    "`{}` is not in {}",
                    r.motion,
                    self.split.path.display()
                )));
            }
        }
        if !lemo_scene::scenes::SCENE_NAMES.contains(&r.scene.as_str()) {
            return Err(bad(format!(
                "scene `{}`: expected one of {}",
                r.scene,
                lemo_scene::scenes::SCENE_NAMES.join(", ")
            )));
        }
        let min = lemo_fit::config::MIN_WINDOW_FRAMES.max(self.file.reference.clip_frames);
        if r.frames < min {
            return Err(bad(format!(
                "{} frames: at least {min} (the temporal stages' window and the PSKL clip)",
                r.frames
            )));
        }
        for (name, v) in [
            ("keypoint_dropout", r.keypoint_dropout),
            ("frame_dropout", r.frame_dropout),
        ] {
            if let Some(v) = v
                && !(0.0..1.0).contains(&v)
            {
                return Err(bad(format!("{name} {v}: expected 0 <= p < 1")));
            }
        }
        if let Some(b) = r.camera_back_m
            && !lemo_synth::camera_back_m_accepted(b)
        {
            return Err(bad(format!(
                "camera_back_m {b}: expected {}..={} m",
                lemo_synth::MIN_CAMERA_BACK_M,
                lemo_synth::MAX_CAMERA_BACK_M
            )));
        }
        let m = lemo_motion::amass::read_amass(&self.motion_path(r))?;
        let n = lemo_motion::clips::to_fps(&m, 30.0)?.num_frames();
        if r.start_frame + r.frames > n {
            return Err(bad(format!(
                "frames {}..{}: {} has {n} frames at 30 fps",
                r.start_frame,
                r.start_frame + r.frames,
                r.motion
            )));
        }
        Ok(())
    }
}
