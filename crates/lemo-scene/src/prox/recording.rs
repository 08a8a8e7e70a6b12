//! A PROX recording folder (docs/method.md §2.1).
//!
//! `<BASE>/recordings/<Scene>_<Subject>_<Seq>/` plus, relative to `<BASE>`:
//! `keypoints/<rec>/<stem>_keypoints.json`, `calibration/Color.json` (and `IR.json`),
//! `cam2world/<Scene>.json`,
//! `scenes/<Scene>.ply`, `scenes_sdf/<Scene>.json` + `<Scene>_sdf.npy` (PROX's own `sdf/` is
//! accepted too), `PROXD/<rec>/results/<stem>/000.npz` (PROX-D fits converted from `000.pkl`),
//! `mask_markers/<rec>/mask_markers.npy` (`[T, 67]`, 1 = visible). Kinect images:
//! `recordings/<rec>/Depth/<stem>.png` (16-bit depth) and `BodyIndexColor/<stem>.png` (person
//! mask on the colour image), see [`crate::prox::images`]. Synthetic recordings add
//! `ground_truth/<rec>/motion.npz`.
//!
//! Frames are the stems of `recordings/<rec>/Color/*.jpg` (or `.png`) in lexicographic order; when
//! there are no colour images (synthetic recordings), the depth images, then the PROX-D result
//! folders, then the keypoint files, give the frame list.

use std::path::{Path, PathBuf};

use lemo_body::MarkerMask;

use crate::mesh::{MeshReport, TriMesh};
use crate::prox::camera::{CamToWorld, Intrinsics};
use crate::prox::fits::ProxFit;
use crate::prox::images::{DepthImage, PersonMask};
use crate::prox::kinect::{KinectCalibration, Sensor};
use crate::prox::openpose::{KeypointFrame, read_keypoints};
use crate::prox::scan::{PersonScan, PersonScanner};
use crate::sdf::SdfGrid;
use crate::{Result, SceneError};

/// Number of SSM2 markers in the occlusion masks.
pub const NUM_MASK_MARKERS: usize = 67;

/// Paths of one recording in the PROX layout.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct ProxLayout {
    pub base: PathBuf,
    /// Recording name, e.g. `N3OpenArea_00157_01`.
    pub name: String,
    /// Scene name: the part of `name` before the first `_`.
    pub scene: String,
}

impl ProxLayout {
    pub fn new(base: &Path, name: &str) -> Result<ProxLayout> {
        let scene = name.split('_').next().unwrap_or("").to_string();
        if scene.is_empty() || name.contains('/') {
            return Err(crate::invalid(
                "PROX recording name",
                format!("`{name}` is not of the form <Scene>_<Subject>_<Seq>"),
            ));
        }
        Ok(ProxLayout {
            base: base.to_path_buf(),
            name: name.to_string(),
            scene,
        })
    }

    /// From `<BASE>/recordings/<rec>`.
    pub fn from_recording_dir(dir: &Path) -> Result<ProxLayout> {
        let name = dir
            .file_name()
            .and_then(|n| n.to_str())
            .ok_or_else(|| crate::invalid(dir.display().to_string(), "no recording name"))?;
        let parent = dir
            .parent()
            .filter(|p| p.file_name().is_some_and(|n| n == "recordings"))
            .ok_or_else(|| {
                crate::invalid(
                    dir.display().to_string(),
                    "a PROX recording folder must be <BASE>/recordings/<Scene>_<Subject>_<Seq>",
                )
            })?;
        let base = parent
            .parent()
            .map_or_else(|| PathBuf::from("."), Path::to_path_buf);
        Self::new(&base, name)
    }

    pub fn recording_dir(&self) -> PathBuf {
        self.base.join("recordings").join(&self.name)
    }
    pub fn color_dir(&self) -> PathBuf {
        self.recording_dir().join("Color")
    }
    /// `Color/<stem>.png` (the name `lemo synth` writes; PROX's own frames are `.jpg`).
    pub fn color_png(&self, stem: &str) -> PathBuf {
        self.color_dir().join(format!("{stem}.png"))
    }
    pub fn depth_dir(&self) -> PathBuf {
        self.recording_dir().join("Depth")
    }
    pub fn depth_file(&self, stem: &str) -> PathBuf {
        self.depth_dir().join(format!("{stem}.png"))
    }
    /// `BodyIndexColor/`: person masks on the colour image.
    pub fn person_mask_dir(&self) -> PathBuf {
        self.recording_dir().join("BodyIndexColor")
    }
    pub fn person_mask_file(&self, stem: &str) -> PathBuf {
        self.person_mask_dir().join(format!("{stem}.png"))
    }
    pub fn keypoints_dir(&self) -> PathBuf {
        self.base.join("keypoints").join(&self.name)
    }
    pub fn keypoint_file(&self, stem: &str) -> PathBuf {
        self.keypoints_dir().join(format!("{stem}_keypoints.json"))
    }
    /// `calibration/`.
    pub fn calibration_dir(&self) -> PathBuf {
        self.base.join("calibration")
    }
    /// `calibration/Color.json`.
    pub fn calibration(&self) -> PathBuf {
        self.calibration_dir().join(Sensor::Color.file_name())
    }
    /// `calibration/IR.json`.
    pub fn ir_calibration(&self) -> PathBuf {
        self.calibration_dir().join(Sensor::Ir.file_name())
    }
    pub fn cam2world(&self) -> PathBuf {
        self.base
            .join("cam2world")
            .join(format!("{}.json", self.scene))
    }
    pub fn scene_mesh(&self) -> PathBuf {
        self.base.join("scenes").join(format!("{}.ply", self.scene))
    }
    /// `scenes_sdf/` (LEMO) when it holds the scene, else `sdf/` (PROX) when that does.
    pub fn sdf_dir(&self) -> PathBuf {
        let lemo = self.base.join("scenes_sdf");
        let prox = self.base.join("sdf");
        if !lemo.join(format!("{}.json", self.scene)).exists()
            && prox.join(format!("{}.json", self.scene)).exists()
        {
            prox
        } else {
            lemo
        }
    }
    pub fn fits_dir(&self) -> PathBuf {
        self.base.join("PROXD").join(&self.name).join("results")
    }
    pub fn fit_file(&self, stem: &str) -> PathBuf {
        self.fits_dir().join(stem).join("000.npz")
    }
    pub fn mask_markers(&self) -> PathBuf {
        self.base
            .join("mask_markers")
            .join(&self.name)
            .join("mask_markers.npy")
    }
    /// `ground_truth/<rec>/mask_markers.npy`: marker masks derived from the ground truth, for the
    /// evaluation only (a fit never reads them).
    pub fn ground_truth_mask(&self) -> PathBuf {
        self.base
            .join("ground_truth")
            .join(&self.name)
            .join("mask_markers.npy")
    }
    pub fn ground_truth(&self) -> PathBuf {
        self.base
            .join("ground_truth")
            .join(&self.name)
            .join("motion.npz")
    }
}

/// A recording read from disk. Scene mesh and SDF are read on demand (they are large).
#[derive(Clone, Debug)]
pub struct ProxRecording {
    pub layout: ProxLayout,
    pub frames: Vec<String>,
    pub intrinsics: Intrinsics,
    pub cam2world: CamToWorld,
    /// One entry per frame.
    pub keypoints: Vec<KeypointFrame>,
    /// One entry per frame; `None` where the frame has no PROX-D result.
    pub fits: Vec<Option<ProxFit>>,
    pub marker_mask: Option<MarkerMask>,
    /// The Kinect depth images, when the recording has a `Depth/` folder.
    pub depth: Option<KinectDepth>,
    pub warnings: Vec<String>,
}

/// What a recording with a `Depth/` folder holds for building person point clouds.
#[derive(Clone, Debug, PartialEq)]
pub struct KinectDepth {
    /// `calibration/IR.json` and `Color.json`, with the IR rays computed once.
    pub scanner: PersonScanner,
    /// Per frame: whether both `Depth/<stem>.png` and `BodyIndexColor/<stem>.png` exist.
    pub available: Vec<bool>,
}

impl KinectDepth {
    pub fn calibration(&self) -> &KinectCalibration {
        &self.scanner.calibration
    }
}

/// `mask_markers/<rec>/mask_markers.npy` when present: one row per frame, 67 markers.
fn marker_mask(layout: &ProxLayout, frames: usize) -> Result<Option<MarkerMask>> {
    let mask_path = layout.mask_markers();
    if !mask_path.exists() {
        return Ok(None);
    }
    let m = MarkerMask::load(&mask_path)?;
    if m.frames != frames || m.markers != NUM_MASK_MARKERS {
        return Err(SceneError::Field {
            path: mask_path,
            field: "shape".into(),
            message: format!(
                "expected [{frames}, {NUM_MASK_MARKERS}] (one row per frame), got [{}, {}]",
                m.frames, m.markers
            ),
        });
    }
    Ok(Some(m))
}

/// Reads the Kinect calibration and notes which frames have a depth image and a mask, when the
/// recording has a `Depth/` folder; one warning counts the frames without.
fn kinect_depth(
    layout: &ProxLayout,
    frames: &[String],
    warnings: &mut Vec<String>,
) -> Result<Option<KinectDepth>> {
    if !layout.depth_dir().is_dir() {
        return Ok(None);
    }
    let calibration = KinectCalibration::load(&layout.calibration_dir())?;
    let available: Vec<bool> = frames
        .iter()
        .map(|s| layout.depth_file(s).is_file() && layout.person_mask_file(s).is_file())
        .collect();
    let missing = available.iter().filter(|a| !**a).count();
    if missing > 0 {
        warnings.push(format!(
            "{missing} of {} frames have no depth image or person mask ({}/<stem>.png, {}/<stem>.png): no point cloud for them",
            frames.len(),
            layout.depth_dir().display(),
            layout.person_mask_dir().display()
        ));
    }
    Ok(Some(KinectDepth {
        scanner: PersonScanner::new(&calibration),
        available,
    }))
}

fn sorted_stems(dir: &Path, keep: impl Fn(&Path) -> Option<String>) -> Result<Vec<String>> {
    if !dir.is_dir() {
        return Ok(Vec::new());
    }
    let rd = std::fs::read_dir(dir).map_err(|source| SceneError::File {
        path: dir.to_path_buf(),
        source,
    })?;
    let mut out = Vec::new();
    for e in rd {
        let e = e.map_err(|source| SceneError::File {
            path: dir.to_path_buf(),
            source,
        })?;
        if let Some(s) = keep(&e.path()) {
            out.push(s);
        }
    }
    out.sort();
    Ok(out)
}

/// The frame stems: of `Color/*.jpg|png`, else `Depth/*.png`, else the PROX-D result folders,
/// else the keypoint files; lexicographically sorted.
fn frame_stems(layout: &ProxLayout) -> Result<Vec<String>> {
    let image = |exts: &'static [&'static str]| {
        move |p: &Path| {
            let ext = p.extension()?.to_str()?.to_ascii_lowercase();
            exts.contains(&ext.as_str())
                .then(|| p.file_stem()?.to_str().map(str::to_string))?
        }
    };
    let mut frames = sorted_stems(&layout.color_dir(), image(&["jpg", "png"]))?;
    if frames.is_empty() {
        frames = sorted_stems(&layout.depth_dir(), image(&["png"]))?;
    }
    if frames.is_empty() {
        frames = sorted_stems(&layout.fits_dir(), |p| {
            p.is_dir()
                .then(|| p.file_name()?.to_str().map(str::to_string))?
        })?;
    }
    if frames.is_empty() {
        frames = sorted_stems(&layout.keypoints_dir(), |p| {
            p.file_name()?
                .to_str()?
                .strip_suffix("_keypoints.json")
                .map(str::to_string)
        })?;
    }
    if frames.is_empty() {
        return Err(SceneError::Missing {
            path: layout.recording_dir(),
            what: "frames (no Color/*.jpg images, Depth/*.png images, PROXD results or keypoint files)"
                .into(),
        });
    }
    Ok(frames)
}

impl ProxRecording {
    /// Opens `<BASE>/recordings/<rec>`.
    pub fn open(recording_dir: &Path) -> Result<ProxRecording> {
        Self::open_layout(ProxLayout::from_recording_dir(recording_dir)?)
    }

    pub fn open_layout(layout: ProxLayout) -> Result<ProxRecording> {
        let mut warnings = Vec::new();
        let rec_dir = layout.recording_dir();
        if !rec_dir.is_dir() {
            return Err(SceneError::Missing {
                path: rec_dir,
                what: "recording folder".into(),
            });
        }
        let frames = frame_stems(&layout)?;
        let calib = layout.calibration();
        if !calib.exists() {
            return Err(SceneError::Missing {
                path: calib,
                what: "camera calibration (calibration/Color.json)".into(),
            });
        }
        let intrinsics = Intrinsics::load(&calib)?;
        let c2w = layout.cam2world();
        if !c2w.exists() {
            return Err(SceneError::Missing {
                path: c2w,
                what: format!("camera-to-world transform of scene `{}`", layout.scene),
            });
        }
        let cam2world = CamToWorld::load(&c2w)?;
        let mut keypoints = Vec::with_capacity(frames.len());
        let mut fits = Vec::with_capacity(frames.len());
        for stem in &frames {
            let kp = read_keypoints(&layout.keypoint_file(stem))?;
            if let KeypointFrame::Unobserved(why) = &kp
                && why != "no keypoint file"
            {
                warnings.push(format!(
                    "{}: {why}; frame unobserved",
                    layout.keypoint_file(stem).display()
                ));
            }
            keypoints.push(kp);
            let npz = layout.fit_file(stem);
            if npz.exists() {
                fits.push(Some(ProxFit::load(&npz)?));
            } else if npz.with_extension("pkl").exists() {
                return Err(SceneError::Missing {
                    path: npz,
                    what: format!(
                        "converted PROX-D fit (only 000.pkl exists: run `cargo xtask convert-prox {}`)",
                        layout.base.join("PROXD").display()
                    ),
                });
            } else {
                fits.push(None);
            }
        }
        let missing_kp = keypoints
            .iter()
            .filter(|k| matches!(k, KeypointFrame::Unobserved(w) if w == "no keypoint file"))
            .count();
        if missing_kp > 0 {
            warnings.push(format!(
                "{missing_kp} of {} frames have no keypoint file",
                frames.len()
            ));
        }
        let depth = kinect_depth(&layout, &frames, &mut warnings)?;
        let marker_mask = marker_mask(&layout, frames.len())?;
        // one log line per kind of problem (a recording may have hundreds of undetected frames)
        let unobserved = warnings
            .iter()
            .filter(|w| w.ends_with("frame unobserved"))
            .count();
        if let Some(first) = warnings.iter().find(|w| w.ends_with("frame unobserved")) {
            tracing::warn!("{unobserved} frames unobserved, e.g. {first}");
        }
        for w in warnings.iter().filter(|w| !w.ends_with("frame unobserved")) {
            tracing::warn!("{w}");
        }
        Ok(ProxRecording {
            layout,
            frames,
            intrinsics,
            cam2world,
            keypoints,
            fits,
            marker_mask,
            depth,
            warnings,
        })
    }

    /// Whether the recording has Kinect depth images (a `Depth/` folder).
    pub fn has_depth(&self) -> bool {
        self.depth.is_some()
    }

    /// The person point cloud of frame `frame_index` ([`crate::prox::scan`]), read from its depth
    /// image and person mask; `None` when the recording has no depth images or this frame has
    /// no depth image or mask (counted in the warnings when the recording was opened). Errors
    /// name the file: wrong image size or format; an index out of range is an error too.
    pub fn scan(&self, frame_index: usize) -> Result<Option<PersonScan>> {
        let stem = self.frames.get(frame_index).ok_or_else(|| {
            crate::invalid(
                format!("recording {}", self.layout.name),
                format!(
                    "frame index {frame_index} out of range ({} frames)",
                    self.frames.len()
                ),
            )
        })?;
        let Some(depth) = &self.depth else {
            return Ok(None);
        };
        if !depth.available.get(frame_index).copied().unwrap_or(false) {
            return Ok(None);
        }
        let (ir, color) = (&depth.calibration().ir, &depth.calibration().color);
        let image = DepthImage::read(&self.layout.depth_file(stem), ir.width, ir.height)?;
        let mask = PersonMask::read(
            &self.layout.person_mask_file(stem),
            color.width,
            color.height,
        )?;
        depth.scanner.scan(&image, &mask).map(Some)
    }

    pub fn scene_mesh(&self) -> Result<(TriMesh, MeshReport)> {
        let p = self.layout.scene_mesh();
        if !p.exists() {
            return Err(SceneError::Missing {
                path: p,
                what: "scene mesh".into(),
            });
        }
        TriMesh::load(&p)
    }

    pub fn scene_sdf(&self) -> Result<SdfGrid> {
        SdfGrid::load_prox(&self.layout.sdf_dir(), &self.layout.scene)
    }

    /// The ground-truth motion file of a synthetic recording, if present.
    pub fn ground_truth(&self) -> Option<PathBuf> {
        let p = self.layout.ground_truth();
        p.exists().then_some(p)
    }
}
