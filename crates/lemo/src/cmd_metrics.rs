//! `lemo metrics …` (dataset-level metrics) and `lemo eval` (a motion against ground truth):
//! argument parsing, then `lemo-eval`. Definitions: docs/metrics.md.

use std::path::{Path, PathBuf};

use anyhow::{Context, bail};
use clap::{Args, Subcommand};
use lemo_body::{BodyModel, MarkerMask, MarkerSet};
use lemo_eval::report::{EvalReport, write_eval_report};
use lemo_eval::{EvalMotion, EvalOptions, LoadContext, recording};
use lemo_io::{Dim, Npz, UpAxis};
use lemo_metrics as m;

/// The two top-level commands of this module (flattened into `lemo`'s command list).
#[derive(Subcommand, Debug)]
pub enum MetricsCmds {
    /// Motion-dataset metrics.
    #[command(subcommand)]
    Metrics(MetricsCmd),
    /// Evaluate a motion against ground truth; writes metrics JSON (the schema of `lemo fit`'s
    /// metrics.json rows, `lemo_eval::Metrics`).
    ///
    /// MPJPE, PA-MPJPE, visible/occluded errors, acceleration, jitter, PSKL, skating, ground
    /// penetration, contact, 2DJE and non-collision, as far as the inputs allow (docs/metrics.md).
    Eval(EvalArgs),
}

#[derive(Subcommand, Debug)]
pub enum MetricsCmd {
    /// PSKL between datasets A and B in both directions; prints {"pskl_ab": …, "pskl_ba": …}.
    Pskl(PsklArgs),
}

#[derive(Args, Debug)]
pub struct PsklArgs {
    /// Dataset A (.npz with `positions` [N, T, M, 3] or [T, M, 3], metres).
    #[arg(long)]
    a: PathBuf,
    /// Dataset B (same T and M as A).
    #[arg(long)]
    b: PathBuf,
    /// Frame rate of both datasets.
    #[arg(long, default_value_t = 30.0)]
    fps: f64,
    /// Array key in both files.
    #[arg(long, default_value = "positions")]
    key: String,
    /// ε added to each averaged power bin before normalisation ((m/s²)²).
    #[arg(long, default_value_t = m::DEFAULT_PSKL_EPS)]
    eps: f64,
    /// Also write a PNG of both power spectra here.
    #[arg(long)]
    plot: Option<PathBuf>,
}

#[derive(Args, Debug)]
pub struct EvalArgs {
    /// Prediction (.npz): `joints` [T, J, 3] (optionally `vertices`, `markers`, `contact` [T, K],
    /// `joints_2d` [T, 25, 2], `sdf` [T, V]) as `lemo body eval` writes, or motion parameters
    /// (AMASS SMPL-X G / SMPL+H G, or `poses` [T, 165] + `trans`) with --model.
    #[arg(long)]
    pred: PathBuf,
    /// Ground truth (.npz), the same layouts (optionally `keypoints` [T, 25, 3]: x, y, confidence).
    #[arg(long)]
    gt: PathBuf,
    /// SMPL-X model file (.npz) for inputs given as parameters.
    #[arg(long)]
    model: Option<PathBuf>,
    /// Marker set JSON (LEMO/SOMA layout): markers from vertices for inputs without `markers`.
    #[arg(long)]
    markers: Option<PathBuf>,
    /// Output JSON.
    #[arg(long)]
    out: PathBuf,
    /// Frame rate (default: the files' `mocap_frame_rate`/`fps`, else 30).
    #[arg(long)]
    fps: Option<f64>,
    /// World up axis (AMASS and PROX: z).
    #[arg(long, value_enum, default_value_t = UpAxis::Z)]
    up: UpAxis,
    /// Floor height along the up axis (m; PROX floors are negative).
    #[arg(long, default_value_t = 0.0, allow_hyphen_values = true)]
    floor_height_m: f64,
    /// Marker visibility (.npy [T, K] or [K], 1 = visible, 0 = occluded), e.g. LEMO's
    /// mask_markers.npy.
    #[arg(long)]
    marker_mask: Option<PathBuf>,
    /// Joint visibility (.npy [T, J] or [J], nonzero = visible) over the evaluated body joints.
    #[arg(long)]
    joint_mask: Option<PathBuf>,
    /// Joints 0..N are evaluated (default 22: the SMPL-X body joints).
    #[arg(long, default_value_t = 22)]
    body_joints: usize,
    /// OpenPose confidence threshold for 2DJE (keypoints count when confidence > it).
    #[arg(long, default_value_t = 0.0)]
    conf_threshold: f64,
    /// Contact scores above this count as contact (0/1 labels pass unchanged).
    #[arg(long, default_value_t = 0.5)]
    contact_threshold: f64,
    /// Foot-skating definition: any-foot (a step skates when one foot does; ankle below 0.10 m)
    /// or rohm (RoHM's evaluation code: both feet; ankle below 0.15 m). docs/metrics.md.
    #[arg(long, value_enum, default_value_t = m::SkatingDefinition::AnyFoot)]
    skating: m::SkatingDefinition,
    /// Ankle height threshold of the skating test (m; default: the definition's own).
    #[arg(long)]
    skating_ankle_m: Option<f64>,
    /// Also write metrics.md and PNG plots into this folder.
    #[arg(long)]
    report: Option<PathBuf>,
    /// A recording in the PROX layout (`<BASE>/recordings/<rec>`): 2DJE of the prediction's
    /// projected BODY_25 joints against the recording's OpenPose keypoints, non-collision of its
    /// vertices in the recording's scene SDF, and the joints' error split along the recording
    /// camera's optical axis (`camera_axes`). The prediction must be in the recording's world
    /// frame and have one frame per recording frame.
    #[arg(long)]
    recording: Option<PathBuf>,
}

pub fn run(cmd: MetricsCmds) -> anyhow::Result<()> {
    match cmd {
        MetricsCmds::Metrics(MetricsCmd::Pskl(a)) => run_pskl(&a),
        MetricsCmds::Eval(a) => run_eval(&a),
    }
}

fn read_positions(path: &Path, key: &str) -> anyhow::Result<(Vec<usize>, Vec<f64>)> {
    let npz = Npz::open(path)?;
    let arr = npz.get(key)?;
    if !matches!(arr.shape.as_slice(), [_, _, _, 3] | [_, _, 3]) {
        bail!(
            "{}: key `{key}` has shape {:?}, expected [N, T, M, 3] or [T, M, 3]",
            path.display(),
            arr.shape
        );
    }
    let dims: Vec<Dim> = vec![Dim::Any; arr.shape.len() - 1]
        .into_iter()
        .chain([Dim::Is(3)])
        .collect();
    Ok(npz.f64(key, &dims)?)
}

fn run_pskl(a: &PsklArgs) -> anyhow::Result<()> {
    let (sa, da) = read_positions(&a.a, &a.key)?;
    let (sb, db) = read_positions(&a.b, &a.key)?;
    let na = format!("{}:{}", a.a.display(), a.key);
    let nb = format!("{}:{}", a.b.display(), a.key);
    let qa = m::Sequences::new(&na, &da, &sa)?;
    let qb = m::Sequences::new(&nb, &db, &sb)?;
    let cfg = m::PsklConfig {
        fps: a.fps,
        eps: a.eps,
        threads: 0,
    };
    let r = m::pskl(&qa, &qb, &cfg)?;
    if let Some(plot) = &a.plot {
        let pa = m::mean_power_spectrum(&qa, &cfg)?.normalised(cfg.eps)?;
        let pb = m::mean_power_spectrum(&qb, &cfg)?.normalised(cfg.eps)?;
        let label = |p: &Path, d: &str| {
            p.file_stem()
                .map_or_else(|| d.to_string(), |s| s.to_string_lossy().into_owned())
        };
        let (la, lb) = (label(&a.a, "A"), label(&a.b, "B"));
        lemo_eval::plot::plot_power_spectra(
            plot,
            "Acceleration power spectra",
            &[(&la, &pa), (&lb, &pb)],
        )?;
    }
    println!(
        "{}",
        serde_json::json!({"pskl_ab": r.pskl_ab, "pskl_ba": r.pskl_ba})
    );
    Ok(())
}

/// A joint visibility mask `[J]` or `[T, J]` (nonzero = visible).
fn read_joint_mask(path: &Path, frames: usize, points: usize) -> anyhow::Result<Vec<bool>> {
    let arr = lemo_io::read_npy(path)?;
    let v = arr
        .to_f64()
        .with_context(|| format!("{}: mask must be numeric or boolean", path.display()))?;
    let s = arr.shape.as_slice();
    if s != [points] && s != [frames, points] {
        bail!(
            "{}: mask shape {s:?}, expected [{points}] or [{frames}, {points}]",
            path.display()
        );
    }
    if let Some(bad) = v.iter().find(|x| !x.is_finite()) {
        bail!("{}: mask holds a non-finite value {bad}", path.display());
    }
    Ok(v.into_iter().map(|x| x != 0.0).collect())
}

/// 2DJE, non-collision and the camera-axis split of `pred` against the recording `dir`
/// (`--recording`).
fn recording_metrics(
    metrics: &mut lemo_eval::Metrics,
    a: &EvalArgs,
    (pred, gt): (&EvalMotion, &EvalMotion),
    opts: &EvalOptions,
    dir: &Path,
) -> anyhow::Result<()> {
    if pred.vertices.is_none() {
        bail!(
            "{}: --recording needs vertices (a `vertices` key, or parameters with --model)",
            a.pred.display()
        );
    }
    let rec = lemo_scene::prox::ProxRecording::open(dir)?;
    recording::add_recording_metrics(metrics, &rec, pred, gt, opts)
        .with_context(|| format!("{} in the recording {}", a.pred.display(), dir.display()))
}

fn run_eval(a: &EvalArgs) -> anyhow::Result<()> {
    let model = a
        .model
        .as_ref()
        .map(|p| BodyModel::load(p, &lemo_eval::reference::scoring_load_options()))
        .transpose()?;
    let marker_set = match &a.markers {
        Some(p) => Some(MarkerSet::load(
            p,
            model.as_ref().map_or(usize::MAX, BodyModel::num_vertices),
        )?),
        None => None,
    };
    let ctx = LoadContext {
        model: model.as_ref(),
        markers: marker_set.as_ref(),
        default_fps: a.fps,
        contact_threshold: a.contact_threshold,
    };
    let pred = EvalMotion::load(&a.pred, &ctx)?;
    let gt = EvalMotion::load(&a.gt, &ctx)?;
    if pred.frames != gt.frames {
        bail!(
            "{} has {} frames but {} has {}",
            a.pred.display(),
            pred.frames,
            a.gt.display(),
            gt.frames
        );
    }
    let marker_mask = a
        .marker_mask
        .as_deref()
        .map(|p| MarkerMask::load_for_frames(p, pred.frames))
        .transpose()?;
    if marker_mask.is_some() && (pred.markers.is_none() || gt.markers.is_none()) {
        bail!(
            "--marker-mask given, but the inputs have no markers (add `markers`, or vertices with --markers)"
        );
    }
    let nb = a.body_joints;
    let joint_mask = a
        .joint_mask
        .as_deref()
        .map(|p| read_joint_mask(p, pred.frames, nb))
        .transpose()?;
    let opts = EvalOptions {
        fps: a.fps,
        body_joints: nb,
        up: a.up,
        floor_height_m: a.floor_height_m,
        joint_mask,
        marker_mask,
        conf_threshold: a.conf_threshold,
        skating: a.skating,
        skating_ankle_height_m: a.skating_ankle_m,
    };
    let mut metrics = lemo_eval::evaluate(&pred, &gt, &opts)
        .with_context(|| format!("{} against {}", a.pred.display(), a.gt.display()))?;
    if let Some(dir) = &a.recording {
        recording_metrics(&mut metrics, a, (&pred, &gt), &opts, dir)?;
    }
    metrics
        .check_finite()
        .with_context(|| format!("{} against {}", a.pred.display(), a.gt.display()))?;
    if let Some(dir) = &a.report {
        let (pj, gj) = (pred.joints.leading(nb), gt.joints.leading(nb));
        let (pn, gn) = (a.pred.display().to_string(), a.gt.display().to_string());
        let markers = pred.markers.as_ref().zip(gt.markers.as_ref());
        write_eval_report(
            dir,
            &EvalReport {
                metrics: &metrics,
                pred_name: &pn,
                gt_name: &gn,
                pred_joints: &pj,
                gt_joints: &gj,
                markers,
            },
        )?;
    }
    lemo_io::write_atomic_bytes(&a.out, serde_json::to_string_pretty(&metrics)?.as_bytes())?;
    tracing::info!(out = %a.out.display(), "wrote metrics");
    Ok(())
}
