//! Training data from motions posed on a body model (docs/method.md §3, §4.4): for the smoothness
//! and infilling priors, LEMO's 4 s / 30 fps clips posed on the model, markers read off the mesh,
//! `global_markers` / `local_markers_4chan` images normalised with statistics computed on the
//! training clips (written beside the output as `<out>_stats.npz`); for the pose prior, the body
//! poses of every frame.
//!
//! The split: the last `test_clips` non-overlapping clips of the last motion file are the test
//! split, and training clips that overlap them are dropped (for the pose prior, the frames of the
//! last motion file are the test split).
//!
//! Augmentation ([`Augment`]) adds copies of the training motions: left-right mirrored
//! ([`SmplxMotion::mirrored`]: joints, hands and the markers' sides swap, so the contact labels swap
//! with them) and played at other speeds (the motion's frame rate scaled, then resampled to
//! 30 fps). Copies of the last file's clips that cover any frame of a test clip are dropped, so no
//! augmented copy of held-out motion reaches the training split. A random yaw is not offered: both
//! representations are expressed in the first frame's facing frame, so a world yaw leaves the
//! images unchanged.

use std::path::{Path, PathBuf};

use lemo_body::{BodyModel, LoadOptions, MarkerSet};
use lemo_io::{Array, Data, NpzWriter};
use lemo_motion::clips::CLIP_FRAMES;
use lemo_motion::posed::{PosedClip, pose_motion};
use lemo_motion::repr::{
    self, Facing, GlobalMarkerStats, GlobalMarkerStatsBuilder, GlobalMarkersRepr, LocalMarkerStats,
    LocalMarkerStatsBuilder, LocalMarkersRepr,
};
use lemo_motion::{SmplxMotion, UpAxis};
use serde::Serialize;
use tch::Kind;

use crate::train::PriorKind;
use crate::{PriorError, Result};

/// What to build.
#[derive(Clone, Debug)]
pub struct DatasetSpec {
    pub kind: PriorKind,
    /// AMASS-style motion files (z-up).
    pub motions: Vec<PathBuf>,
    /// The SMPL-X-layout body model the motions are posed on.
    pub model: PathBuf,
    /// 81 markers (smooth) or 67 (infill); unused for pose.
    pub markers: Option<PathBuf>,
    pub out: PathBuf,
    /// Clips held out as the test split.
    pub test_clips: usize,
    /// Training clips start every this many frames (30 fps); 120 = LEMO's non-overlapping clips.
    pub stride: usize,
    /// Copies of the training motions to add.
    pub augment: Augment,
}

/// Whether mirrored copies of the training motions are added.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
pub enum Mirror {
    Without,
    With,
}

/// Slowest and fastest accepted playback speed of an augmented copy.
pub const SPEED_RANGE: std::ops::RangeInclusive<f64> = 0.5..=2.0;

/// Augmented copies of the training motions (none by default, as LEMO).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Augment {
    pub mirror: Mirror,
    /// Playback speeds of extra copies besides the original's 1 (each in [`SPEED_RANGE`]; 1.2 =
    /// 20 % faster). With `Mirror::With` every speed is also mirrored.
    pub speeds: Vec<f64>,
}

impl Default for Augment {
    fn default() -> Augment {
        Augment {
            mirror: Mirror::Without,
            speeds: Vec::new(),
        }
    }
}

impl Augment {
    pub(crate) fn validate(&self) -> Result<()> {
        for &k in &self.speeds {
            if !(k.is_finite() && SPEED_RANGE.contains(&k)) || k == 1.0 {
                return Err(invalid(
                    "augmentation speeds",
                    format!(
                        "{k}: each speed must lie in {}..={} and differ from 1 (the original is always kept)",
                        SPEED_RANGE.start(),
                        SPEED_RANGE.end()
                    ),
                ));
            }
        }
        Ok(())
    }

    /// (speed, mirrored) of every copy, the original `(1, Without)` first.
    pub(crate) fn variants(&self) -> Vec<(f64, Mirror)> {
        let mirrors: &[Mirror] = match self.mirror {
            Mirror::Without => &[Mirror::Without],
            Mirror::With => &[Mirror::Without, Mirror::With],
        };
        std::iter::once(1.0)
            .chain(self.speeds.iter().copied())
            .flat_map(|k| mirrors.iter().map(move |&m| (k, m)))
            .collect()
    }
}

/// The copy of `m` played `speed` times faster, mirrored or not (`rest_pelvis`: the body's rest
/// root joint for this motion, metres).
pub(crate) fn augmented(
    m: &SmplxMotion,
    speed: f64,
    mirror: Mirror,
    rest_pelvis: [f64; 3],
) -> SmplxMotion {
    let mut c = match mirror {
        Mirror::Without => m.clone(),
        Mirror::With => m.mirrored(rest_pelvis),
    };
    c.fps = m.fps * speed;
    c
}

/// What was built.
#[derive(Clone, Debug, Serialize)]
pub struct DatasetSummary {
    pub out: PathBuf,
    /// The statistics file (smooth, infill).
    pub stats: Option<PathBuf>,
    pub train: usize,
    pub test: usize,
    /// The shape of one sample.
    pub shape: Vec<usize>,
}

pub(crate) fn invalid(what: &str, message: String) -> PriorError {
    PriorError::Invalid {
        what: what.to_string(),
        message,
    }
}

/// `<out>_stats.npz` beside `out`.
pub fn stats_path(out: &Path) -> PathBuf {
    let stem = out
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default();
    out.with_file_name(format!("{stem}_stats.npz"))
}

/// Builds and writes the dataset of `spec`.
pub fn build(spec: &DatasetSpec) -> Result<DatasetSummary> {
    if spec.kind == PriorKind::Pose {
        return pose_dataset(spec);
    }
    let (model, set) = load_posing(spec.kind, &spec.model, spec.markers.as_deref())?;
    let (train, test) = split_clips(spec, &model)?;
    let pose = |c: &SmplxMotion| pose_motion(&model, &set, c);
    let train: Vec<PosedClip> = train
        .iter()
        .map(pose)
        .collect::<std::result::Result<_, _>>()?;
    let test: Vec<PosedClip> = test
        .iter()
        .map(pose)
        .collect::<std::result::Result<_, _>>()?;
    let mut builder = StatsBuilder::new(spec.kind)?;
    for p in &train {
        builder.add(p)?;
    }
    let clip_stats = builder.finish()?;
    let stats = stats_path(&spec.out);
    clip_stats.save(&stats)?;
    let images = |clips: &[PosedClip]| -> Result<Vec<Array>> {
        clips.iter().map(|p| clip_stats.image(p)).collect()
    };
    let (train_img, test_img) = (images(&train)?, images(&test)?);
    let mut w = NpzWriter::new();
    w.add("train", stack(&train_img)?)
        .add("test", stack(&test_img)?);
    w.write(&spec.out)?;
    let shape = train_img
        .first()
        .map(|a| a.shape.clone())
        .unwrap_or_default();
    Ok(DatasetSummary {
        out: spec.out.clone(),
        stats: Some(stats),
        train: train_img.len(),
        test: test_img.len(),
        shape,
    })
}

/// The body model (float64, flat hand mean, as LEMO poses its training clips) and the marker set of
/// a smooth (81 markers) or infill (67) dataset.
pub(crate) fn load_posing(
    kind: PriorKind,
    model: &Path,
    markers: Option<&Path>,
) -> Result<(BodyModel, MarkerSet)> {
    let want = match kind {
        PriorKind::Smooth => 81,
        _ => 67,
    };
    let opts = LoadOptions {
        kind: Kind::Double,
        flat_hand_mean: true,
        ..LoadOptions::default()
    };
    let model = BodyModel::load(model, &opts)?;
    let markers = markers.ok_or_else(|| {
        invalid(
            "dataset",
            "a marker set is required for smooth and infill".into(),
        )
    })?;
    let set = MarkerSet::load(markers, model.num_vertices())?;
    if set.len() != want {
        return Err(invalid(
            &markers.display().to_string(),
            format!(
                "{} markers, the {} prior needs {want}",
                set.len(),
                kind.name()
            ),
        ));
    }
    Ok((model, set))
}

/// A clip cut from a (possibly augmented) copy of a motion file.
struct SourcedClip {
    file: usize,
    /// 30 fps frame where the clip starts in its copy.
    start: usize,
    speed: f64,
    mirror: Mirror,
    clip: SmplxMotion,
}

impl SourcedClip {
    fn is_original(&self) -> bool {
        self.speed == 1.0 && self.mirror == Mirror::Without
    }

    /// The 30 fps frames `[from, to)` of the original file the clip covers.
    fn source_frames(&self) -> (f64, f64) {
        let s = self.start as f64 * self.speed;
        (s, s + CLIP_FRAMES as f64 * self.speed)
    }
}

/// Every clip (`stride` apart) of the motions and of their augmented copies.
fn sourced_clips(spec: &DatasetSpec, model: &BodyModel) -> Result<Vec<SourcedClip>> {
    spec.augment.validate()?;
    let mut clips = Vec::new();
    for (file, path) in spec.motions.iter().enumerate() {
        let m = lemo_motion::amass::read_amass(path)?;
        if m.up != UpAxis::Z {
            return Err(invalid(
                &path.display().to_string(),
                "expected a Z-up motion (AMASS convention)".into(),
            ));
        }
        let rest = match spec.augment.mirror {
            Mirror::With => lemo_motion::posed::rest_pelvis(model, &m)?,
            Mirror::Without => [0.0; 3],
        };
        for (speed, mirror) in spec.augment.variants() {
            let copy = augmented(&m, speed, mirror, rest);
            for (start, clip) in lemo_motion::clips::strided_clips(&copy, spec.stride)? {
                clips.push(SourcedClip {
                    file,
                    start,
                    speed,
                    mirror,
                    clip,
                });
            }
        }
    }
    Ok(clips)
}

/// Checks that training clips `stride` frames apart fit LEMO's clips (a divisor of 120).
pub(crate) fn check_stride(stride: usize) -> Result<()> {
    if stride == 0 || !CLIP_FRAMES.is_multiple_of(stride) {
        return Err(invalid(
            "dataset stride",
            format!("{stride}: must be a divisor of {CLIP_FRAMES} (frames at 30 fps)"),
        ));
    }
    Ok(())
}

/// Every clip of the motions (`stride` apart) and of their augmented copies, split into (train,
/// test).
fn split_clips(
    spec: &DatasetSpec,
    model: &BodyModel,
) -> Result<(Vec<SmplxMotion>, Vec<SmplxMotion>)> {
    check_stride(spec.stride)?;
    let clips = sourced_clips(spec, model)?;
    let last = spec.motions.len().saturating_sub(1);
    let mut test_starts: Vec<usize> = clips
        .iter()
        .filter(|c| c.file == last && c.is_original() && c.start % CLIP_FRAMES == 0)
        .map(|c| c.start)
        .collect();
    let originals = clips.iter().filter(|c| c.is_original()).count();
    if test_starts.len() < spec.test_clips || originals <= spec.test_clips {
        let last_name = spec
            .motions
            .get(last)
            .map(|p| p.display().to_string())
            .unwrap_or_default();
        return Err(invalid(
            "dataset split",
            format!(
                "{originals} clips of {CLIP_FRAMES} frames in the motions ({} non-overlapping in the last one, {last_name}): more than the {} test clips (--test-clips) are needed, and that many in the last file",
                test_starts.len(),
                spec.test_clips
            ),
        ));
    }
    test_starts.drain(..test_starts.len() - spec.test_clips);
    let overlaps_test = |c: &SourcedClip| {
        let (from, to) = c.source_frames();
        c.file == last
            && test_starts
                .iter()
                .any(|&t| from < (t + CLIP_FRAMES) as f64 && (t as f64) < to)
    };
    let (mut train, mut test) = (Vec::new(), Vec::new());
    for c in clips {
        if c.file == last && c.is_original() && test_starts.contains(&c.start) {
            test.push(c.clip);
        } else if !overlaps_test(&c) {
            train.push(c.clip);
        }
    }
    Ok((train, test))
}

/// The `global_markers` representation of a posed clip (canonical positions; its padded image
/// is left un-normalised: the images are built by [`ClipStats::image`]).
fn smooth_repr(p: &PosedClip) -> Result<GlobalMarkersRepr> {
    let d = 3 * p.markers.count;
    let neutral = GlobalMarkerStats {
        xmean: vec![0.0; d],
        xstd: vec![1.0; d],
    };
    Ok(repr::global_markers(
        &p.markers, p.hips0[0], p.hips0[1], &neutral,
    )?)
}

/// The `local_markers_4chan` representation of a posed clip (LEMO's training facing).
fn infill_repr(p: &PosedClip) -> Result<LocalMarkersRepr> {
    Ok(repr::local_markers_4chan(
        &p.pelvis,
        &p.markers,
        p.hips0[0],
        p.hips0[1],
        Facing::LEMO_TRAINING,
    )?)
}

/// Normalisation statistics of the smooth or infill representation, accumulated one training clip
/// at a time (the same for a dataset held in memory and one streamed into shards).
pub(crate) enum StatsBuilder {
    Smooth(GlobalMarkerStatsBuilder),
    Infill(LocalMarkerStatsBuilder),
}

/// The finished statistics of [`StatsBuilder`].
pub(crate) enum ClipStats {
    Smooth(GlobalMarkerStats),
    Infill(LocalMarkerStats),
}

impl StatsBuilder {
    pub(crate) fn new(kind: PriorKind) -> Result<StatsBuilder> {
        match kind {
            PriorKind::Smooth => Ok(StatsBuilder::Smooth(Default::default())),
            PriorKind::Infill => Ok(StatsBuilder::Infill(Default::default())),
            PriorKind::Pose => Err(invalid(
                "dataset",
                "the pose prior's samples are not normalised".into(),
            )),
        }
    }

    pub(crate) fn add(&mut self, p: &PosedClip) -> Result<()> {
        match self {
            StatsBuilder::Smooth(b) => b.add(&smooth_repr(p)?)?,
            StatsBuilder::Infill(b) => b.add(&infill_repr(p)?),
        }
        Ok(())
    }

    pub(crate) fn finish(&self) -> Result<ClipStats> {
        Ok(match self {
            StatsBuilder::Smooth(b) => ClipStats::Smooth(b.finish()?),
            StatsBuilder::Infill(b) => ClipStats::Infill(b.finish()?),
        })
    }
}

impl ClipStats {
    pub(crate) fn save(&self, path: &Path) -> Result<()> {
        match self {
            ClipStats::Smooth(s) => s.save(path)?,
            ClipStats::Infill(s) => s.save(path)?,
        }
        Ok(())
    }

    /// The normalised image of a posed clip: `global_markers` `[1, 243, T]` (smooth) or
    /// `local_markers_4chan` `[4, 208, T−1]` (infill), float32.
    pub(crate) fn image(&self, p: &PosedClip) -> Result<Array> {
        match self {
            ClipStats::Smooth(stats) => {
                let v = smooth_repr(p)?.normalised(stats); // [T, 3K] frame-major → [1, 3K, T]
                let d = 3 * p.markers.count;
                let t = v.len() / d;
                let data: Vec<f32> = (0..d)
                    .flat_map(|k| (0..t).map(move |f| (f, k)))
                    .map(|(f, k)| v[f * d + k] as f32)
                    .collect();
                Ok(Array::f32(&[1, d, t], data))
            }
            ClipStats::Infill(stats) => {
                let img = infill_repr(p)?.normalised(stats);
                Ok(Array::f32(
                    &[img.channels, img.rows, img.cols],
                    img.data.iter().map(|&v| v as f32).collect(),
                ))
            }
        }
    }
}

/// Stacks same-shape float32 arrays along a new first axis.
fn stack(items: &[Array]) -> Result<Array> {
    let Some(first) = items.first() else {
        return Err(invalid("dataset", "no clips to stack".into()));
    };
    let mut shape = vec![items.len()];
    shape.extend(&first.shape);
    let mut data = Vec::with_capacity(items.len() * first.len());
    for a in items {
        match &a.data {
            Data::F32(v) if a.shape == first.shape => data.extend_from_slice(v),
            _ => {
                return Err(invalid(
                    "dataset",
                    format!("a sample of shape {:?} among {:?}", a.shape, first.shape),
                ));
            }
        }
    }
    Ok(Array::f32(&shape, data))
}

/// Body poses `[N, 63]` of every frame; the last motion file is the test split.
fn pose_dataset(spec: &DatasetSpec) -> Result<DatasetSummary> {
    if spec.motions.len() < 2 {
        return Err(invalid(
            "pose dataset",
            "at least two motion files are needed (the last one is the test split)".into(),
        ));
    }
    if !spec.augment.speeds.is_empty() {
        return Err(invalid(
            "pose dataset",
            "speed augmentation applies to the smooth and infill datasets (the pose prior sees single frames)".into(),
        ));
    }
    let (mut train, mut test) = (Vec::new(), Vec::new());
    for (i, path) in spec.motions.iter().enumerate() {
        let m = lemo_motion::amass::read_amass(path)?;
        if i + 1 == spec.motions.len() {
            test.extend(m.body_pose.iter().map(|&x| x as f32));
            continue;
        }
        train.extend(m.body_pose.iter().map(|&x| x as f32));
        if spec.augment.mirror == Mirror::With {
            // the body pose does not depend on the root joint's rest position
            let mirrored = m.mirrored([0.0; 3]);
            train.extend(mirrored.body_pose.iter().map(|&x| x as f32));
        }
    }
    let (n_train, n_test) = (train.len() / 63, test.len() / 63);
    let mut w = NpzWriter::new();
    w.add("train", Array::f32(&[n_train, 63], train))
        .add("test", Array::f32(&[n_test, 63], test));
    w.write(&spec.out)?;
    Ok(DatasetSummary {
        out: spec.out.clone(),
        stats: None,
        train: n_train,
        test: n_test,
        shape: vec![63],
    })
}
