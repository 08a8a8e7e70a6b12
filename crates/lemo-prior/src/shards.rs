//! Training data streamed from disk: a folder of shards, each an `.npz` with one float32 array
//! `x` `[n, …]` of samples of one split, and a `manifest.json` that lists them (written last, so
//! a folder without it is an unfinished build). Built by [`crate::amass::build`] for corpora that do
//! not fit in memory; read by [`ShardSet`], which [`crate::train::train`] draws batches from while
//! holding a few shards in memory at a time.
//!
//! The sample order of an epoch is a two-level shuffle, a function of (seed, epoch) only: the
//! shards are permuted, taken in groups of [`GROUP_SHARDS`], and the samples of each group are
//! permuted. (A dataset held in memory is shuffled whole, as LEMO's loader does; a group of shards
//! is the window this shuffle sees.)

use std::cell::RefCell;
use std::collections::VecDeque;
use std::path::{Path, PathBuf};
use std::rc::Rc;

use lemo_io::{Array, Data, NpzWriter};
use rand::SeedableRng;
use rand::seq::SliceRandom;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use tch::{Device, Kind, Tensor};

use crate::train::{Net, PriorKind, TrainConfig, TrainData, add_weighted, divided, test_losses};
use crate::{PriorError, Result};

/// The manifest's `format`.
pub const FORMAT: &str = "lemo-prior-shards/1";
/// The manifest's file name inside a shard folder.
pub const MANIFEST: &str = "manifest.json";
/// Shards shuffled together in one epoch (and the most a [`ShardSet`] holds at once, twice this).
pub const GROUP_SHARDS: usize = 4;

/// Which split a shard belongs to.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ShardSplit {
    Train,
    Test,
}

impl ShardSplit {
    fn name(self) -> &'static str {
        match self {
            ShardSplit::Train => "train",
            ShardSplit::Test => "test",
        }
    }
}

/// One shard file of the manifest.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ShardEntry {
    pub split: ShardSplit,
    /// File name inside the folder.
    pub file: String,
    pub samples: usize,
}

/// `manifest.json`: the shards and what they hold; `sources` describes where the samples came
/// from (written by the builder, not read back).
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Manifest {
    pub format: String,
    pub kind: PriorKind,
    /// The shape of one sample.
    pub sample_shape: Vec<usize>,
    /// The normalisation statistics file inside the folder (smooth, infill).
    pub stats: Option<String>,
    pub train: usize,
    pub test: usize,
    pub shards: Vec<ShardEntry>,
    #[serde(default)]
    pub sources: serde_json::Value,
}

fn invalid(what: impl Into<String>, message: impl Into<String>) -> PriorError {
    PriorError::Invalid {
        what: what.into(),
        message: message.into(),
    }
}

/// Writes samples into shards of at most `shard_samples` each, one split at a time.
#[derive(Debug)]
pub struct ShardWriter {
    dir: PathBuf,
    shard_samples: usize,
    sample_shape: Option<Vec<usize>>,
    buffer: Vec<(ShardSplit, Vec<f32>)>,
    shards: Vec<ShardEntry>,
}

impl ShardWriter {
    /// Starts a shard folder at `dir`, which must not exist or be empty: an earlier build is never
    /// overwritten or mixed with this one.
    pub fn create(dir: &Path, shard_samples: usize) -> Result<ShardWriter> {
        if shard_samples == 0 {
            return Err(invalid("shard size", "must be >= 1 sample"));
        }
        if dir.exists() {
            let mut entries = std::fs::read_dir(dir).map_err(|e| io_err(dir, e))?;
            if entries.next().is_some() {
                return Err(invalid(
                    dir.display().to_string(),
                    "is not empty: a shard folder is written into a new or empty folder (remove the earlier build or choose another --out)",
                ));
            }
        }
        std::fs::create_dir_all(dir).map_err(|e| io_err(dir, e))?;
        Ok(ShardWriter {
            dir: dir.to_path_buf(),
            shard_samples,
            sample_shape: None,
            buffer: Vec::new(),
            shards: Vec::new(),
        })
    }

    /// The folder being written.
    pub fn dir(&self) -> &Path {
        &self.dir
    }

    /// Adds one float32 sample of `split`; all samples must have the same shape.
    pub fn push(&mut self, split: ShardSplit, sample: &Array) -> Result<()> {
        let Data::F32(v) = &sample.data else {
            return Err(invalid("shard sample", "must be float32"));
        };
        match &self.sample_shape {
            None => self.sample_shape = Some(sample.shape.clone()),
            Some(s) if *s != sample.shape => {
                return Err(PriorError::InputShape {
                    what: "shard sample".into(),
                    expected: format!("{s:?}"),
                    found: sample.shape.iter().map(|&d| d as i64).collect(),
                });
            }
            Some(_) => {}
        }
        if self.buffer.first().is_some_and(|(s, _)| *s != split) {
            self.flush()?;
        }
        self.buffer.push((split, v.clone()));
        if self.buffer.len() == self.shard_samples {
            self.flush()?;
        }
        Ok(())
    }

    /// Writes the buffered samples as the next shard.
    fn flush(&mut self) -> Result<()> {
        let Some(&(split, _)) = self.buffer.first() else {
            return Ok(());
        };
        let shape = self.sample_shape.clone().unwrap_or_default();
        let index = self.shards.iter().filter(|s| s.split == split).count();
        let file = format!("{}-{index:05}.npz", split.name());
        let n = self.buffer.len();
        let mut data = Vec::with_capacity(n * shape.iter().product::<usize>());
        for (_, v) in self.buffer.drain(..) {
            data.extend_from_slice(&v);
        }
        let mut full = vec![n];
        full.extend(&shape);
        NpzWriter::new()
            .add("x", Array::f32(&full, data))
            .write(self.dir.join(&file))?;
        self.shards.push(ShardEntry {
            split,
            file,
            samples: n,
        });
        Ok(())
    }

    /// Writes the last shard and the manifest; returns the manifest.
    pub fn finish(
        mut self,
        kind: PriorKind,
        stats: Option<String>,
        sources: serde_json::Value,
    ) -> Result<Manifest> {
        self.flush()?;
        let count = |split| {
            self.shards
                .iter()
                .filter(|s| s.split == split)
                .map(|s| s.samples)
                .sum()
        };
        let manifest = Manifest {
            format: FORMAT.into(),
            kind,
            sample_shape: self.sample_shape.clone().unwrap_or_default(),
            stats,
            train: count(ShardSplit::Train),
            test: count(ShardSplit::Test),
            shards: self.shards.clone(),
            sources,
        };
        if manifest.train == 0 || manifest.test == 0 {
            return Err(invalid(
                self.dir.display().to_string(),
                format!(
                    "{} training and {} test samples: both splits need at least one",
                    manifest.train, manifest.test
                ),
            ));
        }
        let text = serde_json::to_string_pretty(&manifest)
            .map_err(|e| invalid("shard manifest", e.to_string()))?;
        lemo_io::write_atomic_bytes(&self.dir.join(MANIFEST), text.as_bytes())?;
        Ok(manifest)
    }
}

fn io_err(path: &Path, source: std::io::Error) -> PriorError {
    PriorError::Io(lemo_io::IoError::Io {
        path: path.to_path_buf(),
        source,
    })
}

/// A shard folder opened for training: the manifest, and a small cache of loaded shards.
#[derive(Debug)]
pub struct ShardSet {
    pub dir: PathBuf,
    pub manifest: Manifest,
    /// (first global index, entry) of the training shards, in manifest order.
    train: Vec<(i64, ShardEntry)>,
    cache: RefCell<VecDeque<(usize, Rc<Tensor>)>>,
}

impl ShardSet {
    /// Whether `path` is a shard folder (holds a manifest).
    pub fn is_shard_dir(path: &Path) -> bool {
        path.join(MANIFEST).is_file()
    }

    /// Opens the shard folder `dir` for a `kind` prior: the manifest is checked (format, kind,
    /// counts, that every shard exists) and the sample shape is validated for `kind`.
    pub fn open(dir: &Path, kind: PriorKind) -> Result<ShardSet> {
        let path = dir.join(MANIFEST);
        let text = std::fs::read_to_string(&path).map_err(|e| io_err(&path, e))?;
        let manifest: Manifest = serde_json::from_str(&text)
            .map_err(|e| invalid(path.display().to_string(), e.to_string()))?;
        let bad = |message: String| invalid(path.display().to_string(), message);
        if manifest.format != FORMAT {
            return Err(bad(format!(
                "format {:?}, expected {FORMAT:?}",
                manifest.format
            )));
        }
        if manifest.kind != kind {
            return Err(bad(format!(
                "holds {} samples, not {}",
                manifest.kind.name(),
                kind.name()
            )));
        }
        for e in &manifest.shards {
            if e.file.contains(['/', '\\']) || !dir.join(&e.file).is_file() {
                return Err(bad(format!(
                    "shard {:?} is missing from the folder",
                    e.file
                )));
            }
        }
        let mut train = Vec::new();
        let mut start = 0i64;
        for e in manifest
            .shards
            .iter()
            .filter(|e| e.split == ShardSplit::Train)
        {
            train.push((start, e.clone()));
            start += e.samples as i64;
        }
        let test: usize = manifest
            .shards
            .iter()
            .filter(|e| e.split == ShardSplit::Test)
            .map(|e| e.samples)
            .sum();
        if start as usize != manifest.train || test != manifest.test {
            return Err(bad(format!(
                "the shards hold {start} training and {test} test samples, the manifest says {} and {}",
                manifest.train, manifest.test
            )));
        }
        let mut shape = vec![1i64];
        shape.extend(manifest.sample_shape.iter().map(|&d| d as i64));
        kind.check(
            &Tensor::zeros(&shape[..], (Kind::Float, Device::Cpu)),
            &format!("{}: sample_shape", path.display()),
        )?;
        Ok(ShardSet {
            dir: dir.to_path_buf(),
            manifest,
            train,
            cache: RefCell::new(VecDeque::new()),
        })
    }

    /// Reads one shard's samples `[n, …]`, checked against the manifest.
    fn read(&self, e: &ShardEntry) -> Result<Tensor> {
        let path = self.dir.join(&e.file);
        let npz = lemo_io::Npz::open(&path)?;
        let arr = npz.get("x")?;
        let mut want = vec![e.samples];
        want.extend(&self.manifest.sample_shape);
        let Data::F32(v) = &arr.data else {
            return Err(invalid(
                format!("{}: x", path.display()),
                format!("{} values, expected float32", arr.dtype_name()),
            ));
        };
        if arr.shape != want {
            return Err(PriorError::InputShape {
                what: format!("{}: x", path.display()),
                expected: format!("{want:?} (from {MANIFEST})"),
                found: arr.shape.iter().map(|&d| d as i64).collect(),
            });
        }
        if let Some(i) = v.iter().position(|x| !x.is_finite()) {
            return Err(invalid(
                format!("{}: x", path.display()),
                format!("non-finite value at flat index {i}"),
            ));
        }
        let shape: Vec<i64> = want.iter().map(|&d| d as i64).collect();
        Ok(Tensor::from_slice(v).reshape(&shape[..]))
    }

    /// Training shard `i`, from the cache or read (the cache holds `2 × GROUP_SHARDS` shards).
    fn train_shard(&self, i: usize) -> Result<Rc<Tensor>> {
        if let Some((_, t)) = self.cache.borrow().iter().find(|(k, _)| *k == i) {
            return Ok(t.clone());
        }
        let t = Rc::new(self.read(&self.train[i].1)?);
        let mut cache = self.cache.borrow_mut();
        if cache.len() == 2 * GROUP_SHARDS {
            cache.pop_front();
        }
        cache.push_back((i, t.clone()));
        Ok(t)
    }

    /// The training shard holding global sample `g`, and the index inside it.
    fn locate(&self, g: i64) -> Result<(usize, i64)> {
        let i = self.train.partition_point(|(start, _)| *start <= g);
        match i.checked_sub(1).map(|i| (i, &self.train[i])) {
            Some((i, (start, e))) if g - start < e.samples as i64 => Ok((i, g - start)),
            _ => Err(invalid(
                self.dir.display().to_string(),
                format!("sample {g} is outside the training split"),
            )),
        }
    }
}

impl TrainData for ShardSet {
    fn validate(&self, kind: PriorKind, origin: &str) -> Result<()> {
        if self.manifest.kind != kind {
            return Err(invalid(
                origin,
                format!(
                    "{} holds {} samples, not {}",
                    self.dir.display(),
                    self.manifest.kind.name(),
                    kind.name()
                ),
            ));
        }
        Ok(())
    }

    fn train_len(&self) -> i64 {
        self.manifest.train as i64
    }

    fn epoch_order(&self, seed: u64, epoch: u64) -> Vec<i64> {
        let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x5a4d_0000_0000 ^ epoch.rotate_left(17));
        let mut shards: Vec<usize> = (0..self.train.len()).collect();
        shards.shuffle(&mut rng);
        let mut order = Vec::with_capacity(self.manifest.train);
        for group in shards.chunks(GROUP_SHARDS) {
            let from = order.len();
            for &i in group {
                let (start, e) = &self.train[i];
                order.extend(*start..*start + e.samples as i64);
            }
            order[from..].shuffle(&mut rng);
        }
        order
    }

    fn train_batch(&self, idx: &[i64]) -> Result<Tensor> {
        let mut rows = Vec::with_capacity(idx.len());
        for &g in idx {
            let (i, k) = self.locate(g)?;
            rows.push(self.train_shard(i)?.get(k));
        }
        Ok(Tensor::stack(&rows, 0))
    }

    fn test_losses(
        &self,
        net: &Net,
        cfg: &TrainConfig,
        device: Device,
    ) -> Result<Vec<(&'static str, f64)>> {
        let mut sums: Vec<(&'static str, f64)> = Vec::new();
        let mut n = 0usize;
        for e in self
            .manifest
            .shards
            .iter()
            .filter(|e| e.split == ShardSplit::Test)
        {
            let x = self.read(e)?;
            add_weighted(
                &mut sums,
                test_losses(net, cfg, &x, device)?,
                e.samples as f64,
            );
            n += e.samples;
        }
        Ok(divided(sums, n as f64))
    }
}

/// All samples of one split, stacked (for small shard folders and tests).
pub fn read_split(set: &ShardSet, split: ShardSplit) -> Result<Tensor> {
    let parts = set
        .manifest
        .shards
        .iter()
        .filter(|e| e.split == split)
        .map(|e| set.read(e))
        .collect::<Result<Vec<_>>>()?;
    if parts.is_empty() {
        return Err(invalid(
            set.dir.display().to_string(),
            format!("no {} shards", split.name()),
        ));
    }
    Ok(Tensor::cat(&parts, 0).to_kind(Kind::Float))
}
