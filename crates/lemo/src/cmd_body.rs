//! `lemo body …`: evaluate and inspect SMPL-X model files.

use std::path::PathBuf;

use anyhow::{Context, bail};
use clap::{Args, Subcommand, ValueEnum};
use lemo_body::{BodyModel, BodyParams, LoadOptions};
use lemo_io::{Array, Npz, NpzWriter};
use tch::{Device, Kind, Tensor};

#[derive(Subcommand, Debug)]
pub enum BodyCmd {
    /// Evaluate the model for a batch of parameters: writes `vertices` [B,V,3] and `joints` [B,J,3].
    Eval(EvalArgs),
    /// Print a summary of a model file as JSON.
    Info {
        /// SMPL-X model file (.npz).
        #[arg(long)]
        model: PathBuf,
    },
}

#[derive(Clone, Copy, Debug, ValueEnum)]
pub enum Precision {
    F32,
    F64,
}

#[derive(Args, Debug)]
pub struct EvalArgs {
    /// SMPL-X model file (.npz; convert .pkl files with `cargo xtask convert-model`).
    #[arg(long)]
    model: PathBuf,
    /// Parameters: any of betas, expression, global_orient, body_pose, jaw_pose, leye_pose,
    /// reye_pose, left_hand_pose, right_hand_pose, transl, each [B, k]; missing ones are zeros.
    #[arg(long)]
    params: PathBuf,
    /// Output .npz (float32 `vertices` and `joints`).
    #[arg(long)]
    out: PathBuf,
    /// Hand poses are this many PCA coefficients per hand (default: full 45-d axis-angle).
    #[arg(long)]
    num_pca_comps: Option<usize>,
    /// Use a flat hand mean instead of the file's `hands_mean`.
    #[arg(long)]
    flat_hand_mean: bool,
    /// Arithmetic precision.
    #[arg(long, value_enum, default_value = "f32")]
    precision: Precision,
    /// cpu or cuda.
    #[arg(long, default_value = "cpu")]
    device: String,
}

pub const PARAM_NAMES: [&str; 10] = [
    "betas", "expression", "global_orient", "body_pose", "jaw_pose", "leye_pose", "reye_pose", "left_hand_pose", "right_hand_pose", "transl",
];

/// `cpu`, `cuda` or `cuda:N`.
pub fn parse_device(s: &str) -> anyhow::Result<Device> {
    match s {
        "cpu" => Ok(Device::Cpu),
        "cuda" => {
            if !tch::Cuda::is_available() {
                bail!("--device cuda: no CUDA device is available (libtorch sees {} devices)", tch::Cuda::device_count());
            }
            Ok(Device::Cuda(0))
        }
        s if s.starts_with("cuda:") => {
            let n: usize = s[5..].parse().with_context(|| format!("--device {s}: expected cuda:N"))?;
            if n as i64 >= tch::Cuda::device_count() {
                bail!("--device {s}: only {} CUDA devices are available", tch::Cuda::device_count());
            }
            Ok(Device::Cuda(n))
        }
        other => bail!("--device {other}: expected cpu, cuda or cuda:N"),
    }
}

pub fn run(cmd: BodyCmd) -> anyhow::Result<()> {
    match cmd {
        BodyCmd::Eval(a) => eval(a),
        BodyCmd::Info { model } => {
            let m = BodyModel::load(&model, &LoadOptions::default())?;
            let info = serde_json::json!({
                "path": model.display().to_string(),
                "num_vertices": m.num_vertices(),
                "num_faces": m.faces().size()[0],
                "num_betas": m.num_betas(),
                "num_expression": m.num_expression(),
                "num_output_joints": m.num_output_joints(),
                "pose_blend_shapes": m.has_pose_blend_shapes(),
            });
            println!("{}", serde_json::to_string_pretty(&info)?);
            Ok(())
        }
    }
}

fn eval(a: EvalArgs) -> anyhow::Result<()> {
    let kind = match a.precision {
        Precision::F32 => Kind::Float,
        Precision::F64 => Kind::Double,
    };
    let device = parse_device(&a.device)?;
    let opts = LoadOptions { kind, device, hand_pca: a.num_pca_comps, flat_hand_mean: a.flat_hand_mean, ..LoadOptions::default() };
    let model = BodyModel::load(&a.model, &opts)?;
    let npz = Npz::open(&a.params)?;
    if let Some(unknown) = npz.keys().chain(npz.skipped.iter().map(String::as_str)).find(|k| !PARAM_NAMES.contains(k)) {
        bail!("{}: unknown parameter `{unknown}` (expected any of {})", a.params.display(), PARAM_NAMES.join(", "));
    }
    let get = |name: &str| -> anyhow::Result<Option<Tensor>> {
        if !npz.contains(name) {
            return Ok(None);
        }
        let (shape, data) = npz.f64(name, &[lemo_io::Dim::Any, lemo_io::Dim::Any])?;
        let shape: Vec<i64> = shape.iter().map(|&d| d as i64).collect();
        Ok(Some(Tensor::from_slice(&data).reshape(shape).to_kind(kind).to_device(device)))
    };
    let params = BodyParams {
        betas: get("betas")?,
        expression: get("expression")?,
        global_orient: get("global_orient")?,
        body_pose: get("body_pose")?,
        jaw_pose: get("jaw_pose")?,
        leye_pose: get("leye_pose")?,
        reye_pose: get("reye_pose")?,
        left_hand_pose: get("left_hand_pose")?,
        right_hand_pose: get("right_hand_pose")?,
        transl: get("transl")?,
    };
    let out = tch::no_grad(|| model.forward(&params)).with_context(|| format!("{}", a.params.display()))?;
    let to_array = |t: &Tensor| -> anyhow::Result<Array> {
        let shape: Vec<usize> = t.size().iter().map(|&d| d as usize).collect();
        let data = Vec::<f32>::try_from(t.to_kind(Kind::Float).to_device(Device::Cpu).contiguous().reshape([-1]))?;
        Ok(Array::f32(&shape, data))
    };
    let mut w = NpzWriter::new();
    w.add("vertices", to_array(&out.vertices)?).add("joints", to_array(&out.joints)?);
    w.write(&a.out)?;
    tracing::info!(vertices = ?out.vertices.size(), joints = ?out.joints.size(), out = %a.out.display(), "wrote");
    Ok(())
}
