//! `lemo body …`: evaluate and inspect SMPL-X model files.

use std::path::PathBuf;

use anyhow::bail;
use clap::{Args, Subcommand, ValueEnum};

use crate::args::DeviceArg;
use lemo_body::{BodyModel, BodyParams, LoadOptions};
use lemo_io::Npz;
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

/// Frames evaluated per forward pass: memory stays bounded by one chunk (and the output is
/// streamed to the file) whatever the number of frames.
pub const EVAL_CHUNK_FRAMES: usize = 256;

/// The parameters of a params file: per key, its row count (the batch, or 1 for a row shared by
/// every frame), its width and its values.
struct ParamRows {
    frames: usize,
    rows: Vec<(&'static str, usize, usize, Vec<f64>)>,
}

impl ParamRows {
    /// Reads and checks every parameter: `[B, k]`, finite, one batch size `B` (or 1).
    fn read(npz: &Npz, path: &std::path::Path) -> anyhow::Result<ParamRows> {
        if let Some(unknown) = npz
            .keys()
            .chain(npz.skipped.iter().map(String::as_str))
            .find(|k| !PARAM_NAMES.contains(k))
        {
            bail!(
                "{}: unknown parameter `{unknown}` (expected any of {})",
                path.display(),
                PARAM_NAMES.join(", ")
            );
        }
        let mut rows = Vec::new();
        for name in PARAM_NAMES.into_iter().filter(|k| npz.contains(k)) {
            let (shape, data) = npz.f64(name, &[lemo_io::Dim::Any, lemo_io::Dim::Any])?;
            rows.push((name, shape[0], shape[1], data));
        }
        let frames = rows.iter().map(|r| r.1).max().unwrap_or(1);
        if let Some((name, n, ..)) = rows.iter().find(|r| r.1 != frames && r.1 != 1) {
            bail!(
                "{}: `{name}` has {n} rows, other parameters {frames}: every parameter needs {frames} rows (or 1, shared by all frames)",
                path.display()
            );
        }
        if frames == 0 {
            bail!("{}: the parameters have no frames (0 rows)", path.display());
        }
        Ok(ParamRows { frames, rows })
    }

    /// The body parameters of frames `range`.
    fn chunk(&self, range: std::ops::Range<usize>, kind: Kind, device: Device) -> BodyParams {
        let mut p = BodyParams::default();
        for (name, n, w, data) in &self.rows {
            let (a, b) = if *n == 1 {
                (0, 1)
            } else {
                (range.start, range.end)
            };
            let t = Tensor::from_slice(&data[a * w..b * w])
                .reshape([(b - a) as i64, *w as i64])
                .to_kind(kind)
                .to_device(device);
            let slot = match *name {
                "betas" => &mut p.betas,
                "expression" => &mut p.expression,
                "global_orient" => &mut p.global_orient,
                "body_pose" => &mut p.body_pose,
                "jaw_pose" => &mut p.jaw_pose,
                "leye_pose" => &mut p.leye_pose,
                "reye_pose" => &mut p.reye_pose,
                "left_hand_pose" => &mut p.left_hand_pose,
                "right_hand_pose" => &mut p.right_hand_pose,
                _ => &mut p.transl,
            };
            *slot = Some(t);
        }
        p
    }
}

/// A tensor's values as f32 on the CPU, checked finite: `what` and the chunk's first frame name
/// the first bad frame.
fn finite_f32(t: &Tensor, what: &str, first: usize) -> anyhow::Result<Vec<f32>> {
    let v = Vec::<f32>::try_from(
        t.to_kind(Kind::Float)
            .to_device(Device::Cpu)
            .contiguous()
            .reshape([-1]),
    )?;
    let per_frame = v.len() / t.size().first().map_or(1, |&n| n.max(1) as usize);
    if let Some(i) = v.iter().position(|x| !x.is_finite()) {
        bail!(
            "frame {}: the model gives non-finite {what} (parameters too large?)",
            first + i / per_frame.max(1)
        );
    }
    Ok(v)
}

fn eval(a: &EvalArgs) -> anyhow::Result<()> {
    let kind = match a.precision {
        Precision::F32 => Kind::Float,
        Precision::F64 => Kind::Double,
    };
    let device = a.device.device()?;
    let npz = Npz::open(&a.params)?;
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
    let params = ParamRows::read(&npz, &a.params)?;
    let n = params.frames;
    let (nv, nj) = (model.num_vertices(), model.num_output_joints());
    if n > EVAL_CHUNK_FRAMES {
        tracing::info!(
            "{n} frames: evaluated {EVAL_CHUNK_FRAMES} at a time, the output streamed to the file"
        );
    }
    let arrays = [
        ("vertices".to_string(), vec![n, nv, 3]),
        ("joints".to_string(), vec![n, nj, 3]),
    ];
    let mut joints: Vec<f32> = Vec::new();
    let mut failure: Option<anyhow::Error> = None;
    let mut fill = |i: usize, push: &mut lemo_io::PushValues<'_>| {
        if i == 1 {
            return push(&joints);
        }
        for start in (0..n).step_by(EVAL_CHUNK_FRAMES) {
            let end = (start + EVAL_CHUNK_FRAMES).min(n);
            let mut step = || -> anyhow::Result<Vec<f32>> {
                let out = tch::no_grad(|| model.forward(&params.chunk(start..end, kind, device)))?;
                joints.extend(finite_f32(&out.joints, "joints", start)?);
                finite_f32(&out.vertices, "vertices", start)
            };
            match step() {
                Ok(v) => push(&v)?,
                Err(e) => {
                    failure = Some(e.context(a.params.display().to_string()));
                    return Err(std::io::Error::other("stopped"));
                }
            }
        }
        Ok(())
    };
    let written = lemo_io::write_npz_f32_streamed(&a.out, &arrays, &mut fill);
    if let Some(e) = failure {
        return Err(e);
    }
    written?;
    tracing::info!(frames = n, vertices = nv, joints = nj, out = %a.out.display(), "wrote");
    Ok(())
}

fn bench(a: &BenchArgs) -> anyhow::Result<()> {
    // the sizes become tensor shapes and loop counts: bounded before anything is allocated
    if !(1..=100_000).contains(&a.batch) || !(1..=100_000).contains(&a.iters) {
        bail!("--batch and --iters must lie in 1..=100000");
    }
    if !(1..=400).contains(&a.num_betas) || a.threads.is_some_and(|t| !(1..=1024).contains(&t)) {
        bail!("--num-betas must lie in 1..=400 and --threads in 1..=1024");
    }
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
