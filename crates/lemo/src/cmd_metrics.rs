//! `lemo metrics …` (dataset-level metrics) and `lemo eval` (a fit against ground truth).
//! Definitions: docs/metrics.md.

use std::path::{Path, PathBuf};

use anyhow::{Context, bail};
use clap::{Args, Subcommand};
use lemo_body::{BodyModel, BodyParams, LoadOptions, MarkerSet};
use lemo_io::{Dim, Npz};
use lemo_metrics as m;
use lemo_metrics::report::{MetricsTable, PlotSpec, Series, plot_grouped_bars, plot_lines, plot_power_spectra};
use serde_json::{Value, json};
use tch::{Device, Kind, Tensor};

/// The two top-level commands of this module (flattened into `lemo`'s command list).
#[derive(Subcommand, Debug)]
pub enum MetricsCmds {
    /// Motion-dataset metrics.
    #[command(subcommand)]
    Metrics(MetricsCmd),
    /// Evaluate a motion against ground truth; writes metrics JSON.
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
    /// `joints_2d` [T, 25, 2], `sdf` [T, V]) as `lemo body eval` writes, or AMASS SMPL-X parameters
    /// (`poses` [T, 165], `trans` [T, 3], `betas`) with --model.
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
    /// World up axis: x, y or z (AMASS: z).
    #[arg(long, default_value = "z")]
    up: String,
    /// Floor height along the up axis (m).
    #[arg(long, default_value_t = 0.0)]
    floor_height_m: f64,
    /// Marker visibility (.npy [T, K] or [K], nonzero = visible), e.g. LEMO's mask_markers.npy.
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
    /// Also write metrics.md and PNG plots into this folder.
    #[arg(long)]
    report: Option<PathBuf>,
    /// A recording in the PROX layout (`<BASE>/recordings/<rec>`): 2DJE of the prediction's
    /// projected BODY_25 joints against the recording's OpenPose keypoints, and non-collision of
    /// its vertices in the recording's scene SDF. The prediction must be in the recording's world
    /// frame and have one frame per recording frame.
    #[arg(long)]
    recording: Option<PathBuf>,
}

pub fn run(cmd: MetricsCmds) -> anyhow::Result<()> {
    match cmd {
        MetricsCmds::Metrics(MetricsCmd::Pskl(a)) => run_pskl(a),
        MetricsCmds::Eval(a) => run_eval(a),
    }
}

fn read_positions(path: &Path, key: &str) -> anyhow::Result<(Vec<usize>, Vec<f64>)> {
    let npz = Npz::open(path)?;
    let arr = npz.get(key)?;
    let ok = matches!(arr.shape.as_slice(), [_, _, _, 3] | [_, _, 3]);
    if !ok {
        bail!("{}: key `{key}` has shape {:?}, expected [N, T, M, 3] or [T, M, 3]", path.display(), arr.shape);
    }
    let dims = vec![Dim::Any; arr.shape.len() - 1].into_iter().chain([Dim::Is(3)]).collect::<Vec<_>>();
    Ok(npz.f64(key, &dims)?)
}

fn run_pskl(a: PsklArgs) -> anyhow::Result<()> {
    let (sa, da) = read_positions(&a.a, &a.key)?;
    let (sb, db) = read_positions(&a.b, &a.key)?;
    let na = format!("{}:{}", a.a.display(), a.key);
    let nb = format!("{}:{}", a.b.display(), a.key);
    let qa = m::Sequences::new(&na, &da, &sa)?;
    let qb = m::Sequences::new(&nb, &db, &sb)?;
    let cfg = m::PsklConfig { fps: a.fps, eps: a.eps, threads: 0 };
    let r = m::pskl(&qa, &qb, &cfg)?;
    if let Some(plot) = &a.plot {
        let pa = m::mean_power_spectrum(&qa, &cfg)?.normalised(cfg.eps)?;
        let pb = m::mean_power_spectrum(&qb, &cfg)?.normalised(cfg.eps)?;
        let la = a.a.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_else(|| "A".into());
        let lb = a.b.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_else(|| "B".into());
        plot_power_spectra(plot, "Acceleration power spectra", &[(&la, &pa), (&lb, &pb)])?;
    }
    println!("{}", serde_json::to_string(&json!({"pskl_ab": r.pskl_ab, "pskl_ba": r.pskl_ba}))?);
    Ok(())
}

/// A motion as flat `[T, K, 3]` arrays.
#[derive(Debug, Default)]
struct Motion {
    frames: usize,
    fps: Option<f64>,
    joints: Option<(Vec<usize>, Vec<f64>)>,
    vertices: Option<(Vec<usize>, Vec<f64>)>,
    markers: Option<(Vec<usize>, Vec<f64>)>,
    contact: Option<(Vec<usize>, Vec<bool>)>,
    joints_2d: Option<(Vec<usize>, Vec<f64>)>,
    keypoints: Option<(Vec<usize>, Vec<f64>)>,
    sdf: Option<(Vec<usize>, Vec<f64>)>,
}

const TXYZ: [Dim; 3] = [Dim::Any, Dim::Any, Dim::Is(3)];

fn to_vec(t: &Tensor) -> anyhow::Result<FlatArray> {
    let shape: Vec<usize> = t.size().iter().map(|&d| d as usize).collect();
    let data = Vec::<f64>::try_from(t.to_kind(Kind::Double).to_device(Device::Cpu).contiguous().reshape([-1]))?;
    Ok((shape, data))
}

/// Evaluates AMASS SMPL-X parameters (poses [T,165], trans [T,3], betas [B]) through the model.
/// A shape and its row-major values.
pub(crate) type FlatArray = (Vec<usize>, Vec<f64>);

pub(crate) fn forward_amass(npz: &Npz, path: &Path, model: &BodyModel) -> anyhow::Result<(FlatArray, FlatArray)> {
    let (ps, poses) = npz.f64("poses", &[Dim::Any, Dim::Any])?;
    if ps[1] != 165 {
        bail!("{}: `poses` has {} columns; expected 165 (AMASS SMPL-X G: root 3, body 63, jaw 3, eyes 6, hands 90)", path.display(), ps[1]);
    }
    let (_, trans) = npz.f64("trans", &[Dim::Is(ps[0]), Dim::Is(3)])?;
    let betas = if npz.contains("betas") {
        let a = npz.get("betas")?;
        let (_, b) = npz.f64("betas", &vec![Dim::Any; a.shape.len()])?;
        b.into_iter().take(model.num_betas()).collect::<Vec<f64>>()
    } else {
        Vec::new()
    };
    let t = ps[0] as i64;
    let poses = Tensor::from_slice(&poses).reshape([t, 165]).to_kind(Kind::Float);
    let trans = Tensor::from_slice(&trans).reshape([t, 3]).to_kind(Kind::Float);
    let betas_t = (!betas.is_empty()).then(|| Tensor::from_slice(&betas).reshape([1, betas.len() as i64]).to_kind(Kind::Float));
    let (mut js, mut vs) = (Vec::new(), Vec::new());
    let chunk = 256;
    let mut start = 0;
    while start < t {
        let n = chunk.min(t - start);
        let p = poses.narrow(0, start, n);
        let params = BodyParams {
            betas: betas_t.as_ref().map(|b| b.shallow_clone()),
            global_orient: Some(p.narrow(1, 0, 3)),
            body_pose: Some(p.narrow(1, 3, 63)),
            jaw_pose: Some(p.narrow(1, 66, 3)),
            leye_pose: Some(p.narrow(1, 69, 3)),
            reye_pose: Some(p.narrow(1, 72, 3)),
            left_hand_pose: Some(p.narrow(1, 75, 45)),
            right_hand_pose: Some(p.narrow(1, 120, 45)),
            transl: Some(trans.narrow(0, start, n)),
            ..BodyParams::default()
        };
        let out = tch::no_grad(|| model.forward(&params)).with_context(|| format!("{}: body model", path.display()))?;
        js.push(out.joints);
        vs.push(out.vertices);
        start += n;
    }
    Ok((to_vec(&Tensor::cat(&js, 0))?, to_vec(&Tensor::cat(&vs, 0))?))
}

fn load_motion(path: &Path, model: Option<&BodyModel>, marker_set: Option<&MarkerSet>) -> anyhow::Result<Motion> {
    let npz = Npz::open(path)?;
    let mut mo = Motion::default();
    for k in ["mocap_frame_rate", "mocap_framerate", "fps"] {
        if npz.contains(k) {
            mo.fps = Some(npz.scalar(k)?);
            break;
        }
    }
    if npz.contains("joints") {
        mo.joints = Some(npz.f64("joints", &TXYZ)?);
        if npz.contains("vertices") {
            mo.vertices = Some(npz.f64("vertices", &TXYZ)?);
        }
    } else if npz.contains("poses") && npz.contains("trans") {
        let Some(model) = model else {
            bail!("{}: holds AMASS parameters (poses, trans): pass the SMPL-X model with --model", path.display());
        };
        let (j, v) = forward_amass(&npz, path, model)?;
        mo.joints = Some(j);
        mo.vertices = Some(v);
    } else {
        let keys: Vec<&str> = npz.keys().collect();
        bail!("{}: expected `joints` [T, J, 3] or AMASS `poses` + `trans`; found keys {keys:?}", path.display());
    }
    let frames = mo.joints.as_ref().map(|j| j.0[0]).unwrap_or(0);
    mo.frames = frames;
    let per_frame = |key: &str, shape: &[usize]| -> anyhow::Result<()> {
        if shape[0] != frames {
            bail!("{}: `{key}` has {} frames but `joints` has {frames}", path.display(), shape[0]);
        }
        Ok(())
    };
    if npz.contains("markers") {
        let mk = npz.f64("markers", &TXYZ)?;
        per_frame("markers", &mk.0)?;
        mo.markers = Some(mk);
    } else if let (Some(ms), Some((vs, vd))) = (marker_set, &mo.vertices) {
        let v = vs[1];
        if let Some(&bad) = ms.vertex_ids.iter().find(|&&i| i < 0 || i as usize >= v) {
            bail!("{}: marker vertex id {bad} is out of range for {v} vertices", path.display());
        }
        let mut out = Vec::with_capacity(frames * ms.len() * 3);
        for t in 0..frames {
            for &id in &ms.vertex_ids {
                let o = (t * v + id as usize) * 3;
                out.extend_from_slice(&vd[o..o + 3]);
            }
        }
        mo.markers = Some((vec![frames, ms.len(), 3], out));
    }
    if let Some((vs, _)) = &mo.vertices {
        per_frame("vertices", vs)?;
    }
    if npz.contains("contact") {
        let (s, c) = npz.i64("contact", &[Dim::Is(frames), Dim::Any])?;
        mo.contact = Some((s, c.into_iter().map(|v| v != 0).collect()));
    }
    if npz.contains("joints_2d") {
        mo.joints_2d = Some(npz.f64("joints_2d", &[Dim::Is(frames), Dim::Any, Dim::Is(2)])?);
    }
    if npz.contains("keypoints") {
        mo.keypoints = Some(npz.f64("keypoints", &[Dim::Is(frames), Dim::Any, Dim::Is(3)])?);
    }
    if npz.contains("sdf") {
        mo.sdf = Some(npz.f64("sdf", &[Dim::Is(frames), Dim::Any])?);
    }
    Ok(mo)
}

/// The first `n` points of every frame of a `[T, K, 3]` array.
fn leading(shape: &[usize], data: &[f64], n: usize) -> (Vec<usize>, Vec<f64>) {
    let (t, k) = (shape[0], shape[1]);
    let n = n.min(k);
    let mut out = Vec::with_capacity(t * n * 3);
    for f in 0..t {
        out.extend_from_slice(&data[f * k * 3..(f * k + n) * 3]);
    }
    (vec![t, n, 3], out)
}

fn read_mask(path: &Path, frames: usize, points: usize) -> anyhow::Result<Vec<bool>> {
    let arr = lemo_io::read_npy(path)?;
    let v = arr.to_f64().with_context(|| format!("{}: mask must be numeric or boolean", path.display()))?;
    let s = arr.shape.as_slice();
    let ok = s == [points] || s == [frames, points];
    if !ok {
        bail!("{}: mask shape {s:?}, expected [{points}] or [{frames}, {points}]", path.display());
    }
    if let Some(bad) = v.iter().find(|x| !x.is_finite()) {
        bail!("{}: mask holds a non-finite value {bad}", path.display());
    }
    Ok(v.into_iter().map(|x| x != 0.0).collect())
}

/// Position, dynamics and PSKL metrics of one point set (joints or markers).
fn point_metrics(label: &str, p: &m::Track<'_>, g: &m::Track<'_>, fps: f64, mask: Option<(&[bool], &str)>) -> anyhow::Result<Value> {
    let e = m::mpjpe(p, g)?;
    let pa = m::pa_mpjpe(p, g)?;
    let mut v = json!({
        "count": p.points(),
        "mean_error_m": e.mean_m,
        "pa_mean_error_m": pa.mean_m,
        "per_point_error_m": e.per_point_m,
    });
    if let Some((mask, name)) = mask {
        v["split"] = serde_json::to_value(m::split_position_error(p, g, mask, name)?)?;
    }
    if p.frames() >= 3 {
        v["accel_error_mps2"] = json!(m::acceleration_error(p, g, fps)?.mean);
        v["accel_pred_mps2"] = json!(m::mean_acceleration(p, fps)?.mean);
        v["accel_gt_mps2"] = json!(m::mean_acceleration(g, fps)?.mean);
        let sp = m::Sequences::new(p.name(), p.data(), &p.shape())?;
        let sg = m::Sequences::new(g.name(), g.data(), &g.shape())?;
        let r = m::pskl(&sp, &sg, &m::PsklConfig { fps, ..Default::default() })?;
        v["pskl_pred_gt"] = json!(r.pskl_ab);
        v["pskl_gt_pred"] = json!(r.pskl_ba);
    }
    if p.frames() >= 4 {
        v["jitter_pred_mps3"] = json!(m::jitter(p, fps)?.mean);
        v["jitter_gt_mps3"] = json!(m::jitter(g, fps)?.mean);
    }
    tracing::debug!(label, "point metrics done");
    Ok(v)
}

fn run_eval(a: EvalArgs) -> anyhow::Result<()> {
    let up = m::UpAxis::parse(&a.up)?;
    let model = match &a.model {
        Some(p) => Some(BodyModel::load(p, &LoadOptions { flat_hand_mean: true, ..LoadOptions::default() })?),
        None => None,
    };
    let marker_set = match (&a.markers, &model) {
        (Some(p), Some(mdl)) => Some(MarkerSet::load(p, mdl.num_vertices())?),
        (Some(p), None) => Some(MarkerSet::load(p, usize::MAX)?),
        (None, _) => None,
    };
    let pred = load_motion(&a.pred, model.as_ref(), marker_set.as_ref())?;
    let gt = load_motion(&a.gt, model.as_ref(), marker_set.as_ref())?;
    if pred.frames != gt.frames {
        bail!("{} has {} frames but {} has {}", a.pred.display(), pred.frames, a.gt.display(), gt.frames);
    }
    let fps = match (a.fps, pred.fps, gt.fps) {
        (Some(f), _, _) => f,
        (None, Some(p), Some(g)) if (p - g).abs() > 1e-9 => {
            bail!("frame rates differ: {} says {p} fps, {} says {g} fps (resample, or pass --fps)", a.pred.display(), a.gt.display())
        }
        (None, p, g) => p.or(g).unwrap_or(30.0),
    };
    let frames = pred.frames;
    let (pj_s, pj) = pred.joints.as_ref().context("prediction has no joints")?;
    let (gj_s, gj) = gt.joints.as_ref().context("ground truth has no joints")?;
    let nb = a.body_joints.min(pj_s[1]).min(gj_s[1]);
    if nb == 0 {
        bail!("--body-joints must be > 0");
    }
    let (pbs, pb) = leading(pj_s, pj, nb);
    let (gbs, gb) = leading(gj_s, gj, nb);
    let pname = format!("{}:joints", a.pred.display());
    let gname = format!("{}:joints", a.gt.display());
    let pt = m::Track::new(&pname, &pb, &pbs, 3)?;
    let gt_t = m::Track::new(&gname, &gb, &gbs, 3)?;
    let jmask = a.joint_mask.as_ref().map(|p| read_mask(p, frames, nb)).transpose()?;
    let jmask_name = a.joint_mask.as_ref().map(|p| p.display().to_string()).unwrap_or_default();
    let mut out = json!({
        "pred": a.pred.display().to_string(),
        "gt": a.gt.display().to_string(),
        "frames": frames,
        "fps": fps,
        "up": a.up.to_ascii_lowercase(),
        "floor_height_m": a.floor_height_m,
        "joints": point_metrics("joints", &pt, &gt_t, fps, jmask.as_deref().map(|m| (m, jmask_name.as_str())))?,
    });

    // Markers.
    let mut marker_tracks = None;
    if let (Some((ps, pd)), Some((gs, gd))) = (&pred.markers, &gt.markers) {
        let pn = format!("{}:markers", a.pred.display());
        let gn = format!("{}:markers", a.gt.display());
        let p = m::Track::new(&pn, pd, ps, 3)?;
        let g = m::Track::new(&gn, gd, gs, 3)?;
        let mmask = a.marker_mask.as_ref().map(|path| read_mask(path, frames, ps[1])).transpose()?;
        let mname = a.marker_mask.as_ref().map(|p| p.display().to_string()).unwrap_or_default();
        out["markers"] = point_metrics("markers", &p, &g, fps, mmask.as_deref().map(|m| (m, mname.as_str())))?;
        marker_tracks = Some((ps.clone(), pd.clone(), gd.clone()));
    } else if a.marker_mask.is_some() {
        bail!("--marker-mask given, but the inputs have no markers (add `markers`, or vertices with --markers)");
    }

    // Skating (SMPL-X joints 7, 10, 8, 11), the fit's next to the ground truth's.
    if pj_s[1] >= 12 && gj_s[1] >= 12 && frames >= 2 {
        let p = m::Track::new(&pname, pj, pj_s, 3)?;
        let g = m::Track::new(&gname, gj, gj_s, 3)?;
        let cfg = m::SkatingConfig { fps, up, floor_height_m: a.floor_height_m, ..Default::default() };
        out["skating"] = serde_json::to_value(m::foot_skating_vs_gt(&p, &g, &cfg)?)?;
    }
    // Ground penetration, on vertices where both have them, else on joints.
    let ground = |mo: &Motion, name: &str| -> anyhow::Result<Value> {
        let (s, d, what) = match (&mo.vertices, &mo.joints) {
            (Some((s, d)), _) => (s, d, "vertices"),
            (None, Some((s, d))) => (s, d, "joints"),
            (None, None) => bail!("{name}: no points"),
        };
        let label = format!("{name}:{what}");
        let t = m::Track::new(&label, d, s, 3)?;
        let g = m::ground_penetration(&t, up, a.floor_height_m, 0.0)?;
        Ok(json!({"points": what, "frequency": g.frequency, "mean_depth_m": g.mean_depth_m,
                  "mean_depth_all_frames_m": g.mean_depth_all_frames_m, "max_depth_m": g.max_depth_m}))
    };
    out["ground_penetration"] = json!({
        "pred": ground(&pred, &a.pred.display().to_string())?,
        "gt": ground(&gt, &a.gt.display().to_string())?,
    });
    if let (Some((ps, pc)), Some((gs, gc))) = (&pred.contact, &gt.contact) {
        if ps != gs {
            bail!("contact labels: {} has shape {ps:?}, {} has {gs:?}", a.pred.display(), a.gt.display());
        }
        out["contact"] = serde_json::to_value(m::contact_scores(pc, gc)?)?;
    }
    if let (Some((ps, pd)), Some((ks, kd))) = (&pred.joints_2d, &gt.keypoints) {
        if ps[1] != ks[1] {
            bail!("2DJE: {} `joints_2d` has {} joints, {} `keypoints` has {}", a.pred.display(), ps[1], a.gt.display(), ks[1]);
        }
        let xy: Vec<f64> = kd.chunks_exact(3).flat_map(|c| [c[0], c[1]]).collect();
        let conf: Vec<f64> = kd.chunks_exact(3).map(|c| c[2]).collect();
        let pn = format!("{}:joints_2d", a.pred.display());
        let kn = format!("{}:keypoints", a.gt.display());
        let p = m::Track::new(&pn, pd, ps, 2)?;
        let k = m::Track::new(&kn, &xy, &[ks[0], ks[1], 2], 2)?;
        let ignore = if ks[1] == 25 { m::OPENPOSE_IGNORED_JOINTS.to_vec() } else { Vec::new() };
        let cfg = m::JointError2dConfig { confidence_threshold: a.conf_threshold, ignore };
        out["joint_error_2d"] = serde_json::to_value(m::joint_error_2d(&p, &k, &conf, &cfg)?)?;
    }
    if let Some((s, d)) = &pred.sdf {
        let nc = m::non_collision(&format!("{}:sdf", a.pred.display()), d, s[0], s[1])?;
        out["non_collision"] = json!({"score": nc.score, "penetrating_frame_ratio": nc.penetrating_frame_ratio});
    }

    if let Some(dir) = &a.recording {
        let (j2d, nc) = recording_metrics(dir, &pred, &a)?;
        out["joint_error_2d"] = j2d;
        out["non_collision"] = nc;
    }

    if let Some(dir) = &a.report {
        write_report(dir, &out, &pt, &gt_t, fps, marker_tracks.as_ref())?;
    }
    let text = serde_json::to_string_pretty(&out)?;
    lemo_io::write_atomic_bytes(&a.out, text.as_bytes())?;
    tracing::info!(out = %a.out.display(), "wrote metrics");
    Ok(())
}

fn write_report(
    dir: &Path,
    out: &Value,
    pred: &m::Track<'_>,
    gt: &m::Track<'_>,
    fps: f64,
    markers: Option<&(Vec<usize>, Vec<f64>, Vec<f64>)>,
) -> anyhow::Result<()> {
    std::fs::create_dir_all(dir).with_context(|| format!("create {}", dir.display()))?;
    let f = |v: &Value| v.as_f64();
    let mm = |v: &Value| v.as_f64().map(|x| x * 1000.0);
    let j = &out["joints"];
    let mut table = MetricsTable::new(&[
        "MPJPE (mm)", "PA-MPJPE (mm)", "accel err (m/s²)", "accel (m/s²)", "jitter (m/s³)", "PSKL-J (·,other)", "skating", "ground pen. freq",
    ]);
    table.push(
        "prediction",
        vec![
            mm(&j["mean_error_m"]),
            mm(&j["pa_mean_error_m"]),
            f(&j["accel_error_mps2"]),
            f(&j["accel_pred_mps2"]),
            f(&j["jitter_pred_mps3"]),
            f(&j["pskl_pred_gt"]),
            f(&out["skating"]["pred"]["ratio"]),
            f(&out["ground_penetration"]["pred"]["frequency"]),
        ],
    )?;
    table.push(
        "ground truth",
        vec![
            None,
            None,
            None,
            f(&j["accel_gt_mps2"]),
            f(&j["jitter_gt_mps3"]),
            f(&j["pskl_gt_pred"]),
            f(&out["skating"]["gt"]["ratio"]),
            f(&out["ground_penetration"]["gt"]["frequency"]),
        ],
    )?;
    let mut md = String::from("# Evaluation\n\n");
    md.push_str(&format!("prediction `{}` against ground truth `{}`, {} frames at {fps} fps.\n\n", out["pred"].as_str().unwrap_or(""), out["gt"].as_str().unwrap_or(""), out["frames"]));
    md.push_str(&table.to_markdown(3));
    md.push_str("\nPlots: per_joint_error.png, acceleration.png, power_spectra_joints.png");
    if markers.is_some() {
        md.push_str(", power_spectra_markers.png");
    }
    md.push('\n');
    lemo_io::write_atomic_bytes(&dir.join("metrics.md"), md.as_bytes())?;

    let per_joint: Vec<f64> = m::mpjpe(pred, gt)?.per_point_m.iter().map(|x| x * 1000.0).collect();
    let cats: Vec<String> = (0..per_joint.len()).map(|i| format!("{i}")).collect();
    plot_grouped_bars(
        &dir.join("per_joint_error.png"),
        &PlotSpec::new("Per-joint position error", "SMPL-X joint", "error (mm)"),
        &cats,
        &[("prediction".to_string(), per_joint)],
    )?;
    if pred.frames() >= 3 {
        let ap = m::mean_acceleration(pred, fps)?.per_frame;
        let ag = m::mean_acceleration(gt, fps)?.per_frame;
        let x: Vec<f64> = (0..ap.len()).map(|i| (i + 1) as f64 / fps).collect();
        plot_lines(
            &dir.join("acceleration.png"),
            &PlotSpec::new("Mean joint acceleration", "time (s)", "acceleration (m/s²)"),
            &[Series { name: "prediction".into(), x: x.clone(), y: ap }, Series { name: "ground truth".into(), x, y: ag }],
        )?;
        let cfg = m::PsklConfig { fps, ..Default::default() };
        let spectra = |p: &m::Track<'_>| -> anyhow::Result<m::PowerSpectrum> {
            let s = m::Sequences::new(p.name(), p.data(), &p.shape())?;
            Ok(m::mean_power_spectrum(&s, &cfg)?.normalised(cfg.eps)?)
        };
        let (sp, sg) = (spectra(pred)?, spectra(gt)?);
        plot_power_spectra(&dir.join("power_spectra_joints.png"), "Joint acceleration power spectra", &[("prediction", &sp), ("ground truth", &sg)])?;
        if let Some((shape, pd, gd)) = markers {
            let p = m::Track::new("pred markers", pd, shape, 3)?;
            let g = m::Track::new("gt markers", gd, shape, 3)?;
            let (sp, sg) = (spectra(&p)?, spectra(&g)?);
            plot_power_spectra(&dir.join("power_spectra_markers.png"), "Marker acceleration power spectra", &[("prediction", &sp), ("ground truth", &sg)])?;
        }
    }
    Ok(())
}

/// 2DJE and non-collision of a prediction (world frame) against a PROX-layout recording.
fn recording_metrics(dir: &Path, pred: &Motion, a: &EvalArgs) -> anyhow::Result<(Value, Value)> {
    use lemo_scene::prox::recording::ProxRecording;
    let rec = ProxRecording::open(dir)?;
    if rec.frames.len() != pred.frames {
        bail!("{}: the recording has {} frames, {} has {}", dir.display(), rec.frames.len(), a.pred.display(), pred.frames);
    }
    let joints = pred.joints.as_ref().context("prediction has no joints")?;
    let vertices = pred.vertices.as_ref().with_context(|| format!("{}: --recording needs vertices (a `vertices` key, or parameters with --model)", a.pred.display()))?;
    recording_scores(&rec, &a.pred.display().to_string(), joints, vertices, a.conf_threshold)
}

/// 2DJE of world-frame `joints` [T, J, 3] projected into the recording's camera against its
/// OpenPose keypoints (BODY_25 without 1, 9, 12; slots the model cannot fill left out), and
/// non-collision of `vertices` [T, V, 3] in its scene SDF.
pub(crate) fn recording_scores(
    rec: &lemo_scene::prox::recording::ProxRecording,
    pred_name: &str,
    joints: &FlatArray,
    vertices: &FlatArray,
    conf_threshold: f64,
) -> anyhow::Result<(Value, Value)> {
    use lemo_scene::prox::joint_map::JointMapper;
    let dir = rec.layout.recording_dir();
    let frames = rec.frames.len();
    let (js, jd) = joints;
    let (vs, vd) = vertices;
    if js[0] != frames || vs[0] != frames {
        bail!("{}: the recording has {frames} frames, {pred_name} has {}", dir.display(), js[0]);
    }
    // BODY_25: the first 25 of the 118 OpenPose slots; slots the model cannot fill are left out
    let mapper = JointMapper::default();
    let valid = mapper.valid(js[1]);
    let world_to_cam = rec.cam2world.inverse();
    let mut proj = vec![0.0; frames * 25 * 2];
    let mut kp = vec![0.0; frames * 25 * 2];
    let mut conf = vec![0.0; frames * 25];
    for t in 0..frames {
        let joints: Vec<[f64; 3]> = jd[t * js[1] * 3..(t + 1) * js[1] * 3].chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect();
        let mapped = mapper.map_frame(&joints);
        let obs = rec.keypoints[t].keypoints();
        for k in 0..25 {
            let uv = mapped[k].filter(|_| valid[k]).and_then(|p| rec.intrinsics.project(world_to_cam.apply(p)));
            if let (Some(uv), Some(o)) = (uv, obs) {
                let i = t * 25 + k;
                proj[2 * i..2 * i + 2].copy_from_slice(&uv);
                kp[2 * i] = o.points[k][0];
                kp[2 * i + 1] = o.points[k][1];
                conf[i] = o.points[k][2];
            }
        }
    }
    let pn = format!("{pred_name}:projected joints");
    let kn = format!("{}:keypoints", dir.display());
    let p = m::Track::new(&pn, &proj, &[frames, 25, 2], 2)?;
    let k = m::Track::new(&kn, &kp, &[frames, 25, 2], 2)?;
    let cfg = m::JointError2dConfig { confidence_threshold: conf_threshold, ignore: m::OPENPOSE_IGNORED_JOINTS.to_vec() };
    let j2d = serde_json::to_value(m::joint_error_2d(&p, &k, &conf, &cfg)?)?;
    let grid = rec.scene_sdf()?;
    let sdf: Vec<f64> = vd.chunks_exact(3).map(|c| grid.sample([c[0], c[1], c[2]])).collect();
    let nc = m::non_collision(&format!("{pred_name}:vertices in {}", dir.display()), &sdf, frames, vs[1])?;
    Ok((j2d, json!({"score": nc.score, "penetrating_frame_ratio": nc.penetrating_frame_ratio})))
}
