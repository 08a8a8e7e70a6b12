//! Training data from an AMASS tree, as LEMO trains (docs/priors.md "Training on AMASS"): the
//! files `ROOT/<dataset>/…/*_poses.npz` (SMPL+H G) or `*_stageii.npz` (SMPL-X G) of the training
//! sub-datasets form the training split and those of the test sub-datasets the test split
//! (LEMO's 12 / 3, [`SplitLists::lemo`], or any lists). Each file is posed on the body model of
//! its gender ([`GenderModels`]). The samples are streamed into shards ([`crate::shards`]), so the
//! corpus never has to fit in memory: the normalisation statistics are accumulated over the
//! training clips in a first pass, and a second pass poses the clips again and writes their
//! normalised images. Peak memory is one motion file, one shard and the body models.
//!
//! Clips are LEMO's: 4 s at 30 fps, non-overlapping (`stride` 120) unless asked otherwise; test
//! clips are always non-overlapping and never augmented. For the pose prior, the samples are the
//! body poses of every frame (training files also mirrored with `--mirror`).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use lemo_body::{BodyModel, MarkerSet};
use lemo_io::Array;
use lemo_motion::clips::{CLIP_FRAMES, TEST_DATASETS, TRAIN_DATASETS};
use lemo_motion::{Gender, SmplxMotion, UpAxis};
use serde::Serialize;

use crate::dataset::{
    Augment, ClipStats, Mirror, StatsBuilder, augmented, check_stride, invalid, load_posing,
};
use crate::shards::{Manifest, ShardSplit, ShardWriter};
use crate::train::PriorKind;
use crate::{PriorError, Result};

/// The statistics file inside a shard folder.
pub const STATS_FILE: &str = "stats.npz";

/// Which AMASS sub-datasets form the training and the test split.
#[derive(Clone, Debug, PartialEq, Eq, Serialize)]
pub struct SplitLists {
    pub train: Vec<String>,
    pub test: Vec<String>,
}

impl SplitLists {
    /// LEMO's split (../shared/reference/lemo-priors.md §3.1): 12 training and 3 test
    /// sub-datasets.
    pub fn lemo() -> SplitLists {
        SplitLists {
            train: TRAIN_DATASETS.iter().map(|s| s.to_string()).collect(),
            test: TEST_DATASETS.iter().map(|s| s.to_string()).collect(),
        }
    }

    fn split_of(&self, dataset: &str) -> Option<ShardSplit> {
        if self.train.iter().any(|d| d == dataset) {
            Some(ShardSplit::Train)
        } else if self.test.iter().any(|d| d == dataset) {
            Some(ShardSplit::Test)
        } else {
            None
        }
    }

    fn validate(&self) -> Result<()> {
        if let Some(d) = self.train.iter().find(|d| self.test.contains(d)) {
            return Err(invalid(
                "dataset split",
                format!("{d} is listed as both a training and a test sub-dataset"),
            ));
        }
        if self.train.is_empty() || self.test.is_empty() {
            return Err(invalid(
                "dataset split",
                "both the training and the test list need at least one sub-dataset".into(),
            ));
        }
        Ok(())
    }
}

/// The body model files by gender. A file posed on the model of its `gender` key; a gender
/// without its own model falls back to `neutral`.
#[derive(Clone, Debug, Default, Serialize)]
pub struct GenderModels {
    pub neutral: Option<PathBuf>,
    pub male: Option<PathBuf>,
    pub female: Option<PathBuf>,
}

impl GenderModels {
    /// The model for a motion of `gender` (read from `file`).
    pub fn path_for(&self, gender: Gender, file: &Path) -> Result<&Path> {
        let own = match gender {
            Gender::Male => self.male.as_ref(),
            Gender::Female => self.female.as_ref(),
            Gender::Neutral => None,
        };
        own.or(self.neutral.as_ref())
            .map(PathBuf::as_path)
            .ok_or_else(|| {
                invalid(
                    &file.display().to_string(),
                    format!(
                        "gender {}: no body model for it (give --model-{} or a neutral --model)",
                        gender.as_str(),
                        gender.as_str()
                    ),
                )
            })
    }
}

/// Samples per shard of about 64 MB for `kind` (smooth `[1, 243, 120]`, infill `[4, 208, 119]`,
/// pose `[63]`, float32).
pub fn default_shard_samples(kind: PriorKind) -> usize {
    let bytes = match kind {
        PriorKind::Smooth => 243 * 120 * 4,
        PriorKind::Infill => 4 * 208 * 119 * 4,
        PriorKind::Pose => 63 * 4,
    };
    (64 << 20) / bytes
}

/// What to build.
#[derive(Clone, Debug)]
pub struct AmassSpec {
    pub kind: PriorKind,
    /// The AMASS root: `ROOT/<dataset>/…/<name>_poses.npz`.
    pub root: PathBuf,
    pub split: SplitLists,
    /// Unused for pose.
    pub models: GenderModels,
    /// 81 markers (smooth) or 67 (infill); unused for pose.
    pub markers: Option<PathBuf>,
    /// The shard folder to write (new or empty).
    pub out: PathBuf,
    /// Samples per shard.
    pub shard_samples: usize,
    /// Training clips start every this many frames (30 fps); 120 = LEMO's non-overlapping clips.
    pub stride: usize,
    /// Copies of the training motions (none = LEMO).
    pub augment: Augment,
}

/// One motion file of the tree.
#[derive(Clone, Debug, PartialEq, Eq, Serialize)]
pub struct AmassFile {
    pub path: PathBuf,
    pub dataset: String,
    pub split: ShardSplit,
}

/// The motion files of the tree, and the sub-datasets left out.
#[derive(Clone, Debug, Serialize)]
pub struct Discovered {
    /// Sorted by path (LEMO's optimisation loader sorts; its training loaders use glob order).
    pub files: Vec<AmassFile>,
    /// Sub-datasets in the tree that neither list names.
    pub unused: Vec<String>,
    /// Listed sub-datasets that the tree does not have.
    pub missing: Vec<String>,
}

fn io_err(path: &Path, source: std::io::Error) -> PriorError {
    PriorError::Io(lemo_io::IoError::Io {
        path: path.to_path_buf(),
        source,
    })
}

/// Whether `name` is an AMASS motion file (not e.g. a subject's `shape.npz`).
fn is_motion_file(name: &str) -> bool {
    name.ends_with("_poses.npz") || name.ends_with("_stageii.npz")
}

/// The motion files under `dir` (any depth), sorted.
fn motion_files(dir: &Path, out: &mut Vec<PathBuf>) -> Result<()> {
    let mut entries: Vec<PathBuf> = std::fs::read_dir(dir)
        .map_err(|e| io_err(dir, e))?
        .map(|e| e.map(|e| e.path()).map_err(|err| io_err(dir, err)))
        .collect::<Result<_>>()?;
    entries.sort();
    for p in entries {
        if p.is_dir() {
            motion_files(&p, out)?;
        } else if p
            .file_name()
            .and_then(|n| n.to_str())
            .is_some_and(is_motion_file)
        {
            out.push(p);
        }
    }
    Ok(())
}

/// The motion files of the sub-datasets of `root` that `split` names.
pub fn discover(root: &Path, split: &SplitLists) -> Result<Discovered> {
    split.validate()?;
    let mut datasets: Vec<(String, PathBuf)> = std::fs::read_dir(root)
        .map_err(|e| io_err(root, e))?
        .filter_map(|e| e.ok())
        .filter(|e| e.path().is_dir())
        .filter_map(|e| Some((e.file_name().to_str()?.to_string(), e.path())))
        .collect();
    datasets.sort();
    let (mut files, mut unused) = (Vec::new(), Vec::new());
    for (name, dir) in &datasets {
        let Some(s) = split.split_of(name) else {
            unused.push(name.clone());
            continue;
        };
        let mut paths = Vec::new();
        motion_files(dir, &mut paths)?;
        files.extend(paths.into_iter().map(|path| AmassFile {
            path,
            dataset: name.clone(),
            split: s,
        }));
    }
    let missing = split
        .train
        .iter()
        .chain(&split.test)
        .filter(|d| !datasets.iter().any(|(n, _)| n == *d))
        .cloned()
        .collect();
    for (s, list) in [
        (ShardSplit::Train, &split.train),
        (ShardSplit::Test, &split.test),
    ] {
        if !files.iter().any(|f| f.split == s) {
            return Err(invalid(
                &root.display().to_string(),
                format!(
                    "no motion files (*_poses.npz, *_stageii.npz) of the {s:?} sub-datasets {list:?}; the tree has {:?}",
                    datasets.iter().map(|(n, _)| n).collect::<Vec<_>>()
                ),
            ));
        }
    }
    Ok(Discovered {
        files,
        unused,
        missing,
    })
}

/// What one file gave.
#[derive(Clone, Debug, Serialize)]
pub struct FileSummary {
    /// Relative to the root.
    pub path: PathBuf,
    pub dataset: String,
    pub split: ShardSplit,
    pub gender: String,
    /// The body model it was posed on (none for pose).
    pub model: Option<PathBuf>,
    pub samples: usize,
}

/// What was built.
#[derive(Clone, Debug, Serialize)]
pub struct AmassSummary {
    pub out: PathBuf,
    pub train: usize,
    pub test: usize,
    pub shards: usize,
    pub sample_shape: Vec<usize>,
}

/// Body models and the marker set, each model loaded once, when a file first needs it.
struct Posers<'a> {
    spec: &'a AmassSpec,
    loaded: BTreeMap<PathBuf, (BodyModel, MarkerSet)>,
}

impl Posers<'_> {
    fn get(&mut self, gender: Gender, file: &Path) -> Result<(&Path, &BodyModel, &MarkerSet)> {
        let path = self.spec.models.path_for(gender, file)?.to_path_buf();
        if !self.loaded.contains_key(&path) {
            let posing = load_posing(self.spec.kind, &path, self.spec.markers.as_deref())?;
            self.loaded.insert(path.clone(), posing);
        }
        let (k, (m, s)) = self
            .loaded
            .get_key_value(&path)
            .ok_or_else(|| invalid("body models", "a loaded model went missing".into()))?;
        Ok((k.as_path(), m, s))
    }
}

/// The motion of `f`, checked to be Z-up.
fn read_motion(f: &AmassFile) -> Result<SmplxMotion> {
    let m = lemo_motion::amass::read_amass(&f.path)?;
    if m.up != UpAxis::Z {
        return Err(invalid(
            &f.path.display().to_string(),
            "expected a Z-up motion (AMASS convention)".into(),
        ));
    }
    Ok(m)
}

/// The clips of one file: training files with their augmented copies and `stride`, test files
/// non-overlapping and as recorded.
fn file_clips(
    spec: &AmassSpec,
    f: &AmassFile,
    m: &SmplxMotion,
    model: &BodyModel,
) -> Result<Vec<SmplxMotion>> {
    let (variants, stride) = match f.split {
        ShardSplit::Train => (spec.augment.variants(), spec.stride),
        ShardSplit::Test => (vec![(1.0, Mirror::Without)], CLIP_FRAMES),
    };
    let rest = if variants.iter().any(|(_, mi)| *mi == Mirror::With) {
        lemo_motion::posed::rest_pelvis(model, m)?
    } else {
        [0.0; 3]
    };
    let mut clips = Vec::new();
    for (speed, mirror) in variants {
        let copy = augmented(m, speed, mirror, rest);
        clips.extend(
            lemo_motion::clips::strided_clips(&copy, stride)?
                .into_iter()
                .map(|(_, c)| c),
        );
    }
    Ok(clips)
}

fn relative(root: &Path, p: &Path) -> PathBuf {
    p.strip_prefix(root).unwrap_or(p).to_path_buf()
}

/// Pass 1: the normalisation statistics of the training clips.
fn training_stats(spec: &AmassSpec, files: &[AmassFile], posers: &mut Posers) -> Result<ClipStats> {
    let mut builder = StatsBuilder::new(spec.kind)?;
    for f in files.iter().filter(|f| f.split == ShardSplit::Train) {
        let m = read_motion(f)?;
        let (_, model, set) = posers.get(m.gender, &f.path)?;
        for c in file_clips(spec, f, &m, model)? {
            builder.add(&lemo_motion::posed::pose_motion(model, set, &c)?)?;
        }
    }
    builder.finish()
}

/// Pass 2: every clip's normalised image into the shards.
fn write_images(
    spec: &AmassSpec,
    files: &[AmassFile],
    posers: &mut Posers,
    stats: &ClipStats,
    w: &mut ShardWriter,
) -> Result<Vec<FileSummary>> {
    let mut out = Vec::new();
    // training shards first, then test ones
    for split in [ShardSplit::Train, ShardSplit::Test] {
        for f in files.iter().filter(|f| f.split == split) {
            let m = read_motion(f)?;
            let (model_path, model, set) = posers.get(m.gender, &f.path)?;
            let clips = file_clips(spec, f, &m, model)?;
            for c in &clips {
                let posed = lemo_motion::posed::pose_motion(model, set, c)?;
                w.push(split, &stats.image(&posed)?)?;
            }
            out.push(FileSummary {
                path: relative(&spec.root, &f.path),
                dataset: f.dataset.clone(),
                split,
                gender: m.gender.as_str().into(),
                model: Some(model_path.to_path_buf()),
                samples: clips.len(),
            });
        }
    }
    Ok(out)
}

/// The pose prior's samples: every frame's body pose (training files also mirrored when asked).
fn write_poses(
    spec: &AmassSpec,
    files: &[AmassFile],
    w: &mut ShardWriter,
) -> Result<Vec<FileSummary>> {
    if !spec.augment.speeds.is_empty() {
        return Err(invalid(
            "pose dataset",
            "speed augmentation applies to the smooth and infill datasets (the pose prior sees single frames)".into(),
        ));
    }
    let mut out = Vec::new();
    for split in [ShardSplit::Train, ShardSplit::Test] {
        for f in files.iter().filter(|f| f.split == split) {
            let m = read_motion(f)?;
            let mut copies = vec![m.body_pose.clone()];
            if split == ShardSplit::Train && spec.augment.mirror == Mirror::With {
                // the body pose does not depend on the root joint's rest position
                copies.push(m.mirrored([0.0; 3]).body_pose);
            }
            let mut samples = 0;
            for pose in &copies {
                for row in pose.chunks_exact(63) {
                    w.push(
                        split,
                        &Array::f32(&[63], row.iter().map(|&x| x as f32).collect()),
                    )?;
                    samples += 1;
                }
            }
            out.push(FileSummary {
                path: relative(&spec.root, &f.path),
                dataset: f.dataset.clone(),
                split,
                gender: m.gender.as_str().into(),
                model: None,
                samples,
            });
        }
    }
    Ok(out)
}

/// Builds the shard folder of `spec` (see the module documentation).
pub fn build(spec: &AmassSpec) -> Result<AmassSummary> {
    spec.augment.validate()?;
    check_stride(spec.stride)?;
    let found = discover(&spec.root, &spec.split)?;
    let mut w = ShardWriter::create(&spec.out, spec.shard_samples)?;
    let (files, stats) = match spec.kind {
        PriorKind::Pose => (write_poses(spec, &found.files, &mut w)?, None),
        _ => {
            let mut posers = Posers {
                spec,
                loaded: BTreeMap::new(),
            };
            let stats = training_stats(spec, &found.files, &mut posers)?;
            stats.save(&w.dir().join(STATS_FILE))?;
            let files = write_images(spec, &found.files, &mut posers, &stats, &mut w)?;
            (files, Some(STATS_FILE.to_string()))
        }
    };
    let sources = serde_json::json!({
        "root": spec.root,
        "split": spec.split,
        "unused_datasets": found.unused,
        "missing_datasets": found.missing,
        "stride": spec.stride,
        "augment": spec.augment,
        "files": files,
    });
    let manifest: Manifest = w.finish(spec.kind, stats, sources)?;
    Ok(AmassSummary {
        out: spec.out.clone(),
        train: manifest.train,
        test: manifest.test,
        shards: manifest.shards.len(),
        sample_shape: manifest.sample_shape,
    })
}
