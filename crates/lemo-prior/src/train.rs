//! Training recipes of docs/method.md §4.4: losses, PyTorch-exact Adam with savable state, and the training loop.

use std::collections::BTreeMap;

use tch::nn::VarStore;
use tch::{Kind, Tensor};

use crate::checkpoint::NamedTensors;
use crate::nets::{InfillAe, SmoothPrior};
use crate::{PriorError, Result, check_shape};

/// A loss and its named parts (all scalar tensors).
#[derive(Debug)]
pub struct Loss {
    pub total: Tensor,
    pub parts: Vec<(&'static str, Tensor)>,
}

impl Loss {
    pub fn values(&self) -> Vec<(&'static str, f64)> {
        let mut v = vec![("loss", self.total.double_value(&[]))];
        v.extend(self.parts.iter().map(|(n, t)| (*n, t.double_value(&[]))));
        v
    }
}

/// Weight of the latent smoothness term of the smoothness prior (`weight_loss_z_smooth`).
pub const SMOOTH_Z_WEIGHT: f64 = 1000.0;

/// Smoothness prior (docs/method.md §4.4): `mean|V̂ − V| + 1000 · mean((z[…,1:] − z[…,:−1])²)` on the padded velocity image `v`.
pub fn smooth_loss(prior: &SmoothPrior, v: &Tensor) -> Result<Loss> {
    let (rec, z) = prior.forward(v)?;
    let rec_l = (rec - v).abs().mean(Kind::Float);
    let zs = crate::energy::latent_time_diff_sq(&z);
    let total = &rec_l + &zs * SMOOTH_Z_WEIGHT;
    Ok(Loss {
        total,
        parts: vec![("rec_v", rec_l), ("z_smooth", zs)],
    })
}

/// Infilling-prior loss weights (docs/method.md §4.4): body rows, their time difference, contact BCE.
pub const INFILL_WEIGHTS: [f64; 3] = [10.0, 10.0, 1.0];

/// Infilling prior (docs/method.md §4.4): `10·mean|Ŷ−Y|` over padded rows 0..205 + `10·mean|ΔŶ−ΔY|` (time differences, same rows) +
/// `contact_weight · BCEWithLogits` on rows 205..210 (LEMO: `contact_weight` 1, `INFILL_WEIGHTS[2]`).
/// `x` = masked padded input `[B, 4, 210, W]`, `y` = unmasked padded target (channel 0 is used).
pub fn infill_loss(ae: &InfillAe, x: &Tensor, y: &Tensor, contact_weight: f64) -> Result<Loss> {
    check_shape(x, "infill input", &[None, Some(4), Some(210), None])?;
    check_shape(y, "infill target", &[None, None, Some(210), None])?;
    let out = ae.forward(x)?.select(1, 0);
    let y0 = y.select(1, 0);
    let w = out.size()[2];
    let ob = out.narrow(1, 0, 205);
    let yb = y0.narrow(1, 0, 205);
    let body = (&ob - &yb).abs().mean(Kind::Float);
    let d = |t: &Tensor| t.narrow(2, 1, w - 1) - t.narrow(2, 0, w - 1);
    let vel = (d(&ob) - d(&yb)).abs().mean(Kind::Float);
    let cont = out
        .narrow(1, 205, 5)
        .binary_cross_entropy_with_logits::<Tensor>(
            &y0.narrow(1, 205, 5),
            None,
            None,
            tch::Reduction::Mean,
        );
    let [wb, wv, _] = INFILL_WEIGHTS;
    let total = &body * wb + &vel * wv + &cont * contact_weight;
    Ok(Loss {
        total,
        parts: vec![("body", body), ("body_v", vel), ("contact", cont)],
    })
}

/// Adam exactly as `torch.optim.Adam` (single-tensor path, no weight decay, no amsgrad), with its
/// state exposed so that checkpoints resume bit-for-bit.
///
/// `lr_scale` multiplies the learning rate of the named parameters (absent names: 1), as torch's
/// parameter groups with their own `lr` do; empty, the update is torch's single group.
#[derive(Debug)]
pub struct Adam {
    pub lr: f64,
    pub beta1: f64,
    pub beta2: f64,
    pub eps: f64,
    /// Number of steps taken.
    pub step: u64,
    /// Per-parameter learning-rate multipliers, by parameter name.
    pub lr_scale: BTreeMap<String, f64>,
    m: BTreeMap<String, Tensor>,
    v: BTreeMap<String, Tensor>,
}

/// Trainable variables of a var store, by name.
pub fn trainable(vs: &VarStore) -> BTreeMap<String, Tensor> {
    vs.variables()
        .into_iter()
        .filter(|(_, t)| t.requires_grad())
        .collect()
}

impl Adam {
    pub fn new(lr: f64) -> Adam {
        Adam {
            lr,
            beta1: 0.9,
            beta2: 0.999,
            eps: 1e-8,
            step: 0,
            lr_scale: BTreeMap::new(),
            m: BTreeMap::new(),
            v: BTreeMap::new(),
        }
    }

    /// Sets every gradient to zero (or drops it).
    pub fn zero_grad(params: &BTreeMap<String, Tensor>) {
        for p in params.values() {
            let mut g = p.grad();
            if g.defined() {
                let _ = g.zero_();
            }
        }
    }

    /// One update of every parameter that has a gradient.
    pub fn update(&mut self, params: &BTreeMap<String, Tensor>) {
        self.step += 1;
        let t = self.step as f64;
        let bc1 = 1.0 - self.beta1.powf(t);
        let bc2_sqrt = (1.0 - self.beta2.powf(t)).sqrt();
        tch::no_grad(|| {
            for (name, p) in params {
                let g = p.grad();
                if !g.defined() {
                    continue;
                }
                let step_size = self.lr * self.lr_scale.get(name).copied().unwrap_or(1.0) / bc1;
                let m = self.m.entry(name.clone()).or_insert_with(|| p.zeros_like());
                let _ = m.lerp_(&g, 1.0 - self.beta1);
                let v = self.v.entry(name.clone()).or_insert_with(|| p.zeros_like());
                let _ = v.g_mul_scalar_(self.beta2);
                let _ = v.g_add_(&(&g * &g * (1.0 - self.beta2)));
                let denom = v.sqrt().g_div_scalar(bc2_sqrt).g_add_scalar(self.eps);
                let mut p = p.shallow_clone();
                let _ = p.addcdiv_(&(&*m * (-step_size)), &denom);
            }
        });
    }

    /// A deep copy of the state, for rolling back after a non-finite loss.
    pub fn snapshot(&self) -> Adam {
        let copy =
            |m: &BTreeMap<String, Tensor>| m.iter().map(|(k, t)| (k.clone(), t.copy())).collect();
        Adam {
            lr: self.lr,
            beta1: self.beta1,
            beta2: self.beta2,
            eps: self.eps,
            step: self.step,
            lr_scale: self.lr_scale.clone(),
            m: copy(&self.m),
            v: copy(&self.v),
        }
    }

    /// The state as named tensors (`adam.m.<param>`, `adam.v.<param>`) for a checkpoint.
    pub fn state_tensors(&self) -> BTreeMap<String, Tensor> {
        let mut out = BTreeMap::new();
        for (k, t) in &self.m {
            out.insert(format!("adam.m.{k}"), t.shallow_clone());
        }
        for (k, t) in &self.v {
            out.insert(format!("adam.v.{k}"), t.shallow_clone());
        }
        out
    }

    /// Restores the state from a checkpoint (`step` from its metadata).
    pub fn load_state(
        &mut self,
        nt: &NamedTensors,
        params: &BTreeMap<String, Tensor>,
        step: u64,
    ) -> Result<()> {
        let m = nt.with_prefix("adam.m.");
        let v = nt.with_prefix("adam.v.");
        self.m.clear();
        self.v.clear();
        if step > 0 {
            for (name, p) in params {
                let path = nt.paths.first().cloned().unwrap_or_default();
                let get = |map: &BTreeMap<String, Tensor>, which: &str| -> Result<Tensor> {
                    let t = map.get(name).ok_or_else(|| PriorError::Checkpoint {
                        path: path.clone(),
                        message: format!("optimizer state adam.{which}.{name} is missing"),
                    })?;
                    if t.size() != p.size() {
                        return Err(PriorError::Checkpoint {
                            path: path.clone(),
                            message: format!(
                                "optimizer state adam.{which}.{name} has shape {:?}, expected {:?}",
                                t.size(),
                                p.size()
                            ),
                        });
                    }
                    Ok(t.to_kind(p.kind()).to_device(p.device()))
                };
                self.m.insert(name.clone(), get(&m, "m")?);
                self.v.insert(name.clone(), get(&v, "v")?);
            }
        }
        self.step = step;
        Ok(())
    }
}

// ---------------------------------------------------------------------------------------------
// Data sets, masking and the training loop
// ---------------------------------------------------------------------------------------------

use std::path::{Path, PathBuf};

use indicatif::{ProgressBar, ProgressStyle};
use rand::seq::SliceRandom;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use tch::Device;

use crate::checkpoint::save_safetensors;
use crate::energy::PAD;
use crate::nets::VPoserV1;
use lemo_body::MarkerMask;

/// Which prior to train.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[cfg_attr(feature = "clap", derive(clap::ValueEnum))]
#[serde(rename_all = "lowercase")]
pub enum PriorKind {
    /// Smoothness prior: images `[N, 1, 243, T]` of normalised `global_markers` (docs/method.md §3.3).
    Smooth,
    /// Infilling prior: images `[N, 4, 208, W]` of normalised `local_markers_4chan` (docs/method.md §3.4, unpadded).
    Infill,
    /// Pose prior (VPoser v1 shape): rows `[N, 63]` of axis-angle body poses.
    Pose,
}

impl PriorKind {
    pub fn name(self) -> &'static str {
        match self {
            PriorKind::Smooth => "smooth",
            PriorKind::Infill => "infill",
            PriorKind::Pose => "pose",
        }
    }
    /// Checks that `t` is a batch of this prior's samples.
    pub(crate) fn check(self, t: &Tensor, what: &str) -> Result<()> {
        match self {
            PriorKind::Smooth => {
                check_shape(t, what, &[None, Some(1), Some(243), None]).and_then(|_| {
                    if t.size()[3] < 10 {
                        Err(PriorError::InputShape {
                            what: what.into(),
                            expected: "[N, 1, 243, T >= 10]".into(),
                            found: t.size(),
                        })
                    } else {
                        Ok(())
                    }
                })
            }
            PriorKind::Infill => {
                check_shape(t, what, &[None, Some(4), Some(208), None]).and_then(|_| {
                    if t.size()[3] < 9 {
                        Err(PriorError::InputShape {
                            what: what.into(),
                            expected: "[N, 4, 208, W >= 9]".into(),
                            found: t.size(),
                        })
                    } else {
                        Ok(())
                    }
                })
            }
            PriorKind::Pose => check_shape(t, what, &[None, Some(63)]),
        }
    }
}

/// Already-built training data: `train` and `test` tensors (f32), first dimension = samples.
#[derive(Debug)]
pub struct Dataset {
    pub train: Tensor,
    pub test: Tensor,
}

impl Dataset {
    /// Reads an `.npz` with float arrays `train` and `test` (shapes as in [`PriorKind`]).
    pub fn load(path: &Path, kind: PriorKind) -> Result<Dataset> {
        let npz = lemo_io::Npz::open(path)?;
        let get = |key: &str| -> Result<Tensor> {
            let arr = npz.get(key)?;
            let v = arr.to_f64().ok_or_else(|| PriorError::Invalid {
                what: format!("{}: {key}", path.display()),
                message: "not a numeric array".into(),
            })?;
            lemo_io::check_finite(path, key, &v)?;
            let shape: Vec<i64> = arr.shape.iter().map(|&s| s as i64).collect();
            Ok(Tensor::from_slice(&v)
                .to_kind(Kind::Float)
                .reshape(&shape[..]))
        };
        let ds = Dataset {
            train: get("train")?,
            test: get("test")?,
        };
        ds.validate(kind, &path.display().to_string())?;
        Ok(ds)
    }

    /// The dataset with `n` of its training samples, drawn without replacement by a ChaCha stream
    /// of `seed` and kept in their file order (for learning curves); the test split unchanged.
    pub fn subset_train(&self, n: usize, seed: u64) -> Result<Dataset> {
        let have = self.train.size()[0] as usize;
        if n == 0 || n > have {
            return Err(PriorError::Invalid {
                what: "training subset".into(),
                message: format!("{n} samples asked for, the training split has {have}"),
            });
        }
        let mut idx: Vec<i64> = (0..have as i64).collect();
        idx.shuffle(&mut ChaCha8Rng::seed_from_u64(seed ^ 0x5ab5e7));
        let mut keep = idx[..n].to_vec();
        keep.sort_unstable();
        Ok(Dataset {
            train: self.train.index_select(0, &Tensor::from_slice(&keep)),
            test: self.test.shallow_clone(),
        })
    }

    /// Stacks per-clip arrays (e.g. `lemo_motion::repr::Image::to_array()`, shape `[C, H, W]`, or
    /// `[63]` poses) into `[N, …]` train and test tensors, validated for `kind`.
    pub fn from_arrays(
        train: &[lemo_io::Array],
        test: &[lemo_io::Array],
        kind: PriorKind,
    ) -> Result<Dataset> {
        let stack = |items: &[lemo_io::Array], split: &str| -> Result<Tensor> {
            let first = items.first().ok_or_else(|| PriorError::Invalid {
                what: format!("{split} clips"),
                message: "none given".into(),
            })?;
            let mut parts = Vec::with_capacity(items.len());
            for (i, a) in items.iter().enumerate() {
                if a.shape != first.shape {
                    return Err(PriorError::InputShape {
                        what: format!("{split} clip {i}"),
                        expected: format!("{:?}", first.shape),
                        found: a.shape.iter().map(|&s| s as i64).collect(),
                    });
                }
                let v = a.to_f64().ok_or_else(|| PriorError::Invalid {
                    what: format!("{split} clip {i}"),
                    message: "not numeric".into(),
                })?;
                if let Some(j) = v.iter().position(|x| !x.is_finite()) {
                    return Err(PriorError::Invalid {
                        what: format!("{split} clip {i}"),
                        message: format!("non-finite value at flat index {j}"),
                    });
                }
                let shape: Vec<i64> = a.shape.iter().map(|&s| s as i64).collect();
                parts.push(
                    Tensor::from_slice(&v)
                        .to_kind(Kind::Float)
                        .reshape(&shape[..]),
                );
            }
            Ok(Tensor::stack(&parts, 0))
        };
        let ds = Dataset {
            train: stack(train, "train")?,
            test: stack(test, "test")?,
        };
        ds.validate(kind, "clip arrays")?;
        Ok(ds)
    }

    pub fn validate(&self, kind: PriorKind, origin: &str) -> Result<()> {
        kind.check(&self.train, &format!("{origin}: train"))?;
        kind.check(&self.test, &format!("{origin}: test"))?;
        let (a, b) = (self.train.size(), self.test.size());
        if a[1..] != b[1..] {
            return Err(PriorError::InputShape {
                what: format!("{origin}: test (must match train's sample shape)"),
                expected: format!("{:?}", &a[1..]),
                found: b,
            });
        }
        Ok(())
    }
}

/// Training samples that [`train`] draws batches from: held in memory ([`Dataset`]) or streamed
/// from disk ([`crate::shards::ShardSet`]).
pub trait TrainData {
    /// Checks the sample shapes for `kind` (`origin` names the data in errors).
    fn validate(&self, kind: PriorKind, origin: &str) -> Result<()>;
    /// The number of training samples.
    fn train_len(&self) -> i64;
    /// The sample order of `epoch`: a permutation of `0..train_len()` that is a function of
    /// (`seed`, `epoch`) only, so that a resumed run draws the same batches.
    fn epoch_order(&self, seed: u64, epoch: u64) -> Vec<i64>;
    /// The training samples `idx`, stacked along a new first axis.
    fn train_batch(&self, idx: &[i64]) -> Result<Tensor>;
    /// The losses of `net` over the whole test split, averaged per sample.
    fn test_losses(
        &self,
        net: &Net,
        cfg: &TrainConfig,
        device: Device,
    ) -> Result<Vec<(&'static str, f64)>>;
}

impl TrainData for Dataset {
    fn validate(&self, kind: PriorKind, origin: &str) -> Result<()> {
        Dataset::validate(self, kind, origin)
    }
    fn train_len(&self) -> i64 {
        self.train.size()[0]
    }
    fn epoch_order(&self, seed: u64, epoch: u64) -> Vec<i64> {
        let mut perm: Vec<i64> = (0..self.train_len()).collect();
        perm.shuffle(&mut step_rng(seed, 0, epoch));
        perm
    }
    fn train_batch(&self, idx: &[i64]) -> Result<Tensor> {
        Ok(self.train.index_select(0, &Tensor::from_slice(idx)))
    }
    fn test_losses(
        &self,
        net: &Net,
        cfg: &TrainConfig,
        device: Device,
    ) -> Result<Vec<(&'static str, f64)>> {
        test_losses(net, cfg, &self.test, device)
    }
}

/// Real occlusion masks for the infilling prior (docs/method.md §4.4, epochs > 20): 120-frame windows of PROX
/// marker masks (`[frames, 67]`, 1 = visible) with an occluded fraction >= 0.05.
#[derive(Debug)]
pub struct MaskPool {
    /// `[P, 120, 67]` 0/1
    pub windows: Tensor,
}

/// The `mask_markers.npy` files under `dir` (searched recursively), sorted by path.
fn mask_files(dir: &Path) -> Result<Vec<PathBuf>> {
    let mut files = Vec::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        let rd = std::fs::read_dir(&d).map_err(|source| lemo_io::IoError::Io {
            path: d.clone(),
            source,
        })?;
        for e in rd.flatten() {
            let p = e.path();
            if p.is_dir() {
                stack.push(p);
            } else if p.file_name().is_some_and(|n| n == "mask_markers.npy") {
                files.push(p);
            }
        }
    }
    files.sort();
    Ok(files)
}

impl MaskPool {
    pub const WINDOW: i64 = 120;
    pub const MIN_OCCLUDED: f64 = 0.05;

    /// The masks of `path`: a folder holding `<rec>/mask_markers.npy` files (LEMO's layout,
    /// searched recursively, sorted by path) or an `.npz` archive with one mask per key
    /// (`fixtures/lemo/mask_markers.npz`, sorted by key).
    pub fn load(path: &Path) -> Result<MaskPool> {
        let masks: Vec<MarkerMask> = if path.is_dir() {
            mask_files(path)?
                .iter()
                .map(|f| MarkerMask::load(f))
                .collect::<Result<_, _>>()?
        } else {
            MarkerMask::load_archive(path)?
                .into_iter()
                .map(|(_, m)| m)
                .collect()
        };
        let mut wins = Vec::new();
        for m in &masks {
            if m.markers != 67 {
                return Err(PriorError::InputShape {
                    what: path.display().to_string(),
                    expected: "masks [frames, 67]".into(),
                    found: vec![m.frames as i64, m.markers as i64],
                });
            }
            for w in m.windows(Self::WINDOW as usize, Self::MIN_OCCLUDED) {
                let v: Vec<f32> = w
                    .visible
                    .iter()
                    .map(|&b| if b { 1.0 } else { 0.0 })
                    .collect();
                wins.push(Tensor::from_slice(&v).reshape([Self::WINDOW, 67]));
            }
        }
        if wins.is_empty() {
            return Err(PriorError::Invalid {
                what: path.display().to_string(),
                message: "no 120-frame mask window with >= 5% occlusion found".into(),
            });
        }
        Ok(MaskPool {
            windows: Tensor::stack(&wins, 0),
        })
    }

    /// Channel-0 masks `[B, 208, width]` from `b` distinct windows drawn with `rng` (docs/method.md §4.4).
    /// `b` distinct windows cropped to `width` frames as channel-0 masks `[b, 208, width]`.
    pub fn draw(&self, rng: &mut ChaCha8Rng, b: usize, width: i64) -> Result<Tensor> {
        let p = self.windows.size()[0] as usize;
        if b > p || width > Self::WINDOW {
            return Err(PriorError::Invalid {
                what: "occlusion masks".into(),
                message: format!(
                    "need {b} windows of {width} frames, the pool has {p} of {}",
                    Self::WINDOW
                ),
            });
        }
        let mut idx: Vec<i64> = (0..p as i64).collect();
        idx.shuffle(rng);
        let w = self
            .windows
            .index_select(0, &Tensor::from_slice(&idx[..b]))
            .narrow(1, 0, width); // [B, W, 67]
        let w = w.transpose(1, 2); // [B, 67, W]
        let markers = w
            .unsqueeze(2)
            .expand([b as i64, 67, 3, width], false)
            .reshape([b as i64, 201, width]);
        let ones = Tensor::ones([b as i64, 3, width], (Kind::Float, Device::Cpu));
        let left = w.select(1, 16) * w.select(1, 30);
        let right = w.select(1, 47) * w.select(1, 60);
        let contact = Tensor::stack(
            &[left.shallow_clone(), right.shallow_clone(), left, right],
            1,
        );
        Ok(Tensor::cat(&[ones, markers, contact], 1))
    }
}

/// Random-marker masks of docs/method.md §4.4 (epochs 0–20 and the test loss): one `n ∈ [1, 6]` per batch, `n`
/// markers per sample (repeats allowed) zeroed in all frames, plus the matching contact rows.
fn random_marker_masks(rng: &mut ChaCha8Rng, b: usize) -> Tensor {
    let n = rng.random_range(1..=6usize);
    let mut m = vec![1.0f32; b * 208];
    for s in 0..b {
        for _ in 0..n {
            let k = rng.random_range(0..67usize);
            for r in 0..3 {
                m[s * 208 + 3 + 3 * k + r] = 0.0;
            }
            if k == 16 || k == 30 {
                m[s * 208 + 204] = 0.0;
                m[s * 208 + 206] = 0.0;
            }
            if k == 47 || k == 60 {
                m[s * 208 + 205] = 0.0;
                m[s * 208 + 207] = 0.0;
            }
        }
    }
    Tensor::from_slice(&m).reshape([b as i64, 208, 1])
}

/// LEMO's `num_epoch` (../shared/reference/lemo-priors.md §3.2): effectively "until stopped"; a
/// run is stopped by hand and continued with [`Start::Resume`].
pub const LEMO_EPOCHS: u64 = 100_000;

/// A named training configuration.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "clap", derive(clap::ValueEnum))]
pub enum Recipe {
    /// LEMO's released runs: Adam lr 1e-4, batch 60 (smooth) or 120 (infill), 100,000 epochs
    /// (until stopped), the test loss every 500 steps and a checkpoint every 1,000; for infill,
    /// random-marker masks up to epoch 20 and PROX masks after.
    Lemo,
    /// The recipe of the weights shipped in `fixtures/priors/` (docs/priors.md, "Shipped
    /// weights"), for the few shipped clips, each within 10 minutes on 2 cores: pose batch 128,
    /// lr 1e-3, 300 epochs; infill batch 5, lr 1e-3, 45 epochs, random-marker masks up to epoch
    /// 10, contact weight 10 (chosen on a validation clip of the training motions); smooth batch
    /// 10, lr 1e-3, 12 epochs. The rest is LEMO's.
    Ship,
}

/// Training options (one struct per run; validated by [`TrainConfig::validate`]).
#[derive(Clone, Debug, serde::Serialize, serde::Deserialize)]
pub struct TrainConfig {
    pub kind: PriorKind,
    /// Passes over the training set.
    pub epochs: u64,
    /// Stop after this many optimiser steps in total (across resumes), if set.
    pub max_steps: Option<u64>,
    pub batch_size: usize,
    pub lr: f64,
    pub seed: u64,
    pub checkpoint_every: u64,
    pub test_every: u64,
    /// Infilling prior: epochs `<= random_mask_epochs` use random markers, later ones real masks.
    pub random_mask_epochs: u64,
    /// Smoothness prior latent channels (64 as released, or 256).
    pub z_channels: i64,
    /// VPoser training: KL weight.
    pub kl_weight: f64,
    /// Infilling prior: weight of the contact BCE (LEMO: 1; the body terms weigh 10 and 10).
    /// Checkpoints written before the option existed read as LEMO's 1.
    #[serde(default = "lemo_contact_weight")]
    pub contact_weight: f64,
}

fn lemo_contact_weight() -> f64 {
    INFILL_WEIGHTS[2]
}

impl TrainConfig {
    /// LEMO's defaults for `kind` (docs/method.md §4.4): lr 1e-4; batch 60 (smooth), 120 (infill, released run).
    pub fn lemo(kind: PriorKind) -> TrainConfig {
        TrainConfig {
            kind,
            epochs: 1,
            max_steps: None,
            batch_size: match kind {
                PriorKind::Smooth => 60,
                PriorKind::Infill => 120,
                PriorKind::Pose => 128,
            },
            lr: match kind {
                PriorKind::Pose => 1e-3,
                _ => 1e-4,
            },
            seed: 0,
            checkpoint_every: 1000,
            test_every: 500,
            random_mask_epochs: 20,
            z_channels: 64,
            kl_weight: 5e-3,
            contact_weight: lemo_contact_weight(),
        }
    }

    /// The configuration of `recipe` for `kind`.
    pub fn recipe(kind: PriorKind, recipe: Recipe) -> TrainConfig {
        match recipe {
            Recipe::Lemo => TrainConfig {
                epochs: LEMO_EPOCHS,
                ..TrainConfig::lemo(kind)
            },
            Recipe::Ship => {
                let lemo = TrainConfig::lemo(kind);
                match kind {
                    PriorKind::Pose => TrainConfig {
                        epochs: 300,
                        ..lemo
                    },
                    PriorKind::Infill => TrainConfig {
                        epochs: 45,
                        batch_size: 5,
                        lr: 1e-3,
                        random_mask_epochs: 10,
                        contact_weight: 10.0,
                        ..lemo
                    },
                    PriorKind::Smooth => TrainConfig {
                        epochs: 12,
                        batch_size: 10,
                        lr: 1e-3,
                        ..lemo
                    },
                }
            }
        }
    }

    pub fn validate(&self) -> Result<()> {
        let bad = |what: &str, message: String| {
            Err(PriorError::Invalid {
                what: format!("training config: {what}"),
                message,
            })
        };
        if self.batch_size == 0 {
            return bad("batch_size", "must be >= 1".into());
        }
        if !(self.lr.is_finite() && self.lr > 0.0) {
            return bad("lr", format!("must be a positive number, got {}", self.lr));
        }
        if !(self.contact_weight.is_finite() && self.contact_weight >= 0.0) {
            return bad(
                "contact_weight",
                format!("must be a number >= 0, got {}", self.contact_weight),
            );
        }
        if self.checkpoint_every == 0 || self.test_every == 0 {
            return bad("checkpoint_every / test_every", "must be >= 1".into());
        }
        if self.kind == PriorKind::Smooth && self.z_channels != 64 && self.z_channels != 256 {
            return bad(
                "z_channels",
                format!("must be 64 or 256, got {}", self.z_channels),
            );
        }
        Ok(())
    }
}

/// The network being trained, with its var store.
#[derive(Debug)]
pub enum Net {
    Smooth(SmoothPrior),
    Infill(InfillAe),
    Pose(VPoserV1),
}

/// Builds the network of `cfg.kind` with PyTorch's default initialisation distribution
/// (weights and biases uniform in ±1/√fan_in, fan_in = `size(1)·receptive field` of the weight;
/// batch-norm scale 1, shift 0), drawn from a ChaCha stream of `seed` (independent of libtorch's
/// global generator, so that a run is reproducible whatever else the process does).
pub fn build_net(cfg: &TrainConfig, device: Device) -> Result<(VarStore, Net)> {
    let vs = VarStore::new(device);
    let net = match cfg.kind {
        PriorKind::Smooth => Net::Smooth(SmoothPrior::new(&vs.root(), cfg.z_channels)?),
        PriorKind::Infill => Net::Infill(InfillAe::new(&vs.root())),
        PriorKind::Pose => Net::Pose(VPoserV1::new(&vs.root())),
    };
    init_params(&vs, cfg.seed);
    Ok((vs, net))
}

fn init_params(vs: &VarStore, seed: u64) {
    let vars = trainable(vs);
    let mut rng = step_rng(seed, 3, 0);
    tch::no_grad(|| {
        for (name, var) in &vars {
            let (stem, leaf) = name.rsplit_once('.').unwrap_or(("", name.as_str()));
            if stem.contains("_bn") {
                continue; // batch norm keeps 1 / 0
            }
            let weight = if leaf == "bias" {
                vars.get(&format!("{stem}.weight"))
            } else {
                Some(var)
            };
            let Some(w) = weight else { continue };
            let size = w.size();
            if size.len() < 2 {
                continue;
            }
            let fan_in: i64 = size[1] * size[2..].iter().product::<i64>();
            let bound = 1.0 / (fan_in as f64).sqrt();
            let n = var.numel();
            let vals: Vec<f32> = (0..n)
                .map(|_| rng.random_range(-bound..bound) as f32)
                .collect();
            let mut v = var.shallow_clone();
            v.copy_(
                &Tensor::from_slice(&vals)
                    .reshape(var.size())
                    .to_device(var.device()),
            );
        }
    });
}

/// Per-step random stream: independent of how the run was split by resumes.
fn step_rng(seed: u64, stream: u64, step: u64) -> ChaCha8Rng {
    let mut r = ChaCha8Rng::seed_from_u64(seed);
    r.set_stream(stream);
    r.set_word_pos(u128::from(step) << 20);
    r
}

/// Loss of one batch (`train` selects the training masking schedule and dropout).
pub fn batch_loss(
    net: &Net,
    cfg: &TrainConfig,
    batch: &Tensor,
    epoch: u64,
    rng: &mut ChaCha8Rng,
    masks: Option<&MaskPool>,
    train: bool,
) -> Result<Loss> {
    let device = batch.device();
    match net {
        Net::Smooth(p) => {
            let t = batch.size()[3];
            let v = (batch.narrow(3, 1, t - 1) - batch.narrow(3, 0, t - 1)).reflection_pad2d(PAD);
            smooth_loss(p, &v)
        }
        Net::Infill(ae) => {
            let b = batch.size()[0] as usize;
            let w = batch.size()[3];
            let mask = match masks {
                Some(pool) if train && epoch > cfg.random_mask_epochs => pool.draw(rng, b, w)?,
                _ => random_marker_masks(rng, b),
            }
            .to_device(device);
            let x0 = batch.select(1, 0) * mask;
            let x = Tensor::cat(&[x0.unsqueeze(1), batch.narrow(1, 1, 3)], 1).reflection_pad2d(PAD);
            let y = batch.reflection_pad2d(PAD);
            infill_loss(ae, &x, &y, cfg.contact_weight)
        }
        Net::Pose(vp) => {
            let b = batch.size()[0];
            let (mu, sigma) = vp.encode(batch, train)?;
            let z = if train {
                &mu + &sigma * mu.randn_like()
            } else {
                mu.shallow_clone()
            };
            let r6 = vp.decode_6d(&z, train)?.reshape([b, vp.num_joints, 6]);
            let rec = lemo_body::rotation::rot6d_to_matrix(&r6);
            let gt =
                lemo_body::rotation::axis_angle_to_matrix(&batch.reshape([b, vp.num_joints, 3]));
            let rec_l = (rec - gt).square().mean(Kind::Float);
            // KL(N(mu, sigma) || N(0, 1)), mean over latent entries
            let kl = ((&sigma.square() + mu.square() - 1.0) * 0.5 - sigma.clamp_min(1e-12).log())
                .mean(Kind::Float);
            let total = &rec_l + &kl * cfg.kl_weight;
            Ok(Loss {
                total,
                parts: vec![("matrot", rec_l), ("kl", kl)],
            })
        }
    }
}

/// Mean losses over the whole test split (every sample once, fixed masks).
pub fn test_losses(
    net: &Net,
    cfg: &TrainConfig,
    test: &Tensor,
    device: Device,
) -> Result<Vec<(&'static str, f64)>> {
    let n = test.size()[0];
    let bs = cfg.batch_size as i64;
    let mut rng = step_rng(cfg.seed, 2, 0);
    let mut sums: Vec<(&'static str, f64)> = Vec::new();
    let mut i = 0;
    while i < n {
        let len = bs.min(n - i);
        let batch = test.narrow(0, i, len).to_device(device);
        let l = tch::no_grad(|| batch_loss(net, cfg, &batch, 0, &mut rng, None, false))?;
        add_weighted(&mut sums, l.values(), len as f64);
        i += len;
    }
    Ok(divided(sums, n as f64))
}

/// Adds `values` (named losses of one part of a split) with weight `w` (its sample count) to
/// `sums`, named in the order of the first part.
pub(crate) fn add_weighted(
    sums: &mut Vec<(&'static str, f64)>,
    values: Vec<(&'static str, f64)>,
    w: f64,
) {
    for (j, (name, v)) in values.into_iter().enumerate() {
        if sums.len() <= j {
            sums.push((name, 0.0));
        }
        sums[j].1 += v * w;
    }
}

/// The per-sample means of weighted sums over `n` samples.
pub(crate) fn divided(sums: Vec<(&'static str, f64)>, n: f64) -> Vec<(&'static str, f64)> {
    sums.into_iter().map(|(k, v)| (k, v / n.max(1.0))).collect()
}

/// Where a run keeps its files.
#[derive(Clone, Debug)]
pub struct RunDir {
    pub dir: PathBuf,
}

impl RunDir {
    /// Parameters + optimiser state + step (for `--resume`).
    pub fn checkpoint(&self) -> PathBuf {
        self.dir.join("checkpoint.safetensors")
    }
    /// Parameters only, LEMO names (what the other tools load).
    pub fn weights(&self) -> PathBuf {
        self.dir.join("weights.safetensors")
    }
    /// One JSON object per line: train losses and test losses.
    pub fn log(&self) -> PathBuf {
        self.dir.join("log.jsonl")
    }
    /// The files a run writes (the checkpoint, the weights, the log).
    pub fn files(&self) -> [PathBuf; 3] {
        [self.checkpoint(), self.weights(), self.log()]
    }

    /// Prepares the folder for a run that starts as `start` says: a fresh run needs a folder
    /// without an earlier run's files ([`PriorError::RunInUse`] names the first one found); a
    /// replacing run deletes them first; a resumed run keeps them.
    pub fn prepare(&self, start: Start) -> Result<()> {
        let io = |path: &Path, source| lemo_io::IoError::Io {
            path: path.to_path_buf(),
            source,
        };
        std::fs::create_dir_all(&self.dir).map_err(|e| io(&self.dir, e))?;
        match start {
            Start::Resume => Ok(()),
            Start::Fresh => match self.files().into_iter().find(|f| f.exists()) {
                Some(path) => Err(PriorError::RunInUse { path }),
                None => Ok(()),
            },
            Start::Replace => {
                for f in self.files().iter().filter(|f| f.exists()) {
                    std::fs::remove_file(f).map_err(|e| io(f, e))?;
                }
                Ok(())
            }
        }
    }
}

/// What a finished run reports.
#[derive(Debug, Clone)]
pub struct TrainSummary {
    pub steps: u64,
    pub steps_this_run: u64,
    /// Training-step throughput of this run: clips over the wall time of the steps themselves
    /// (batch, forward, backward, update), without test evaluations and checkpoint writes.
    pub clips_per_s: f64,
    /// Wall time of this run, everything included.
    pub seconds: f64,
    pub last_train: Vec<(&'static str, f64)>,
    pub last_test: Vec<(&'static str, f64)>,
}

fn save_checkpoint(
    run: &RunDir,
    vs: &VarStore,
    adam: &Adam,
    cfg: &TrainConfig,
    epoch: u64,
) -> Result<()> {
    let params = crate::checkpoint::var_store_tensors(vs);
    let mut all: BTreeMap<String, Tensor> = params
        .iter()
        .map(|(k, t)| (k.clone(), t.shallow_clone()))
        .collect();
    all.extend(adam.state_tensors());
    let mut meta = BTreeMap::new();
    meta.insert("step".to_string(), adam.step.to_string());
    meta.insert("epoch".to_string(), epoch.to_string());
    meta.insert("kind".to_string(), cfg.kind.name().to_string());
    meta.insert(
        "config".to_string(),
        serde_json::to_string(cfg).unwrap_or_default(),
    );
    save_safetensors(&run.checkpoint(), &all, &meta)?;
    let mut wmeta = BTreeMap::new();
    wmeta.insert("kind".to_string(), cfg.kind.name().to_string());
    wmeta.insert("step".to_string(), adam.step.to_string());
    save_safetensors(&run.weights(), &params, &wmeta)
}

fn append_log(run: &RunDir, line: &serde_json::Value) -> Result<()> {
    use std::io::Write;
    let path = run.log();
    let mut f = std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(&path)
        .map_err(|source| lemo_io::IoError::Io {
            path: path.clone(),
            source,
        })?;
    writeln!(f, "{line}").map_err(|source| lemo_io::IoError::Io { path, source })?;
    Ok(())
}

fn losses_json(v: &[(&'static str, f64)]) -> serde_json::Value {
    serde_json::Value::Object(
        v.iter()
            .map(|(k, x)| (k.to_string(), serde_json::json!(x)))
            .collect(),
    )
}

/// Whether a run starts from scratch or continues from its checkpoint.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Start {
    /// From scratch, into a folder that holds no earlier run.
    Fresh,
    /// From scratch, after deleting the earlier run's checkpoint, weights and log in the folder.
    Replace,
    /// From `run/checkpoint.safetensors`, exactly (parameters, Adam state, step).
    Resume,
}

/// Whether a progress bar is drawn.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Display {
    ProgressBar,
    Quiet,
}

/// How [`train`] runs.
#[derive(Clone, Copy, Debug)]
pub struct TrainOptions {
    pub device: Device,
    pub start: Start,
    pub display: Display,
}

impl TrainOptions {
    /// On `device`, without a progress bar.
    pub fn quiet(device: Device, start: Start) -> TrainOptions {
        TrainOptions {
            device,
            start,
            display: Display::Quiet,
        }
    }
}

/// Steps per epoch (the last incomplete batch is dropped, as LEMO's loader does).
fn steps_per_epoch(cfg: &TrainConfig, data: &dyn TrainData) -> Result<u64> {
    let n = data.train_len() as u64;
    let bs = cfg.batch_size as u64;
    if n / bs == 0 {
        return Err(PriorError::Invalid {
            what: "training data".into(),
            message: format!("{n} training samples < batch size {bs}"),
        });
    }
    Ok(n / bs)
}

/// Loads `run`'s checkpoint into the network and the optimiser (its kind must be `cfg.kind`).
fn resume_from(
    run: &RunDir,
    cfg: &TrainConfig,
    vs: &mut VarStore,
    adam: &mut Adam,
    params: &BTreeMap<String, Tensor>,
) -> Result<()> {
    let path = run.checkpoint();
    let nt = NamedTensors::read(&path)?;
    let step: u64 = nt
        .metadata
        .get("step")
        .and_then(|s| s.parse().ok())
        .ok_or_else(|| PriorError::Checkpoint {
            path: path.clone(),
            message: "metadata `step` is missing".into(),
        })?;
    if nt.metadata.get("kind").map(String::as_str) != Some(cfg.kind.name()) {
        return Err(PriorError::Checkpoint {
            path,
            message: format!(
                "is a {:?} checkpoint, not {}",
                nt.metadata.get("kind"),
                cfg.kind.name()
            ),
        });
    }
    nt.load_into(vs, cfg.kind.name(), |k| k.starts_with("adam."))?;
    adam.load_state(&nt, params, step)
}

fn training_bar(display: Display, cfg: &TrainConfig, total: u64, start: u64) -> ProgressBar {
    let bar = if display == Display::ProgressBar {
        ProgressBar::new(total)
    } else {
        ProgressBar::hidden()
    };
    bar.set_style(
        ProgressStyle::with_template("{prefix} [{bar:30}] {pos}/{len} {per_sec} ETA {eta} {msg}")
            .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    bar.set_prefix(format!("train {}", cfg.kind.name()));
    bar.set_position(start);
    bar
}

/// The error of a non-finite loss: which loss, its value, the step and the last checkpoint.
fn non_finite(run: &RunDir, which: &str, value: f64, step: u64) -> PriorError {
    let ck = run.checkpoint();
    let checkpoint = if ck.exists() {
        ck.display().to_string()
    } else {
        "none (no checkpoint was written yet)".to_string()
    };
    PriorError::NonFiniteLoss {
        which: which.to_string(),
        value,
        step,
        checkpoint,
    }
}

/// Trains `cfg.kind` on `data`, writing into `run` (prepared by [`RunDir::prepare`]: a fresh run
/// never mixes its files with an earlier run's). With [`Start::Resume`], continues from
/// `run/checkpoint.safetensors` exactly (parameters, Adam state, step; data order and masks are
/// functions of (seed, step)). A non-finite loss stops the run with
/// [`PriorError::NonFiniteLoss`], leaving the last checkpoint as it was.
pub fn train(
    cfg: &TrainConfig,
    data: &dyn TrainData,
    masks: Option<&MaskPool>,
    run: &RunDir,
    opts: &TrainOptions,
) -> Result<TrainSummary> {
    cfg.validate()?;
    data.validate(cfg.kind, "training data")?;
    if cfg.kind == PriorKind::Infill && masks.is_none() && cfg.epochs > cfg.random_mask_epochs + 1 {
        eprintln!(
            "warning: no occlusion masks given: all epochs of the infilling prior use random-marker masks"
        );
    }
    let per_epoch = steps_per_epoch(cfg, data)?;
    run.prepare(opts.start)?;
    let (mut vs, net) = build_net(cfg, opts.device)?;
    let params = trainable(&vs);
    let mut adam = Adam::new(cfg.lr);
    if opts.start == Start::Resume {
        resume_from(run, cfg, &mut vs, &mut adam, &params)?;
    }
    let total = cfg
        .epochs
        .saturating_mul(per_epoch)
        .min(cfg.max_steps.unwrap_or(u64::MAX));
    let start = adam.step;
    let bar = training_bar(opts.display, cfg, total, start);
    let clock = std::time::Instant::now();
    let (mut last_train, mut last_test) = (Vec::new(), Vec::new());
    let mut order: Option<(u64, Vec<i64>)> = None;
    let mut step_secs = 0.0;
    while adam.step < total {
        let step_clock = std::time::Instant::now();
        let step = adam.step;
        let epoch = step / per_epoch;
        if order.as_ref().is_none_or(|(e, _)| *e != epoch) {
            order = Some((epoch, data.epoch_order(cfg.seed, epoch)));
        }
        let perm = order
            .as_ref()
            .map(|(_, p)| p.as_slice())
            .unwrap_or_default();
        let i = (step % per_epoch) as usize * cfg.batch_size;
        let batch = data
            .train_batch(&perm[i..i + cfg.batch_size])?
            .to_device(opts.device);
        tch::manual_seed((cfg.seed ^ 0x5eed).wrapping_add(step) as i64);
        let loss = batch_loss(
            &net,
            cfg,
            &batch,
            epoch,
            &mut step_rng(cfg.seed, 1, step),
            masks,
            true,
        )?;
        let values = loss.values();
        if let Some((which, v)) = values.iter().find(|(_, v)| !v.is_finite()) {
            bar.abandon();
            return Err(non_finite(run, which, *v, step));
        }
        Adam::zero_grad(&params);
        loss.total.backward();
        adam.update(&params);
        step_secs += step_clock.elapsed().as_secs_f64();
        last_train = values;
        let done = adam.step;
        bar.set_position(done);
        if done.is_multiple_of(cfg.test_every) || done == total {
            last_test = data.test_losses(&net, cfg, opts.device)?;
            let line = serde_json::json!({"step": done, "epoch": epoch, "train": losses_json(&last_train), "test": losses_json(&last_test)});
            append_log(run, &line)?;
        }
        let msg: Vec<String> = last_train
            .iter()
            .map(|(k, v)| format!("{k} {v:.4e}"))
            .collect();
        let tmsg = last_test
            .first()
            .map(|(_, v)| format!(" | test {v:.4e}"))
            .unwrap_or_default();
        bar.set_message(format!("{}{tmsg}", msg.join(" ")));
        if done.is_multiple_of(cfg.checkpoint_every) || done == total {
            save_checkpoint(run, &vs, &adam, cfg, epoch)?;
        }
    }
    bar.finish();
    let steps_this_run = adam.step - start;
    if steps_this_run == 0 && opts.start != Start::Resume {
        // a fresh run of 0 steps (`max_steps` 0): the initialised network, as the summary
        // promises
        save_checkpoint(run, &vs, &adam, cfg, 0)?;
    }
    let secs = clock.elapsed().as_secs_f64();
    Ok(TrainSummary {
        steps: adam.step,
        steps_this_run,
        clips_per_s: (steps_this_run * cfg.batch_size as u64) as f64 / step_secs.max(1e-9),
        seconds: secs,
        last_train,
        last_test,
    })
}
