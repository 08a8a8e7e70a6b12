//! `lemo body …`: evaluate and inspect SMPL-X model files.

use std::path::PathBuf;

use anyhow::{Context, bail};
use clap::{Args, Subcommand, ValueEnum};

use crate::args::DeviceArg;
use lemo_body::{BodyModel, BodyParams, LoadOptions};
use lemo_io::{Array, Npz, NpzWriter};
use tch::{Device, Kind, Tensor};

#[derive(Subcommand, Debug)]
pub enum BodyCmd {
    /// Evaluate the model for a batch of parameters: writes `vertices` [B,V,3] and `joints` [B,J,3].
    Eval(EvalArgs),
    /// Time forward + backward passes (vertices and joints, gradients for pose and shape); prints JSON.
    Bench(BenchArgs),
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
    /// Where libtorch computes.
    #[arg(long, value_enum, default_value_t = DeviceArg::Cpu)]
    device: DeviceArg,
}

#[derive(Args, Debug)]
pub struct BenchArgs {
    /// SMPL-X model file (.npz).
    #[arg(long)]
    model: PathBuf,
    /// Frames per batch.
    #[arg(long, default_value_t = 100)]
    batch: i64,
    /// Timed iterations (after 2 warm-up iterations).
    #[arg(long, default_value_t = 10)]
    iters: usize,
    /// Shape coefficients (betas).
    #[arg(long, default_value_t = 10)]
    num_betas: usize,
    /// Keep betas fixed and reuse the cached shape terms (gradients for pose only).
    #[arg(long)]
    fixed_shape: bool,
    /// Arithmetic precision.
    #[arg(long, value_enum, default_value = "f32")]
    precision: Precision,
    /// libtorch intra-op threads (default: libtorch's choice).
    #[arg(long)]
    threads: Option<i32>,
}

pub const PARAM_NAMES: [&str; 10] = [
    "betas",
    "expression",
    "global_orient",
    "body_pose",
    "jaw_pose",
    "leye_pose",
    "reye_pose",
    "left_hand_pose",
    "right_hand_pose",
    "transl",
];

pub fn run(cmd: BodyCmd) -> anyhow::Result<()> {
    match cmd {
        BodyCmd::Eval(a) => eval(&a),
        BodyCmd::Bench(a) => bench(&a),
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

fn eval(a: &EvalArgs) -> anyhow::Result<()> {
    let kind = match a.precision {
        Precision::F32 => Kind::Float,
        Precision::F64 => Kind::Double,
    };
    let device = a.device.device()?;
    let npz = Npz::open(&a.params)?;
    if let Some(unknown) = npz
        .keys()
        .chain(npz.skipped.iter().map(String::as_str))
        .find(|k| !PARAM_NAMES.contains(k))
    {
        bail!(
            "{}: unknown parameter `{unknown}` (expected any of {})",
            a.params.display(),
            PARAM_NAMES.join(", ")
        );
    }
    // as many shape / expression coefficients as given (the model checks them against the file)
    let width = |key: &str| npz.get(key).ok().and_then(|t| t.shape.get(1).copied());
    let opts = LoadOptions {
        kind,
        device,
        num_betas: width("betas").filter(|&w| w > 10),
        num_expression: width("expression").filter(|&w| w > 10),
        hand_pca: a.num_pca_comps,
        flat_hand_mean: a.flat_hand_mean,
    };
    let model = BodyModel::load(&a.model, &opts)?;
    let get = |name: &str| -> anyhow::Result<Option<Tensor>> {
        if !npz.contains(name) {
            return Ok(None);
        }
        let (shape, data) = npz.f64(name, &[lemo_io::Dim::Any, lemo_io::Dim::Any])?;
        let shape: Vec<i64> = shape.iter().map(|&d| d as i64).collect();
        Ok(Some(
            Tensor::from_slice(&data)
                .reshape(shape)
                .to_kind(kind)
                .to_device(device),
        ))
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
    let out = tch::no_grad(|| model.forward(&params))
        .with_context(|| format!("{}", a.params.display()))?;
    let to_array = |t: &Tensor| -> anyhow::Result<Array> {
        let shape: Vec<usize> = t.size().iter().map(|&d| d as usize).collect();
        let data = Vec::<f32>::try_from(
            t.to_kind(Kind::Float)
                .to_device(Device::Cpu)
                .contiguous()
                .reshape([-1]),
        )?;
        Ok(Array::f32(&shape, data))
    };
    let mut w = NpzWriter::new();
    w.add("vertices", to_array(&out.vertices)?)
        .add("joints", to_array(&out.joints)?);
    w.write(&a.out)?;
    tracing::info!(vertices = ?out.vertices.size(), joints = ?out.joints.size(), out = %a.out.display(), "wrote");
    Ok(())
}

fn bench(a: &BenchArgs) -> anyhow::Result<()> {
    if let Some(t) = a.threads {
        tch::set_num_threads(t);
    }
    let kind = match a.precision {
        Precision::F32 => Kind::Float,
        Precision::F64 => Kind::Double,
    };
    let opts = LoadOptions {
        kind,
        num_betas: Some(a.num_betas),
        flat_hand_mean: true,
        ..LoadOptions::default()
    };
    let model = BodyModel::load(&a.model, &opts)?;
    tch::manual_seed(0);
    let o = (kind, Device::Cpu);
    let b = a.batch;
    let betas = (Tensor::randn([b, a.num_betas as i64], o) * 0.5).set_requires_grad(!a.fixed_shape);
    let pose = |n: i64, s: f64| (Tensor::randn([b, n], o) * s).set_requires_grad(true);
    let (go, bp, lh, rh, tr) = (
        pose(3, 0.5),
        pose(63, 0.3),
        pose(45, 0.2),
        pose(45, 0.2),
        pose(3, 1.0),
    );
    let cached = if a.fixed_shape {
        Some(tch::no_grad(|| model.shape(Some(&betas), None))?)
    } else {
        None
    };
    let step = || -> anyhow::Result<()> {
        let params = BodyParams {
            betas: Some(betas.shallow_clone()),
            global_orient: Some(go.shallow_clone()),
            body_pose: Some(bp.shallow_clone()),
            left_hand_pose: Some(lh.shallow_clone()),
            right_hand_pose: Some(rh.shallow_clone()),
            transl: Some(tr.shallow_clone()),
            ..BodyParams::default()
        };
        let out = match &cached {
            Some(s) => model.forward_shaped(s, &params)?,
            None => model.forward(&params)?,
        };
        let loss = out.vertices.square().sum(kind) + out.joints.square().sum(kind);
        loss.backward();
        for t in [&betas, &go, &bp, &lh, &rh, &tr] {
            let mut g = t.grad();
            if g.defined() {
                let _ = g.zero_();
            }
        }
        Ok(())
    };
    for _ in 0..2 {
        step()?;
    }
    let t0 = std::time::Instant::now();
    for _ in 0..a.iters {
        step()?;
    }
    let ms = t0.elapsed().as_secs_f64() * 1e3 / a.iters as f64;
    let info = serde_json::json!({
        "model": a.model.display().to_string(),
        "batch": b,
        "iters": a.iters,
        "fixed_shape": a.fixed_shape,
        "threads": tch::get_num_threads(),
        "ms_per_iter": ms,
    });
    println!("{info}");
    Ok(())
}
