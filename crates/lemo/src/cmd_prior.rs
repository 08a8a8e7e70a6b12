//! `lemo prior …`: the motion priors (crate `lemo-prior`).

use std::path::PathBuf;

use anyhow::{Context, bail};
use clap::{Args, Subcommand, ValueEnum};
use lemo_prior::energy::SmoothEnergy;
use lemo_prior::train::{Dataset, MaskPool, PriorKind, RunDir, TrainConfig};
use tch::{Device, Kind, Tensor};

#[derive(Subcommand, Debug)]
pub enum PriorCmd {
    /// E_smooth of one motion (LEMO §4.5): prints {"e_smooth": …}.
    SmoothEnergy(SmoothEnergyArgs),
    /// Train a prior (LEMO §3) on an .npz of built clip images (keys `train`, `test`).
    Train(TrainArgs),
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

#[derive(Clone, Copy, Debug, ValueEnum)]
pub enum KindArg {
    Smooth,
    Infill,
    Pose,
}

#[derive(Clone, Copy, Debug, ValueEnum)]
pub enum DeviceArg {
    Cpu,
    Cuda,
}

impl DeviceArg {
    fn device(self) -> anyhow::Result<Device> {
        match self {
            DeviceArg::Cpu => Ok(Device::Cpu),
            DeviceArg::Cuda => {
                if !tch::Cuda::is_available() {
                    bail!("--device cuda: no CUDA device is available to libtorch");
                }
                Ok(Device::Cuda(0))
            }
        }
    }
}

#[derive(Args, Debug)]
pub struct TrainArgs {
    #[arg(value_enum)]
    pub kind: KindArg,
    /// .npz with `train` and `test` arrays: smooth [N,1,243,T] normalised global_markers;
    /// infill [N,4,208,W] normalised local_markers_4chan; pose [N,63] axis-angle body poses.
    #[arg(long)]
    pub data: PathBuf,
    /// Run folder (checkpoint.safetensors, weights.safetensors, log.jsonl).
    #[arg(long)]
    pub out: PathBuf,
    #[arg(long, default_value_t = 1)]
    pub epochs: u64,
    /// Stop after this many optimiser steps in total.
    #[arg(long)]
    pub max_steps: Option<u64>,
    /// Default: LEMO's (60 smooth, 120 infill), 128 pose.
    #[arg(long)]
    pub batch_size: Option<usize>,
    /// Default: 1e-4 (LEMO), 1e-3 pose.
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
    /// Infill: epochs <= this use random markers (LEMO: 20).
    #[arg(long, default_value_t = 20)]
    pub random_mask_epochs: u64,
    /// Smoothness prior latent channels (64 or 256).
    #[arg(long, default_value_t = 64)]
    pub z_channels: i64,
    /// Continue from OUT/checkpoint.safetensors.
    #[arg(long)]
    pub resume: bool,
    #[arg(long, value_enum, default_value_t = DeviceArg::Cpu)]
    pub device: DeviceArg,
    /// Hide the progress bar.
    #[arg(long)]
    pub quiet: bool,
}

fn read_f64(path: &PathBuf) -> anyhow::Result<Tensor> {
    let arr = lemo_io::read_npy(path)?;
    let v = arr.to_f64().with_context(|| format!("{}: not a numeric array", path.display()))?;
    lemo_io::check_finite(path, "arr_0", &v)?;
    let shape: Vec<i64> = arr.shape.iter().map(|&s| s as i64).collect();
    Ok(Tensor::from_slice(&v).reshape(&shape[..]))
}

pub fn run(cmd: PriorCmd) -> anyhow::Result<()> {
    match cmd {
        PriorCmd::SmoothEnergy(a) => {
            let device = a.device.device()?;
            let energy = SmoothEnergy::load(&a.weights, &a.stats, device)?;
            let markers = read_f64(&a.markers)?.to_device(device);
            let joints = read_f64(&a.joints)?.to_device(device);
            let e = tch::no_grad(|| energy.energy(&markers, &joints))
                .with_context(|| format!("markers {} / joints {}", a.markers.display(), a.joints.display()))?;
            println!("{}", serde_json::json!({ "e_smooth": e.to_kind(Kind::Double).double_value(&[]) }));
            Ok(())
        }
        PriorCmd::Train(a) => {
            let kind = match a.kind {
                KindArg::Smooth => PriorKind::Smooth,
                KindArg::Infill => PriorKind::Infill,
                KindArg::Pose => PriorKind::Pose,
            };
            let mut cfg = TrainConfig::lemo(kind);
            cfg.epochs = a.epochs;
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
            cfg.random_mask_epochs = a.random_mask_epochs;
            cfg.z_channels = a.z_channels;
            cfg.validate()?;
            let device = a.device.device()?;
            let data = Dataset::load(&a.data, kind)?;
            let masks = a.masks.as_deref().map(MaskPool::load_dir).transpose()?;
            let run = RunDir { dir: a.out.clone() };
            let s = lemo_prior::train::train(&cfg, &data, masks.as_ref(), &run, device, a.resume, !a.quiet)?;
            let obj = |v: &[(&str, f64)]| serde_json::Value::Object(v.iter().map(|(k, x)| (k.to_string(), serde_json::json!(x))).collect());
            println!(
                "{}",
                serde_json::json!({
                    "steps": s.steps, "steps_this_run": s.steps_this_run, "clips_per_s": s.clips_per_s,
                    "train": obj(&s.last_train), "test": obj(&s.last_test),
                    "weights": run.weights(), "checkpoint": run.checkpoint(),
                })
            );
            Ok(())
        }
    }
}
