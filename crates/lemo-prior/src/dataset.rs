//! Training data from motions posed on a body model (docs/method.md §3, §4.4): for the smoothness
//! and infilling priors, LEMO's 4 s / 30 fps clips posed on the model, markers read off the mesh,
//! `global_markers` / `local_markers_4chan` images normalised with statistics computed on the
//! training clips (written beside the output as `<out>_stats.npz`); for the pose prior, the body
//! poses of every frame.
//!
//! The split: the last `test_clips` non-overlapping clips of the last motion file are the test
//! split, and training clips that overlap them are dropped (for the pose prior, the frames of the
//! last motion file are the test split).

use std::path::{Path, PathBuf};

use lemo_body::{BodyModel, LoadOptions, MarkerSet};
use lemo_io::{Array, Data, NpzWriter};
use lemo_motion::clips::CLIP_FRAMES;
use lemo_motion::posed::{PosedClip, pose_motion};
use lemo_motion::repr::{self, Facing, GlobalMarkerStats, LocalMarkerStats};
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

fn invalid(what: &str, message: String) -> PriorError {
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
    let want = match spec.kind {
        PriorKind::Smooth => 81,
        PriorKind::Infill => 67,
        PriorKind::Pose => return pose_dataset(spec),
    };
    let opts = LoadOptions {
        kind: Kind::Double,
        flat_hand_mean: true,
        ..LoadOptions::default()
    };
    let model = BodyModel::load(&spec.model, &opts)?;
    let markers = spec.markers.as_ref().ok_or_else(|| {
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
                spec.kind.name()
            ),
        ));
    }
    let (train, test) = split_clips(spec)?;
    let pose = |c: &SmplxMotion| pose_motion(&model, &set, c);
    let train: Vec<PosedClip> = train
        .iter()
        .map(pose)
        .collect::<std::result::Result<_, _>>()?;
    let test: Vec<PosedClip> = test
        .iter()
        .map(pose)
        .collect::<std::result::Result<_, _>>()?;
    let stats = stats_path(&spec.out);
    let (train_img, test_img) = match spec.kind {
        PriorKind::Smooth => smooth_images(&train, &test, want, &stats)?,
        _ => infill_images(&train, &test, &stats)?,
    };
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

/// Every clip of the motions (`stride` apart), split into (train, test).
fn split_clips(spec: &DatasetSpec) -> Result<(Vec<SmplxMotion>, Vec<SmplxMotion>)> {
    if spec.stride == 0 || !CLIP_FRAMES.is_multiple_of(spec.stride) {
        return Err(invalid(
            "dataset stride",
            format!(
                "{}: must be a divisor of {CLIP_FRAMES} (frames at 30 fps)",
                spec.stride
            ),
        ));
    }
    let mut clips = Vec::new();
    for (fi, path) in spec.motions.iter().enumerate() {
        let m = lemo_motion::amass::read_amass(path)?;
        if m.up != UpAxis::Z {
            return Err(invalid(
                &path.display().to_string(),
                "expected a Z-up motion (AMASS convention)".into(),
            ));
        }
        for (start, clip) in lemo_motion::clips::strided_clips(&m, spec.stride)? {
            clips.push((fi, start, clip));
        }
    }
    let last = spec.motions.len().saturating_sub(1);
    let mut test_starts: Vec<usize> = clips
        .iter()
        .filter(|(f, s, _)| *f == last && s % CLIP_FRAMES == 0)
        .map(|(_, s, _)| *s)
        .collect();
    if test_starts.len() < spec.test_clips || clips.len() <= spec.test_clips {
        let last_name = spec
            .motions
            .get(last)
            .map(|p| p.display().to_string())
            .unwrap_or_default();
        return Err(invalid(
            "dataset split",
            format!(
                "{} clips of {CLIP_FRAMES} frames in the motions ({} non-overlapping in the last one, {last_name}): more than the {} test clips (--test-clips) are needed, and that many in the last file",
                clips.len(),
                test_starts.len(),
                spec.test_clips
            ),
        ));
    }
    test_starts.drain(..test_starts.len() - spec.test_clips);
    let overlaps_test = |f: usize, s: usize| {
        f == last
            && test_starts
                .iter()
                .any(|&t| s < t + CLIP_FRAMES && t < s + CLIP_FRAMES)
    };
    let (mut train, mut test) = (Vec::new(), Vec::new());
    for (f, s, clip) in clips {
        if f == last && test_starts.contains(&s) {
            test.push(clip);
        } else if !overlaps_test(f, s) {
            train.push(clip);
        }
    }
    Ok((train, test))
}

/// `global_markers` images `[1, 243, T]`, normalised with statistics of the training clips.
fn smooth_images(
    train: &[PosedClip],
    test: &[PosedClip],
    markers: usize,
    stats_out: &Path,
) -> Result<(Vec<Array>, Vec<Array>)> {
    // canonical positions do not depend on the statistics: build once with neutral ones
    let neutral = GlobalMarkerStats {
        xmean: vec![0.0; 3 * markers],
        xstd: vec![1.0; 3 * markers],
    };
    let r = |p: &PosedClip| repr::global_markers(&p.markers, p.hips0[0], p.hips0[1], &neutral);
    let train_r = train
        .iter()
        .map(r)
        .collect::<std::result::Result<Vec<_>, _>>()?;
    let test_r = test
        .iter()
        .map(r)
        .collect::<std::result::Result<Vec<_>, _>>()?;
    let stats = GlobalMarkerStats::compute(&train_r)?;
    stats.save(stats_out)?;
    let image = |x: &repr::GlobalMarkersRepr| {
        let v = x.normalised(&stats); // [T, 243] frame-major → [1, 243, T]
        let (t, d) = (v.len() / (3 * markers), 3 * markers);
        let data: Vec<f32> = (0..d)
            .flat_map(|k| (0..t).map(move |f| (f, k)))
            .map(|(f, k)| v[f * d + k] as f32)
            .collect();
        Array::f32(&[1, d, t], data)
    };
    Ok((
        train_r.iter().map(image).collect(),
        test_r.iter().map(image).collect(),
    ))
}

/// `local_markers_4chan` images `[4, 208, W]`, normalised with statistics of the training clips.
fn infill_images(
    train: &[PosedClip],
    test: &[PosedClip],
    stats_out: &Path,
) -> Result<(Vec<Array>, Vec<Array>)> {
    let r = |p: &PosedClip| {
        repr::local_markers_4chan(
            &p.pelvis,
            &p.markers,
            p.hips0[0],
            p.hips0[1],
            Facing::LEMO_TRAINING,
        )
    };
    let train_r = train
        .iter()
        .map(r)
        .collect::<std::result::Result<Vec<_>, _>>()?;
    let test_r = test
        .iter()
        .map(r)
        .collect::<std::result::Result<Vec<_>, _>>()?;
    let stats = LocalMarkerStats::compute(&train_r.iter().collect::<Vec<_>>())?;
    stats.save(stats_out)?;
    let image = |x: &repr::LocalMarkersRepr| {
        let img = x.normalised(&stats);
        Array::f32(
            &[img.channels, img.rows, img.cols],
            img.data.iter().map(|&v| v as f32).collect(),
        )
    };
    Ok((
        train_r.iter().map(image).collect(),
        test_r.iter().map(image).collect(),
    ))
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
    let (mut train, mut test) = (Vec::new(), Vec::new());
    for (i, path) in spec.motions.iter().enumerate() {
        let m = lemo_motion::amass::read_amass(path)?;
        let dst = if i + 1 == spec.motions.len() {
            &mut test
        } else {
            &mut train
        };
        dst.extend(m.body_pose.iter().map(|&x| x as f32));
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
