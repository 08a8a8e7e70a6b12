//! `lemo prior …`: the motion priors (crate `lemo-prior`).

use std::path::PathBuf;

use anyhow::{Context, bail};
use clap::{Args, Subcommand};

use crate::args::DeviceArg;
use lemo_prior::energy::SmoothEnergy;
use lemo_prior::shards::ShardSet;
use lemo_prior::train::{
    Dataset, Display, MaskPool, PriorKind, Recipe, RunDir, Start, TrainConfig, TrainData,
};
use tch::{Kind, Tensor};

#[derive(Subcommand, Debug)]
pub enum PriorCmd {
    /// E_smooth of one motion (docs/method.md §4.1): prints {"e_smooth": …}.
    SmoothEnergy(SmoothEnergyArgs),
    /// Train a prior (docs/method.md §4.4) on an .npz of built clip images (keys `train`, `test`).
    Train(TrainArgs),
    /// Build training data from motions: for smooth / infill, LEMO's 4 s / 30 fps clips posed on
    /// a body model, markers read off the mesh, `global_markers` / `local_markers_4chan` images
    /// normalised with statistics computed on the training clips (written beside the output as
    /// `<out>_stats.npz`); for pose, the body poses of every frame. Writes `train` and `test` (the
    /// last `--test-clips` clips; for pose, the frames of the last motion file).
    Dataset(DatasetArgs),
    /// Copy weights to a `.safetensors` file, optionally as float16 (half the size; loading
    /// widens them to float32) — how the shipped weights in fixtures/priors were made.
    Export(ExportArgs),
    /// How good trained weights are on a dataset's test split: infill — occluded-marker error of
    /// the network against linear interpolation under real PROX occlusion masks; smooth — E_smooth
    /// of the clips against the same clips with jitter. Prints JSON.
    Evaluate(EvaluateArgs),
}

#[derive(Args, Debug)]
pub struct EvaluateArgs {
    /// smooth or infill.
    #[arg(value_enum)]
    pub kind: PriorKind,
    /// Weight files (.safetensors / .npz).
    #[arg(long, required = true)]
    pub weights: Vec<PathBuf>,
    /// Dataset (.npz or shard folder from `lemo prior dataset`); its test split is evaluated.
    #[arg(long)]
    pub data: PathBuf,
    /// The dataset's statistics, for metres (default: `<data>_stats.npz` beside an .npz, the
    /// folder's `stats.npz` for a shard folder).
    #[arg(long)]
    pub stats: Option<PathBuf>,
    /// Infill: folder of PROX `mask_markers.npy` files.
    #[arg(long)]
    pub masks: Option<PathBuf>,
    /// Infill: masks drawn per clip.
    #[arg(long, default_value_t = 8)]
    pub draws: usize,
    /// Smooth: jitter added to the marker positions, metres (standard deviation).
    #[arg(long, default_value_t = 0.01)]
    pub jitter_m: f64,
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
}

#[derive(Args, Debug)]
pub struct ExportArgs {
    /// Weight files (.safetensors or .npz).
    #[arg(long, required = true)]
    pub weights: Vec<PathBuf>,
    /// Output .safetensors.
    #[arg(long)]
    pub out: PathBuf,
    /// Store floating-point tensors as float16.
    #[arg(long)]
    pub half: bool,
}

#[derive(Args, Debug)]
#[command(group(clap::ArgGroup::new("source").required(true).args(["motion", "amass_root"])))]
pub struct DatasetArgs {
    /// smooth or infill.
    #[arg(value_enum)]
    pub kind: PriorKind,
    /// Motion files (AMASS SMPL-X G or SMPL+H G .npz, Z-up), built in memory into one .npz.
    #[arg(long, num_args = 1..)]
    pub motion: Vec<PathBuf>,
    /// An AMASS root (`ROOT/<dataset>/…/*_poses.npz` or `*_stageii.npz`), split by sub-dataset
    /// (LEMO's lists unless --train-datasets / --test-datasets are given) and streamed into a
    /// folder of shards (--out): for corpora that do not fit in memory. Train with
    /// `lemo prior train --data OUT`.
    #[arg(long, conflicts_with_all = ["motion", "test_clips"])]
    pub amass_root: Option<PathBuf>,
    /// With --amass-root: the training sub-datasets (default: LEMO's 12).
    #[arg(long, value_delimiter = ',', requires = "amass_root")]
    pub train_datasets: Vec<String>,
    /// With --amass-root: the test sub-datasets (default: LEMO's TCD_handMocap, TotalCapture, SFU).
    #[arg(long, value_delimiter = ',', requires = "amass_root")]
    pub test_datasets: Vec<String>,
    /// SMPL-X-layout body model the motions are for (with --amass-root: the neutral model, used
    /// for genders without their own).
    #[arg(long)]
    pub model: Option<PathBuf>,
    /// With --amass-root: the model for files whose gender is male.
    #[arg(long, requires = "amass_root")]
    pub model_male: Option<PathBuf>,
    /// With --amass-root: the model for files whose gender is female.
    #[arg(long, requires = "amass_root")]
    pub model_female: Option<PathBuf>,
    /// Marker set JSON: 81 markers (SSM2 + hand/face) for smooth, 67 (SSM2) for infill (unused
    /// for pose).
    #[arg(long)]
    pub markers: Option<PathBuf>,
    /// Output .npz (--motion) or a new shard folder (--amass-root).
    #[arg(long)]
    pub out: PathBuf,
    /// Clips held out as the test split (the last non-overlapping ones of the last motion file;
    /// not with --amass-root, whose test split is the test sub-datasets).
    #[arg(long)]
    pub test_clips: Option<usize>,
    /// With --amass-root: samples per shard (default: about 64 MB of them).
    #[arg(long, requires = "amass_root")]
    pub shard_samples: Option<usize>,
    /// Training clips start every this many frames (30 fps); 120 = LEMO's non-overlapping clips.
    /// Smaller strides augment a small motion set with overlapping clips; training clips that
    /// overlap a test clip are dropped. Must divide 120.
    #[arg(long, default_value_t = 120)]
    pub stride: usize,
    /// Also add the left-right mirrored copy of every training motion (smooth, infill, pose).
    #[arg(long)]
    pub mirror: bool,
    /// Also add copies of every training motion played at these speeds (e.g. 0.8,1.2; each in
    /// 0.5..=2, not 1; smooth and infill). Copies of held-out frames never reach the training split.
    #[arg(long, value_delimiter = ',')]
    pub speeds: Vec<f64>,
}

#[derive(Args, Debug)]
pub struct SmoothEnergyArgs {
    /// Encoder weights: LEMO's Enc_last_model.npz or a .safetensors (repeatable).
    #[arg(long, required = true)]
    pub weights: Vec<PathBuf>,
    /// Normalisation statistics (preprocess_stats_smooth_withHand_global_markers.npz).
    #[arg(long)]
    pub stats: PathBuf,
    /// Markers [T, 81, 3] (.npy, world, metres; SSM2_withhand order).
    #[arg(long)]
    pub markers: PathBuf,
    /// Joints [T, >=3, 3] (.npy, SMPL-X order: pelvis, left hip, right hip first).
    #[arg(long)]
    pub joints: PathBuf,
    #[arg(long, value_enum, default_value_t = DeviceArg::Cpu)]
    pub device: DeviceArg,
}

#[derive(Args, Debug)]
pub struct TrainArgs {
    #[arg(value_enum)]
    pub kind: PriorKind,
    /// .npz with `train` and `test` arrays: smooth [N,1,243,T] normalised global_markers;
    /// infill [N,4,208,W] normalised local_markers_4chan; pose [N,63] axis-angle body poses.
    /// Or a shard folder from `lemo prior dataset --amass-root`, streamed from disk.
    #[arg(long)]
    pub data: PathBuf,
    /// Run folder (checkpoint.safetensors, weights.safetensors, log.jsonl).
    #[arg(long)]
    pub out: PathBuf,
    /// A named configuration (`lemo`: LEMO's released runs, 100,000 epochs, i.e. until stopped
    /// and resumed; `ship`: the recipe of the weights in fixtures/priors/, docs/priors.md); the
    /// flags below override its values.
    #[arg(long, value_enum)]
    pub recipe: Option<Recipe>,
    /// Default: 1, or the recipe's.
    #[arg(long)]
    pub epochs: Option<u64>,
    /// Stop after this many optimiser steps in total.
    #[arg(long)]
    pub max_steps: Option<u64>,
    /// Default: the recipe's, else LEMO's (60 smooth, 120 infill), 128 pose.
    #[arg(long)]
    pub batch_size: Option<usize>,
    /// Default: the recipe's, else 1e-4 (LEMO), 1e-3 pose.
    #[arg(long)]
    pub lr: Option<f64>,
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    #[arg(long, default_value_t = 1000)]
    pub checkpoint_every: u64,
    #[arg(long, default_value_t = 500)]
    pub test_every: u64,
    /// Infill: folder of PROX `mask_markers/<seq>/mask_markers.npy` used after the random-mask epochs.
    #[arg(long)]
    pub masks: Option<PathBuf>,
    /// Infill: epochs <= this use random markers. Default: the recipe's, else LEMO's 20.
    #[arg(long)]
    pub random_mask_epochs: Option<u64>,
    /// Smoothness prior latent channels (64 or 256).
    #[arg(long, default_value_t = 64)]
    pub z_channels: i64,
    /// Infill: weight of the contact BCE against the body terms' 10 + 10. Default: the
    /// recipe's, else LEMO's 1.
    #[arg(long)]
    pub contact_weight: Option<f64>,
    /// Train on this many of the dataset's training samples (a seeded subset, for learning
    /// curves); pass the same value with --resume.
    #[arg(long)]
    pub train_samples: Option<usize>,
    /// Continue from OUT/checkpoint.safetensors.
    #[arg(long, conflicts_with = "replace")]
    pub resume: bool,
    /// Start from scratch in an OUT that holds an earlier run, deleting its checkpoint, weights
    /// and log (without this or --resume, such an OUT is refused).
    #[arg(long)]
    pub replace: bool,
    #[arg(long, value_enum, default_value_t = DeviceArg::Cpu)]
    pub device: DeviceArg,
    /// Hide the progress bar.
    #[arg(long)]
    pub quiet: bool,
}

fn read_f64(path: &PathBuf) -> anyhow::Result<Tensor> {
    let arr = lemo_io::read_npy(path)?;
    let v = arr
        .to_f64()
        .with_context(|| format!("{}: not a numeric array", path.display()))?;
    lemo_io::check_finite(path, "arr_0", &v)?;
    let shape: Vec<i64> = arr.shape.iter().map(|&s| s as i64).collect();
    Ok(Tensor::from_slice(&v).reshape(&shape[..]))
}

pub fn run(cmd: PriorCmd) -> anyhow::Result<()> {
    match cmd {
        PriorCmd::Dataset(a) => dataset(a),
        PriorCmd::Evaluate(a) => evaluate(&a),
        PriorCmd::Export(a) => export(&a),
        PriorCmd::SmoothEnergy(a) => smooth_energy(&a),
        PriorCmd::Train(a) => train(&a),
    }
}

fn export(a: &ExportArgs) -> anyhow::Result<()> {
    let nt = lemo_prior::checkpoint::NamedTensors::read_all(&a.weights)?;
    let tensors: std::collections::BTreeMap<String, tch::Tensor> = nt
        .tensors
        .iter()
        .map(|(k, t)| {
            (
                k.clone(),
                if a.half && t.is_floating_point() {
                    t.to_kind(Kind::Half)
                } else {
                    t.shallow_clone()
                },
            )
        })
        .collect();
    let mut meta = nt.metadata.clone();
    meta.insert(
        "exported_from".into(),
        a.weights
            .iter()
            .map(|p| p.display().to_string())
            .collect::<Vec<_>>()
            .join(";"),
    );
    lemo_prior::checkpoint::save_safetensors(&a.out, &tensors, &meta)?;
    println!(
        "{}",
        serde_json::json!({"out": a.out.display().to_string(), "tensors": tensors.len(), "half": a.half})
    );
    Ok(())
}

fn smooth_energy(a: &SmoothEnergyArgs) -> anyhow::Result<()> {
    let device = a.device.device()?;
    let energy = SmoothEnergy::load(&a.weights, &a.stats, device)?;
    let markers = read_f64(&a.markers)?.to_device(device);
    let joints = read_f64(&a.joints)?.to_device(device);
    let e = tch::no_grad(|| energy.energy(&markers, &joints)).with_context(|| {
        format!(
            "markers {} / joints {}",
            a.markers.display(),
            a.joints.display()
        )
    })?;
    println!(
        "{}",
        serde_json::json!({ "e_smooth": e.to_kind(Kind::Double).double_value(&[]) })
    );
    Ok(())
}

fn train(a: &TrainArgs) -> anyhow::Result<()> {
    let kind = a.kind;
    let mut cfg = match a.recipe {
        Some(r) => TrainConfig::recipe(kind, r),
        None => TrainConfig::lemo(kind),
    };
    if let Some(e) = a.epochs {
        cfg.epochs = e;
    }
    cfg.max_steps = a.max_steps;
    if let Some(b) = a.batch_size {
        cfg.batch_size = b;
    }
    if let Some(lr) = a.lr {
        cfg.lr = lr;
    }
    cfg.seed = a.seed;
    cfg.checkpoint_every = a.checkpoint_every;
    cfg.test_every = a.test_every;
    if let Some(e) = a.random_mask_epochs {
        cfg.random_mask_epochs = e;
    }
    cfg.z_channels = a.z_channels;
    if let Some(w) = a.contact_weight {
        cfg.contact_weight = w;
    }
    cfg.validate()?;
    let device = a.device.device()?;
    let data: Box<dyn TrainData> = if ShardSet::is_shard_dir(&a.data) {
        if a.train_samples.is_some() {
            bail!(
                "--train-samples takes an .npz dataset; {} is a shard folder",
                a.data.display()
            );
        }
        Box::new(ShardSet::open(&a.data, kind)?)
    } else {
        let mut data = Dataset::load(&a.data, kind)?;
        if let Some(n) = a.train_samples {
            data = data.subset_train(n, a.seed)?;
        }
        Box::new(data)
    };
    let masks = a.masks.as_deref().map(MaskPool::load).transpose()?;
    let run = RunDir { dir: a.out.clone() };
    let opts = lemo_prior::train::TrainOptions {
        device,
        start: if a.resume {
            Start::Resume
        } else if a.replace {
            Start::Replace
        } else {
            Start::Fresh
        },
        display: if a.quiet {
            Display::Quiet
        } else {
            Display::ProgressBar
        },
    };
    let s = lemo_prior::train::train(&cfg, data.as_ref(), masks.as_ref(), &run, &opts)?;
    let obj = |v: &[(&str, f64)]| {
        serde_json::Value::Object(
            v.iter()
                .map(|(k, x)| (k.to_string(), serde_json::json!(x)))
                .collect(),
        )
    };
    println!(
        "{}",
        serde_json::json!({
            "steps": s.steps, "steps_this_run": s.steps_this_run, "clips_per_s": s.clips_per_s,
            "seconds": s.seconds,
            "train": obj(&s.last_train), "test": obj(&s.last_test),
            "weights": run.weights(), "checkpoint": run.checkpoint(),
        })
    );
    Ok(())
}

fn dataset(a: DatasetArgs) -> anyhow::Result<()> {
    if a.kind != PriorKind::Pose && a.markers.is_none() {
        bail!("--markers is required for smooth and infill");
    }
    let augment = lemo_prior::dataset::Augment {
        mirror: if a.mirror {
            lemo_prior::dataset::Mirror::With
        } else {
            lemo_prior::dataset::Mirror::Without
        },
        speeds: a.speeds,
    };
    if let Some(root) = a.amass_root {
        let mut split = lemo_prior::amass::SplitLists::lemo();
        if !a.train_datasets.is_empty() {
            split.train = a.train_datasets;
        }
        if !a.test_datasets.is_empty() {
            split.test = a.test_datasets;
        }
        let spec = lemo_prior::amass::AmassSpec {
            kind: a.kind,
            root,
            split,
            models: lemo_prior::amass::GenderModels {
                neutral: a.model,
                male: a.model_male,
                female: a.model_female,
            },
            markers: a.markers,
            out: a.out,
            shard_samples: a
                .shard_samples
                .unwrap_or_else(|| lemo_prior::amass::default_shard_samples(a.kind)),
            stride: a.stride,
            augment,
        };
        let summary = lemo_prior::amass::build(&spec)?;
        println!("{}", serde_json::to_string(&summary)?);
        return Ok(());
    }
    let model = match (a.model, a.kind) {
        (Some(m), _) => m,
        // the pose dataset reads body poses only
        (None, PriorKind::Pose) => PathBuf::new(),
        (None, _) => bail!("--model is required for smooth and infill"),
    };
    let spec = lemo_prior::dataset::DatasetSpec {
        kind: a.kind,
        motions: a.motion,
        model,
        markers: a.markers,
        out: a.out,
        test_clips: a.test_clips.unwrap_or(1),
        stride: a.stride,
        augment,
    };
    let summary = lemo_prior::dataset::build(&spec)?;
    println!("{}", serde_json::to_string(&summary)?);
    Ok(())
}

/// The test split of a dataset (.npz or shard folder) and its statistics file (`--stats`, or
/// the one the dataset builder wrote beside it).
fn test_split(a: &EvaluateArgs) -> anyhow::Result<(Tensor, PathBuf)> {
    if ShardSet::is_shard_dir(&a.data) {
        let set = ShardSet::open(&a.data, a.kind)?;
        let stats = match (&a.stats, &set.manifest.stats) {
            (Some(p), _) => p.clone(),
            (None, Some(f)) => a.data.join(f),
            (None, None) => bail!(
                "{}: the manifest names no statistics file; give --stats",
                a.data.display()
            ),
        };
        let test = lemo_prior::shards::read_split(&set, lemo_prior::shards::ShardSplit::Test)?;
        return Ok((test, stats));
    }
    let ds = Dataset::load(&a.data, a.kind)?;
    let stats = a
        .stats
        .clone()
        .unwrap_or_else(|| lemo_prior::dataset::stats_path(&a.data));
    Ok((ds.test, stats))
}

fn evaluate(a: &EvaluateArgs) -> anyhow::Result<()> {
    use lemo_prior::train::{MaskPool, PriorKind};
    let mut vs = tch::nn::VarStore::new(tch::Device::Cpu);
    let out = match a.kind {
        PriorKind::Infill => {
            let (test, stats_file) = test_split(a)?;
            let net = lemo_prior::nets::InfillAe::new(&vs.root());
            lemo_prior::checkpoint::load_var_store(&mut vs, &a.weights, "infilling prior")?;
            let stats = lemo_motion::repr::LocalMarkerStats::load(&stats_file)?;
            let masks =
                MaskPool::load(a.masks.as_ref().context("--masks is required for infill")?)?;
            let r = lemo_prior::eval::infill_vs_linear(
                &net,
                &test,
                &masks,
                a.draws,
                a.seed,
                &stats.xstd_local[3..204],
            )?;
            serde_json::to_value(r)?
        }
        PriorKind::Smooth => {
            let (test, stats_file) = test_split(a)?;
            let prior = lemo_prior::nets::SmoothPrior::new(&vs.root(), 64)?;
            lemo_prior::checkpoint::load_var_store(&mut vs, &a.weights, "smoothness prior")?;
            let stats = lemo_motion::repr::GlobalMarkerStats::load(&stats_file)?;
            let xstd = stats.xstd.iter().sum::<f64>() / stats.xstd.len() as f64;
            let r = lemo_prior::eval::smooth_real_vs_jittered(
                &prior,
                &test,
                a.jitter_m / xstd,
                a.seed as i64,
            )?;
            serde_json::to_value(r)?
        }
        PriorKind::Pose => bail!("evaluate: smooth or infill"),
    };
    println!("{out}");
    Ok(())
}
